"""The named layouts of the closed-loop vectors, and the scan that keeps every other
module from reading those vectors by a number."""

import ast
from pathlib import Path

import pytest

from dcl_sym.codegen.build import layout_header
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.closed_loop import (
    PLANT_PARAM_NAMES,
    REF_NAMES,
    output_layout,
    state_layout,
    state_names,
)
from dcl_sym.controllers.layout import (
    MEASUREMENT,
    NOISE_DRAWS,
    PLANT_PARAMS,
    PLANT_STATE,
    REFERENCE,
    held_row,
    layout_defines,
)

PACKAGE = Path(__file__).parents[2] / "dcl_sym"
#: The names the package gives the closed-loop vectors (state, plant state, parameters,
#: reference sample and signals, the sampled loop's rows) and the attributes that hold them.
VECTORS = {"X", "X0", "Y", "Y_next", "p_plant", "ref", "held", "x_end", "now", "signals",
           "given"}
ATTRIBUTES = {"x", "held", "x_rec", "x_end", "history"}


def _numeric(node: ast.AST) -> bool:
    if isinstance(node, ast.Constant):
        return isinstance(node.value, int) and not isinstance(node.value, bool)
    if isinstance(node, ast.UnaryOp):
        return _numeric(node.operand)
    if isinstance(node, ast.BinOp):
        return _numeric(node.left) or _numeric(node.right)
    return False


def _by_number(index: ast.AST) -> bool:
    """An index that is a number, a slice with a numeric bound, or a tuple or list of
    them."""
    if isinstance(index, (ast.Tuple, ast.List)):
        return any(_by_number(e) for e in index.elts)
    if isinstance(index, ast.Slice):
        return any(_numeric(b) for b in (index.lower, index.upper) if b is not None)
    return _numeric(index)


def numbered_reads(source: str) -> list[str]:
    """The subscripts of the closed-loop vectors by a number in ``source``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Subscript):
            continue
        value = node.value
        vector = (isinstance(value, ast.Name) and value.id in VECTORS) or (
            isinstance(value, ast.Attribute) and value.attr in ATTRIBUTES)
        if vector and _by_number(node.slice):
            found.append(f"{node.lineno}: {ast.unparse(node)}")
    return found


def test_the_scan_finds_reads_by_number():
    assert numbered_reads("q = X[0:3]\nn = X[5 + n]\nv = sol.x[:, 3]\nm = p_plant[5]") == [
        "1: X[0:3]", "2: X[5 + n]", "3: sol.x[:, 3]", "4: p_plant[5]"]
    assert numbered_reads("q = X[layout['q']]\nv = Y[:, PLANT_STATE['nu']]\nw = other[0]") == []


def test_no_module_but_the_layouts_reads_a_closed_loop_vector_by_a_number():
    offenders = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        name = path.relative_to(PACKAGE).as_posix()
        if name == "controllers/layout.py":
            continue
        found = numbered_reads(path.read_text())
        if found:
            offenders[name] = found
    assert not offenders, f"read a closed-loop vector by name (dcl_sym.controllers.layout), " \
                          f"not by number: {offenders}"


def test_the_layouts_are_the_names_the_functions_use():
    assert PLANT_STATE.names == ("x", "y", "theta", "v", "omega", "theta_r")
    assert PLANT_PARAM_NAMES == PLANT_PARAMS.names and REF_NAMES == REFERENCE.names
    assert PLANT_STATE["nu"] == slice(3, 5) and PLANT_STATE["theta_r"] == 5
    assert NOISE_DRAWS == MEASUREMENT.width == 5
    for controller in CONTROLLERS.values():
        layout = state_layout(controller)
        assert layout.names == state_names(controller)
        assert layout["xc"] == slice(5, 5 + len(controller.state))
        sizes = dict(output_layout(controller))
        row = held_row(controller.state_names,
                       [(n, sizes[n]) for n in controller.built.outputs], measured=True)
        assert row.names[-5:] == ("x", "y", "theta", "v", "omega")
    with pytest.raises(KeyError, match="the plant state has no block 'xc'"):
        PLANT_STATE["xc"]


def test_the_c_header_is_printed_from_the_layouts():
    header = layout_header()
    for name, value in layout_defines().items():
        assert f"#define {name} {value}\n" in header
    assert "#define DCL_NX 6\n" in header and "#define DCL_NOISE_DRAWS 5\n" in header
