"""Tests for :mod:`dcl_sym.sympy_bridge`: SX -> SymPy conversion and exact proofs."""

import casadi as ca
import mpmath
import numpy as np
import pytest
import sympy as sp

from dcl_sym.verify.sympy_bridge import (
    prove_nonpositive,
    prove_zero,
    simplify_residual,
    sx_to_sympy,
)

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


# --------------------------------------------------------------------------------------------
# prove_zero
# --------------------------------------------------------------------------------------------

a, b, t, w, x, y, z = sp.symbols("a b t w x y z", real=True)
kappa, delta, k1 = sp.symbols("kappa delta k1", positive=True)
theta, theta_r = sp.symbols("theta theta_r", real=True)

IDENTITIES = {
    "double_angle": sp.sin(2 * a) - 2 * sp.sin(a) * sp.cos(a),
    "cos_difference": sp.cos(a - b) - (sp.cos(a) * sp.cos(b) + sp.sin(a) * sp.sin(b)),
    "half_angle_sin": sp.sin(t) - 2 * sp.sin(t / 2) * sp.cos(t / 2),
    "half_and_full": sp.sin(t) ** 2
    + sp.cos(t / 2) ** 4
    - (1 - sp.sin(t / 2) ** 2) ** 2
    - 4 * sp.sin(t / 2) ** 2 * sp.cos(t / 2) ** 2,
    "quartic_half": sp.cos(t / 2) ** 4 - sp.sin(t / 2) ** 4 - sp.cos(t),
    "triple_angle": sp.sin(3 * t) - (3 * sp.sin(t) - 4 * sp.sin(t) ** 3),
    "thirds_and_halves": sp.sin(t / 2) * sp.cos(t / 3) - (sp.sin(5 * t / 6) + sp.sin(t / 6)) / 2,
    "rotated_error_angle": sp.cos(theta_r - theta) * sp.cos(theta)
    - sp.sin(theta_r - theta) * sp.sin(theta)
    - sp.cos(theta_r),
    "tan_addition": sp.tan(a + b) - (sp.tan(a) + sp.tan(b)) / (1 - sp.tan(a) * sp.tan(b)),
    "rational_derivative": sp.diff(w / (1 + w**2), w) - (1 - w**2) / (w**4 + 2 * w**2 + 1),
    "rational_sum": 1 / (w - 1) - 1 / (w + 1) - 2 / (w**2 - 1),
    "tanh_atoms_cancel": x * sp.tanh(kappa * (a + b)) - x * sp.tanh(kappa * a + kappa * b),
    "tanh_derivative": sp.diff(sp.tanh(kappa * x), x) - kappa * (1 - sp.tanh(kappa * x) ** 2),
    "log_cosh_derivative": sp.diff(sp.log(sp.cosh(kappa * x)), x) - kappa * sp.tanh(kappa * x),
    "atom_with_trig_argument": sp.exp(sp.sin(2 * a)) - sp.exp(2 * sp.sin(a) * sp.cos(a)),
    "opaque_trig_argument": sp.sin(x * y) ** 2 + sp.cos(x * y) ** 2 - 1,
    "piecewise_atom": sp.Piecewise((x, x > 0), (0, True)) * (sp.sin(2 * t) - sp.sin(t) * sp.cos(t))
    - sp.Piecewise((x, x > 0), (0, True)) * sp.sin(t) * sp.cos(t),
    "exp_sign": (sp.exp(x) + 1) * sp.exp(-x) - 1 - sp.exp(-x),
    "hyperbolic_pythagoras": sp.cosh(kappa * x) ** 2 - sp.sinh(kappa * x) ** 2 - 1,
    "sqrt_powers": sp.sqrt(1 + w**2) ** 3 - (1 + w**2) * sp.sqrt(1 + w**2),
    "constant_angle": sp.sin(t + sp.pi / 4) ** 2 + sp.cos(t + sp.pi / 4) ** 2 - 1,
    "paper_like": 2 * delta * k1 * w**2 * x / (1 + w**2)
    - 2 * delta * k1 * x * (1 - 1 / (1 + w**2))
    + sp.sin(theta / 2) ** 2 * 2
    - 1
    + sp.cos(theta),
}

NON_IDENTITIES = {
    "flipped_sign": sp.sin(2 * a) + 2 * sp.sin(a) * sp.cos(a),
    "cos_difference_wrong_sign": sp.cos(a - b) - (sp.cos(a) * sp.cos(b) - sp.sin(a) * sp.sin(b)),
    "pythagoras_plus_term": sp.sin(t) ** 2 + sp.cos(t) ** 2 - 1 + t / 7,
    "dropped_factor_w": sp.diff(w / (1 + w**2), w) - (1 - w) / (w**4 + 2 * w**2 + 1),
    "half_angle_factor": sp.sin(t) - sp.sin(t / 2) * sp.cos(t / 2),
    "different_tanh": sp.tanh(kappa * a) - sp.tanh(kappa * b),
    "tiny_rational": sp.sin(t) ** 2 + sp.cos(t) ** 2 - 1 + sp.Rational(1, 10**12),
    "abs_not_identity": sp.Abs(x) - x,
}


@pytest.mark.parametrize("expr", IDENTITIES.values(), ids=IDENTITIES.keys())
def test_prove_zero_true_identities(expr):
    assert prove_zero(expr)
    assert simplify_residual(expr) == 0


@pytest.mark.parametrize("expr", NON_IDENTITIES.values(), ids=NON_IDENTITIES.keys())
def test_prove_zero_rejects_near_identities(expr):
    assert not prove_zero(expr)
    assert simplify_residual(expr) != 0


def test_prove_zero_positive_and_realness():
    k = sp.Symbol("k", real=True)
    assert not prove_zero(sp.sqrt(k**2) - k)
    assert prove_zero(sp.sqrt(k**2) - k, positive=["k"])
    plain = sp.Symbol("p")  # no assumptions: treated as real
    assert prove_zero(sp.Abs(plain) ** 2 - plain**2)
    assert prove_zero(sp.conjugate(plain) - plain)


def test_prove_zero_undefined_everywhere_is_not_proven():
    expr = 1 / (sp.sin(t) ** 2 + sp.cos(t) ** 2 - 1)
    assert not prove_zero(expr)
    assert simplify_residual(expr) is sp.nan


def test_prove_zero_rejects_non_scalar():
    with pytest.raises(TypeError):
        prove_zero(sp.Matrix([x, y]))


def _rotated_error_problem():
    """CasADi derivative of a rotated error transform by jacobian, and a hand-written one."""
    names = ["x", "y", "theta", "x_r", "y_r", "theta_r"]
    x_, y_, th, xr, yr, thr = (ca.SX.sym(n) for n in names)
    v, om, vr, omr, kap = (ca.SX.sym(n) for n in ["v", "w", "v_r", "w_r", "kappa"])
    q = ca.vertcat(x_, y_, th, xr, yr, thr)
    qdot = ca.vertcat(v * ca.cos(th), v * ca.sin(th), om, vr * ca.cos(thr), vr * ca.sin(thr), omr)
    xe = ca.cos(th) * (xr - x_) + ca.sin(th) * (yr - y_)
    ye = -ca.sin(th) * (xr - x_) + ca.cos(th) * (yr - y_)
    te = thr - th
    xb = xe - ye * ca.sin(te / 2) / (1 + ye**2)
    transform = ca.vertcat(xe, ye, ca.sin(te / 2), xe / (1 + ye**2), xb, ca.tanh(kap * xb) * xe)
    by_jacobian = ca.mtimes(ca.jacobian(transform, q), qdot)

    xe_d = om * ye - v + vr * ca.cos(te)
    ye_d = -om * xe + vr * ca.sin(te)
    te_d = omr - om
    xb_d = (
        xe_d
        - (ye_d * ca.sin(te / 2) + ye * ca.cos(te / 2) * te_d / 2) / (1 + ye**2)
        + ye * ca.sin(te / 2) * 2 * ye * ye_d / (1 + ye**2) ** 2
    )
    by_hand = [
        xe_d,
        ye_d,
        ca.cos(te / 2) / 2 * te_d,
        xe_d / (1 + ye**2) - 2 * xe * ye * ye_d / (1 + ye**2) ** 2,
        xb_d,
        (1 - ca.tanh(kap * xb) ** 2) * kap * xb_d * xe + ca.tanh(kap * xb) * xe_d,
    ]
    inputs = [q, v, om, vr, omr, kap]
    return by_jacobian, by_hand, inputs, (ye, te, om)


def test_prove_zero_casadi_generated_identity():
    by_jacobian, by_hand, inputs, _ = _rotated_error_problem()
    residual = by_jacobian - ca.vertcat(*by_hand)
    assert ca.Function("r", inputs, [residual]).n_instructions() > 150
    converted = sx_to_sympy(residual, inputs, positive=["kappa"])
    for entry in converted:
        assert prove_zero(entry)


def test_casadi_generated_near_identity_and_its_residual():
    by_jacobian, by_hand, inputs, (ye, te, _) = _rotated_error_problem()
    # typo: the (1 + ye**2)**2 term of the hand-written derivative loses its factor 2
    dropped = ye * ca.sin(te / 2) * ye * by_hand[1] / (1 + ye**2) ** 2
    residual = sx_to_sympy(by_jacobian[4] - (by_hand[4] - dropped), inputs)[0]
    assert not prove_zero(residual)
    expected = sx_to_sympy(dropped, inputs)[0]
    assert prove_zero(residual - expected)
    assert prove_zero(simplify_residual(residual) - expected)


# --------------------------------------------------------------------------------------------
# simplify_residual
# --------------------------------------------------------------------------------------------


def test_simplify_residual_rational_is_factored():
    xb = sp.Symbol("xb", real=True)
    messy = (
        2 * delta * k1 * x * xb * (w**2 - w) / (w**2 + 1)
        + sp.sin(theta) ** 2
        + sp.cos(theta) ** 2
        - 1
    )
    residual = simplify_residual(messy)
    assert residual == 2 * delta * k1 * w * x * (w - 1) * xb / (w**2 + 1)
    assert "Dummy" not in sp.srepr(residual)
    assert r"\delta" in sp.latex(residual)


def test_simplify_residual_trig_maps_back_to_base_angles():
    assert simplify_residual(sp.sin(2 * t) - sp.sin(t)) == (2 * sp.cos(t) - 1) * sp.sin(t)
    assert simplify_residual(sp.sin(t) - sp.sin(t / 2)) == (2 * sp.cos(t / 2) - 1) * sp.sin(t / 2)


def test_simplify_residual_cancels_denominators_modulo_pythagoras():
    by_jacobian, by_hand, inputs, _ = _rotated_error_problem()
    residual = sx_to_sympy(by_jacobian[4] - by_hand[4], inputs)[0]
    extra = sp.Symbol("w", real=True) * sp.sin(sp.Symbol("theta", real=True))
    simplified = simplify_residual(residual + extra)
    assert sp.count_ops(simplified) < 10
    assert prove_zero(simplified - extra)


@pytest.mark.parametrize("expr", NON_IDENTITIES.values(), ids=NON_IDENTITIES.keys())
def test_simplify_residual_has_the_value_of_its_input(expr):
    residual = simplify_residual(expr)
    assert not any(isinstance(s, sp.Dummy) for s in residual.free_symbols)
    rng = np.random.default_rng(7)
    symbols = sorted(expr.free_symbols, key=str)
    for _ in range(5):
        point = {s: sp.Float(rng.uniform(0.1, 0.9)) for s in symbols}
        assert complex(residual.evalf(30, subs=point)) == pytest.approx(
            complex(expr.evalf(30, subs=point)), rel=1e-12, abs=1e-14
        )


def test_simplify_residual_hyperbolic_and_exponential():
    residual = simplify_residual(sp.tanh(kappa * x) - kappa * x)
    assert not residual.has(sp.tanh)  # tanh is shown through its cosh/sinh pair
    expected = (sp.sinh(kappa * x) - kappa * x * sp.cosh(kappa * x)) / sp.cosh(kappa * x)
    assert sp.simplify(residual - expected) == 0
    residual = simplify_residual(sp.exp(-y) + y)
    assert residual.has(sp.exp(y))  # exp(-y) is 1/exp(y)
    assert sp.simplify(residual - sp.exp(-y) - y) == 0


def test_prove_zero_does_not_relate_distinct_atoms():
    assert not prove_zero(sp.cosh(x) - (sp.exp(x) + sp.exp(-x)) / 2)
    assert not prove_zero(sp.atan(x) + sp.atan(1 / x) - sp.pi / 2)


# --------------------------------------------------------------------------------------------
# prove_nonpositive
# --------------------------------------------------------------------------------------------

k2, k3, k4, sigma1, sigma2 = sp.symbols("k2 k3 k4 sigma1 sigma2", positive=True)
s1, s2, xbar = sp.symbols("s1 s2 xb", real=True)

NONPOSITIVE = {
    "lyapunov_motion": -k2 * xbar**2
    - k1 * y**2 * 2 * delta * w**2 / (1 + w**2)
    - k4 / k3 * sp.sin(theta / 2) ** 2,
    "lyapunov_force": -sigma1 * (s1 * sp.tanh(kappa * s1) + s2 * sp.tanh(kappa * s2))
    - sigma2 * (s1**2 + s2**2),
    "tanh_of_negative_multiple": x * sp.tanh(-kappa * x),
    "tanh_of_sum": -(s1 - s2) * sp.tanh(kappa * (s1 - s2)),
    "atan_and_sinh": -x * sp.atan(2 * x) - sp.sinh(kappa * y) * y**3,
    "needs_expansion": -x * (x + sp.tanh(kappa * x)),
    "square_of_sum": -((x + y) ** 2),
    "zero": sp.Integer(0),
}

NOT_NONPOSITIVE = {
    "indefinite_quadratic": -(x**2) + x * y,
    "tanh_of_other_variable": x * sp.tanh(kappa * y),
    "tanh_positive_sign": x * sp.tanh(kappa * x),
    "expanded_square": -(x**2) - 2 * x * y - y**2,  # true, but not structurally provable
    "unknown_gain_sign": -x * sp.tanh(z * x),
    "positive_constant": sp.Integer(1),
}


@pytest.mark.parametrize("expr", NONPOSITIVE.values(), ids=NONPOSITIVE.keys())
def test_prove_nonpositive_true(expr):
    assert prove_nonpositive(expr)


@pytest.mark.parametrize("expr", NOT_NONPOSITIVE.values(), ids=NOT_NONPOSITIVE.keys())
def test_prove_nonpositive_false_when_not_proven(expr):
    assert not prove_nonpositive(expr)


def test_prove_nonpositive_positive_names_and_plain_symbols():
    g, u = sp.symbols("g u")  # no assumptions: u is taken real, g only by name
    assert prove_nonpositive(-(u**2))
    assert not prove_nonpositive(-u * sp.tanh(g * u))
    assert prove_nonpositive(-u * sp.tanh(g * u), positive=["g"])
    assert prove_nonpositive(-g * u**2 - 3 * u * sp.tanh(g * u / 2), positive=["g"])
