"""Every cross-reference in the package's docstrings names an object that exists
(``docs/_ext/dcl_refs.py``).

The site's build (``nitpicky``, warnings as errors) checks the references of the
docstrings it renders; this test checks every docstring of the package with the same
lookup, rendered or not: a ``:func:`...``` that a reader of the source follows must not
point nowhere after a module is renamed under it.
"""

from __future__ import annotations

import ast
import re
import sys

import pytest

from tests.docs.conftest import ROOT

sys.path.insert(0, str(ROOT / "docs" / "_ext"))
import dcl_refs  # noqa: E402 - from the docs' extensions folder

PACKAGE = ROOT / "dcl_sym"
#: ``:role:`target``` and ``:role:`text <target>``` of the Python domain.
ROLE = re.compile(r":(?:py:)?(func|meth|class|mod|data|attr|exc|obj|const):`([^`]+)`")


def _target(text: str) -> str:
    text = text.strip()
    if text.endswith(">") and "<" in text:
        text = text[text.rindex("<") + 1:-1]
    return text


def _docstrings(tree: ast.Module):
    """(enclosing class or None, text) of every docstring, attribute docstrings included."""
    def walk(node, cls):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                inner = child.name if isinstance(child, ast.ClassDef) and cls is None else cls
                if ast.get_docstring(child):
                    yield inner, ast.get_docstring(child)
                yield from walk(child, inner)
            elif (isinstance(child, ast.Expr) and isinstance(child.value, ast.Constant)
                  and isinstance(child.value.value, str)):
                yield cls, child.value.value
    yield from walk(tree, None)


def _references():
    """(file, module, class, role, target) of every reference in the package."""
    for path in sorted(PACKAGE.rglob("*.py")):
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(
            ".__init__")
        text = path.read_text()
        docs = list(_docstrings(ast.parse(text)))
        docs += [(None, line) for line in re.findall(r"^\s*#:(.*)$", text, flags=re.M)]
        for cls, doc in docs:
            for role, raw in ROLE.findall(doc):
                yield path.relative_to(ROOT), module, cls, role, _target(raw)


def test_the_scan_sees_the_package_references():
    """An empty scan would pass anything."""
    assert sum(1 for _ in _references()) > 150


def test_every_docstring_reference_resolves():
    dead = sorted({f"{path}: :{role}:`{target}`"
                   for path, module, cls, role, target in _references()
                   if dcl_refs.resolve(target, module, cls) is dcl_refs.MISSING})
    assert not dead, f"{len(dead)} dead references:\n" + "\n".join(dead)


@pytest.mark.parametrize("target, module, cls, found", [
    ("dcl_sym.core.params.check_fields", "dcl_sym.sim.scenario", None, True),
    ("dcl_sym.params.check_fields", "dcl_sym.sim.scenario", None, False),  # renamed away
    ("check_fields", "dcl_sym.core.params", None, True),
    ("~dcl_sym.sim.scenario.Scenario", None, None, True),
    ("Scenario.no_such_method", "dcl_sym.sim.scenario", None, False),
    ("dcl_sym.controllers.paper.\n    robust.pole_placement", None, None, False),  # wrapped
    ("v_r_range", "dcl_sym.controllers.base", "Controller", True),  # a dataclass field
    ("casadi.Function", "dcl_sym.core.calculus", None, True),
])
def test_the_lookup_follows_the_python_domain(target, module, cls, found):
    assert (dcl_refs.resolve(target, module, cls) is not dcl_refs.MISSING) is found


def test_an_object_shown_under_a_public_name_links_there():
    from dcl_sym.verify.engine import verify_claim

    assert dcl_refs.public_name(verify_claim) == "dcl_sym.verify_claim"
    assert dcl_refs.public_name(dcl_refs) is None
