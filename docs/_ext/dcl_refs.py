"""Cross-references of the package's docstrings, resolved as the code resolves them.

The site is built with ``nitpicky = True``: a reference whose target does not exist is a
warning, and so an error.  The API reference documents the public names
(``dcl_sym.NAME``), while a docstring may name an object where it lives
(``dcl_sym.verify.engine.verify_claim``) or one the reference does not show
(``dcl_sym.verify.margins``).  For a Python reference Sphinx could not resolve, this
extension looks the target up by importing it, as Sphinx's Python domain reads it (as
written, or relative to the enclosing class, module and their parent packages):

- an object that is also a public name (or a member of one) links to that name's entry;
- another object that exists is shown as code, without a link;
- a target that names nothing stays unresolved, and the build fails on it.

:func:`resolve` is the same lookup for the tests, which check every docstring of the
package, rendered or not (``tests/docs/test_dcl_refs.py``).
"""

from __future__ import annotations

import builtins
import importlib

#: Modules outside the package that docstrings name; Sphinx has no inventory of them, so
#: their references are shown as code.
EXTERNAL = ("casadi", "numpy", "np", "ctypes", "dask", "distributed", "sympy", "mujoco",
            "pathlib", "typing", "collections", "dataclasses", "flint", "scipy")
#: Nothing found (``None`` may be a module attribute's real value).
MISSING = object()


def _lookup(path: str):
    parts = path.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:]:
            fields = getattr(obj, "__dataclass_fields__", {})
            if name in fields:
                obj = fields[name]
            elif hasattr(obj, name):
                obj = getattr(obj, name)
            else:
                return MISSING
        return obj
    return MISSING


def scopes(module: str | None, cls: str | None) -> list[str]:
    """Where an unqualified target is looked up: the class, the module, its parents."""
    found = [f"{module}.{cls}"] if module and cls else []
    parts = (module or "").split(".") if module else []
    return found + [".".join(parts[:n]) for n in range(len(parts), 0, -1)]


def resolve(target: str, module: str | None = None, cls: str | None = None):
    """The object ``target`` names in ``module`` (and class ``cls``), or :data:`MISSING`.

    Parameters
    ----------
    target : str
        As written in the role, without ``~`` (``dcl_sym.core.params.check_fields``,
        ``check_fields``).
    module, cls : str, optional
        The module and the class whose docstring holds the reference.

    Returns
    -------
    object
        The object (a module, function, class, attribute value or dataclass field), the
        name ``target`` itself for a builtin or an external module's object, or
        :data:`MISSING`.
    """
    target = target.lstrip("~!.").removesuffix("()")
    if target.split(".")[0] in EXTERNAL or hasattr(builtins, target):
        return target
    for path in [target] + [f"{scope}.{target}" for scope in scopes(module, cls)]:
        obj = _lookup(path)
        if obj is not MISSING:
            return obj
    return MISSING


def public_name(obj) -> str | None:
    """``dcl_sym.NAME`` (or ``dcl_sym.NAME.member``) under which the API reference shows
    ``obj``, or None."""
    import dcl_sym

    for name in dcl_sym.__all__:
        value = getattr(dcl_sym, name)
        if value is obj:
            return f"dcl_sym.{name}"
        if isinstance(value, type):
            for member, inner in vars(value).items():
                if inner is obj or getattr(inner, "fget", MISSING) is obj:
                    return f"dcl_sym.{name}.{member}"
    return None


def _home(node) -> tuple[str | None, str | None]:
    """The module and class where the object whose entry holds ``node`` is defined (an
    entry ``dcl_sym.run_sweep`` is read in ``dcl_sym.studies.sweep``)."""
    from sphinx import addnodes

    parent = node.parent
    while parent is not None and not isinstance(parent, addnodes.desc):
        parent = parent.parent
    if parent is None or not isinstance(parent.children[0], addnodes.desc_signature):
        return node.get("py:module"), node.get("py:class")
    signature = parent.children[0]
    head = signature.get("fullname", "").split(".")[0]
    obj = _lookup(f"{signature.get('module')}.{head}")
    home = getattr(obj, "__module__", None) or signature.get("module")
    return home, head if isinstance(obj, type) else None


def _missing_reference(app, env, node, contnode):
    if node.get("refdomain") != "py":
        return None
    obj = resolve(node["reftarget"], node.get("py:module"), node.get("py:class"))
    if obj is MISSING:
        obj = resolve(node["reftarget"], *_home(node))
    if obj is MISSING:
        return None  # a dead reference: nitpicky reports it
    name = public_name(obj)
    if name is not None:
        found = env.get_domain("py").resolve_xref(env, node["refdoc"], app.builder, "obj",
                                                  name, node, contnode)
        if found is not None:
            return found
    return contnode  # exists, but the reference does not show it: code without a link


def setup(app):
    app.connect("missing-reference", _missing_reference)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
