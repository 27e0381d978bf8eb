"""Every cross-reference in the package's docstrings names an object that exists.

The site's build (``nitpicky``, warnings as errors) checks the references of the pages it
renders; this test checks the rest too: a ``:func:`...``` in a module the API reference
does not show still reaches a reader of the source, and a module renamed under it must
not leave it pointing nowhere.  A target resolves as Sphinx's Python domain resolves it:
as written, or relative to the enclosing class and module and their parent packages.
"""

from __future__ import annotations

import ast
import builtins
import importlib
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "dcl_sym"
#: ``:role:`target``` and ``:role:`text <target>``` of the Python domain.
ROLE = re.compile(r":(?:py:)?(func|meth|class|mod|data|attr|exc|obj|const):`([^`]+)`")
#: Targets outside the package that the docstrings name.
EXTERNAL = ("casadi.", "numpy.", "np.", "ctypes.", "dask.", "distributed.", "sympy.",
            "mujoco.", "pathlib.", "typing.", "collections.", "dataclasses.", "flint.")


def _target(text: str) -> str:
    text = text.strip()
    if text.endswith(">") and "<" in text:
        text = text[text.rindex("<") + 1:-1]
    return text.lstrip("~!.").removesuffix("()")


def _lookup(path: str) -> bool:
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
                return False
        return True
    return False


def _resolves(target: str, module: str, cls: str | None) -> bool:
    if target.startswith(EXTERNAL) or hasattr(builtins, target):
        return True
    scopes = [module + "." + cls] if cls else []
    parts = module.split(".")
    scopes += [".".join(parts[:n]) for n in range(len(parts), 0, -1)]
    return _lookup(target) or any(_lookup(f"{scope}.{target}") for scope in scopes)


def _docstrings(path: Path):
    """(class or None, docstring) of the module and of every def and class in it."""
    tree = ast.parse(path.read_text())

    def walk(node, cls):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                inner = child.name if isinstance(child, ast.ClassDef) and cls is None else cls
                doc = ast.get_docstring(child)
                if doc:
                    yield inner, doc
                yield from walk(child, inner)
            elif isinstance(child, ast.Expr) and isinstance(getattr(child, "value", None),
                                                            ast.Constant):
                # attribute docstrings (a string after an assignment)
                if isinstance(child.value.value, str) and child is not node.body[0]:
                    yield cls, child.value.value
    doc = ast.get_docstring(tree)
    if doc:
        yield None, doc
    yield from walk(tree, None)


def _references():
    for path in sorted(PACKAGE.rglob("*.py")):
        module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        module = module.removesuffix(".__init__")
        text = path.read_text()
        for cls, doc in _docstrings(path):
            for role, raw in ROLE.findall(doc):
                yield path.relative_to(PACKAGE.parent), module, cls, role, _target(raw)
        # #: comments document data the same way
        for comment in re.findall(r"^\s*#:(.*)$", text, flags=re.M):
            for role, raw in ROLE.findall(comment):
                yield path.relative_to(PACKAGE.parent), module, None, role, _target(raw)


def test_the_docstrings_hold_references():
    """The scan sees the package's references (an empty scan would pass anything)."""
    assert sum(1 for _ in _references()) > 150


def test_every_docstring_reference_resolves():
    dead = sorted({f"{path}: :{role}:`{target}`"
                   for path, module, cls, role, target in _references()
                   if not _resolves(target, module, cls)})
    assert not dead, f"{len(dead)} dead references:\n" + "\n".join(dead)


@pytest.mark.parametrize("target, module, cls, expected", [
    ("dcl_sym.core.params.check_fields", "dcl_sym.sim.scenario", None, True),
    ("dcl_sym.params.check_fields", "dcl_sym.sim.scenario", None, False),
    ("check_fields", "dcl_sym.core.params", None, True),
    ("Scenario.with_overrides", "dcl_sym.sim.scenario", None, False),
    ("Scenario", "dcl_sym.sim.scenario", None, True),
    ("casadi.Function", "dcl_sym.core.calculus", None, True),
])
def test_the_resolver_follows_the_python_domain(target, module, cls, expected):
    assert _resolves(target, module, cls) is expected
