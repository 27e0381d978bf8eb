"""Tests for :mod:`dcl_sym.verify.prover`: exact proofs of identities and signs."""

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from dcl_sym.verify.bridge import sx_to_sympy
from dcl_sym.verify.prover import prove_nonpositive, prove_zero, simplify_residual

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


def test_the_half_angle_shortcut_proves_only_identities():
    from dcl_sym.verify.prover import _zero_by_half_angles

    x, y = sp.symbols("x y", real=True)
    law = sp.sin(x) * y / (1 + sp.cos(x) ** 2) + sp.cos(x / 2)
    compiled = (2 * sp.sin(x / 2) * sp.cos(x / 2) * y / (1 + (1 - 2 * sp.sin(x / 2) ** 2) ** 2)
                + sp.cos(x / 2))
    assert _zero_by_half_angles(law - compiled) and prove_zero(law - compiled)
    # the same with a wrong sign or a wrong half angle: not zero, and not proven
    wrong = compiled.subs(y, -y)
    assert not _zero_by_half_angles(law - wrong) and not prove_zero(law - wrong)
    assert not _zero_by_half_angles(sp.sin(x) - 2 * sp.sin(x / 2) * sp.cos(x / 3))
    assert not prove_zero(sp.sin(x) - 2 * sp.sin(x / 2) * sp.cos(x / 3))
    # nothing to rewrite: the shortcut proves nothing, the canonical form decides
    assert not _zero_by_half_angles(sp.sin(x) ** 2 + sp.cos(x) ** 2 - 1)
    assert prove_zero(sp.sin(x) ** 2 + sp.cos(x) ** 2 - 1)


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


def test_the_dag_replacement_is_xreplace():
    from dcl_sym.verify.prover import _replace

    e = x
    for _ in range(8):  # each level uses the one below twice: a tree of 2^8 copies
        e = sp.sin(e) * y + e**2
    rules = {x: a + 1, sp.sin(x): sp.cos(b)}
    assert _replace(e, rules) == e.xreplace(rules)
    assert _replace(e, {}) is e and _replace(e, {z: 1}) is e  # nothing to replace: itself
