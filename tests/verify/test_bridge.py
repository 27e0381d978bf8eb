"""Tests for :mod:`dcl_sym.verify.bridge`: SX -> SymPy conversion."""

import casadi as ca
import mpmath
import numpy as np
import pytest
import sympy as sp

from dcl_sym.verify.bridge import sx_to_sympy

# --------------------------------------------------------------------------------------------
# sx_to_sympy
# --------------------------------------------------------------------------------------------

REQUIRED_OPS = {
    "OP_ADD", "OP_SUB", "OP_MUL", "OP_DIV", "OP_NEG", "OP_SQ", "OP_TWICE", "OP_INV",
    "OP_SQRT", "OP_POW", "OP_CONSTPOW", "OP_SIN", "OP_COS", "OP_TAN", "OP_TANH", "OP_SINH",
    "OP_COSH", "OP_EXP", "OP_LOG", "OP_ATAN", "OP_ATAN2", "OP_ASIN", "OP_ACOS", "OP_FABS",
    "OP_SIGN", "OP_FMIN", "OP_FMAX", "OP_IF_ELSE_ZERO", "OP_LT", "OP_LE", "OP_EQ", "OP_NE",
    "OP_NOT", "OP_AND", "OP_OR", "OP_COPYSIGN", "OP_ERF", "OP_HYPOT",
    # extras handled by the converter
    "OP_ASINH", "OP_ACOSH", "OP_ATANH", "OP_FLOOR", "OP_CEIL", "OP_LOG1P", "OP_EXPM1",
    "OP_ERFINV",
}  # fmt: skip


def _op_names(function: ca.Function) -> set[str]:
    code_to_name = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}
    return {code_to_name[function.instruction_id(k)] for k in range(function.n_instructions())}


def _all_ops_expression():
    """Inputs and a 5x2 expression nesting every supported op (valid for inputs in (0, 1))."""
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    v = ca.SX.sym("v", 2)
    s = ca.sin(a * b + v[0]) * ca.cos(b - v[1]) + ca.tan(a / 3)
    h = ca.tanh(s * b) - ca.sinh(a) * ca.cosh(v[1]) / ca.exp(b * s)
    inverse = ca.log(a + 2) * ca.atan(h) + ca.atan2(a - v[0], b) + ca.asin(a / 2) - ca.acos(b / 2)
    nonsmooth = ca.fabs(a - b) * ca.sign(v[0] - b) + ca.fmin(a, v[0]) * ca.fmax(h, v[1])
    algebra = ca.sqrt(a + 1) + b * b + (v[0] + v[0]) + 1 / (a + 3) + ca.exp(-s) + a**b + a**0.3
    logic = (
        ca.if_else(a < b, v[0], v[1] * h)
        + ca.if_else(a <= v[1], 1, 2)
        + (a == b)
        + (a != b)
        + ca.logic_not(a < v[0])
        + ca.logic_and(a < b, v[0] < v[1])
        + ca.logic_or(a < b, v[1] < v[0])
    )
    special = (
        ca.copysign(a, b - 0.5) * ca.erf(h)
        + ca.hypot(a, b)
        + ca.floor(3 * a)
        + ca.ceil(3 * b)
        + ca.asinh(s)
        + ca.acosh(b + 2)
        + ca.atanh(a / 2)
        + ca.log1p(a)
        + ca.expm1(b)
        + ca.erfinv(b / 2)
    )
    expr = ca.vertcat(
        ca.horzcat(s, h),
        ca.horzcat(inverse, nonsmooth),
        ca.horzcat(algebra, logic),
        ca.horzcat(special, s * logic - special / (1 + algebra**2)),
        ca.horzcat(inverse * nonsmooth, ca.sqrt(h**2 + special**2)),
    )
    return [a, b, v], expr


def test_every_supported_op_matches_casadi_numerically():
    inputs, expr = _all_ops_expression()
    function = ca.Function("f", inputs, [expr])
    assert REQUIRED_OPS <= _op_names(function)

    converted = sx_to_sympy(expr, inputs)
    assert converted.shape == (5, 2)
    symbols = sp.symbols("a b v_0 v_1", real=True)
    assert converted.free_symbols == set(symbols)
    numeric = sp.lambdify(symbols, converted, modules=[{"erfinv": mpmath.erfinv}, "numpy", "math"])

    rng = np.random.default_rng(20240611)
    for _ in range(25):
        a, b, v0, v1 = rng.uniform(0.05, 0.95, 4)
        expected = np.array(function(a, b, [v0, v1]), dtype=float)
        actual = np.array(numeric(a, b, v0, v1), dtype=float)
        np.testing.assert_allclose(actual, expected, rtol=1e-12, atol=1e-12)


def test_sparse_matrix_shape_and_structural_zeros():
    a = ca.SX.sym("a")
    d = ca.SX.sym("d", ca.Sparsity.diag(2))
    expr = ca.SX(3, 2)
    expr[0, 1] = a * d[1, 1]
    expr[2, 0] = ca.sin(a) + d[0, 0]
    assert expr.nnz() == 2

    converted = sx_to_sympy(expr, [a, d])
    a_, d0, d1 = sp.symbols("a d_0 d_1", real=True)
    assert converted == sp.Matrix([[0, a_ * d1], [0, 0], [sp.sin(a_) + d0, 0]])


def test_row_vector_orientation_and_constant_output():
    x = ca.SX.sym("x", 3)
    converted = sx_to_sympy(x.T * 2, [x])
    assert converted == sp.Matrix([[2 * s for s in sp.symbols("x_0 x_1 x_2", real=True)]])
    assert converted.shape == (1, 3)
    assert sx_to_sympy(ca.SX(2, 2), []) == sp.zeros(2, 2)


def test_symbol_names_and_positive_assumptions():
    theta_e, k = ca.SX.sym("theta_e"), ca.SX.sym("k")
    converted = sx_to_sympy(k * ca.sin(theta_e / 2), [theta_e, k], positive=["k"])
    theta_sym = sp.Symbol("theta_e", real=True)
    k_sym = sp.Symbol("k", positive=True)
    assert converted[0] == k_sym * sp.sin(theta_sym / 2)
    assert converted[0].free_symbols == {theta_sym, k_sym}
    # positivity is used by SymPy's own simplification
    assert sx_to_sympy(ca.sqrt(k**2), [k], positive=["k"])[0] == k_sym
    assert sx_to_sympy(ca.sqrt(k**2), [k])[0] == sp.Abs(sp.Symbol("k", real=True))


def test_same_name_gives_same_symbol():
    first, second = ca.SX.sym("w"), ca.SX.sym("w")
    left = sx_to_sympy(first, [first])[0]
    right = sx_to_sympy(second, [second])[0]
    assert left == right == sp.Symbol("w", real=True)


def _fmod_node():
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    return ca.fmod(a, b), [a, b]


def _call_node():
    y = ca.SX.sym("y")
    g = ca.Function("g", [y], [ca.sin(y) * 2])
    return g.call([y], False, True)[0], [y]


@pytest.mark.parametrize(("build", "name"), [(_fmod_node, "OP_FMOD"), (_call_node, "OP_CALL")])
def test_unsupported_op_raises_with_its_name(build, name):
    expr, inputs = build()
    with pytest.raises(NotImplementedError, match=name):
        sx_to_sympy(expr, inputs)


def test_invalid_inputs_raise_value_error():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    with pytest.raises(ValueError, match="purely symbolic"):
        sx_to_sympy(x, [2 * x])
    with pytest.raises(ValueError, match="free"):
        sx_to_sympy(x * y, [x])


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (0.5, sp.Rational(1, 2)),
        (3.0, sp.Integer(3)),
        (-1.5, sp.Rational(-3, 2)),
        (0.25, sp.Rational(1, 4)),
        (0.1, sp.Rational(1, 10)),
        (1e300, sp.Integer(int(1e300))),
        (float("inf"), sp.oo),
    ],
)
def test_exact_constants(value, expected):
    result = sx_to_sympy(ca.SX(value), [])[0]
    assert result == expected
    assert type(result) is type(expected)


@pytest.mark.parametrize("value", [2.0**-30, 1 / 3, 1e-300, np.pi, 123456.789, -2.0e-7])
def test_awkward_constants_keep_their_float_value(value):
    result = sx_to_sympy(ca.SX(value), [])[0]
    assert result.is_Rational or result.is_Float
    assert float(result) == value


def test_exact_constants_inside_expressions():
    x = ca.SX.sym("x")
    converted = sx_to_sympy(0.5 * x + 3.0, [x])[0]
    assert converted == sp.Symbol("x", real=True) / 2 + 3
