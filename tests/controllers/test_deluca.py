"""De Luca, Oriolo & Vendittelli (2001) with the computed-torque inner loop: ``deluca_ct``."""

import math

import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers import deluca as dl
from dcl_sym.controllers._computed_torque import nu_c_rate
from dcl_sym.core import symbols as sym
from dcl_sym.core.model import plant_acceleration
from dcl_sym.verify.engine import BOX, VerifyOptions, evaluate, verify_claim


def _verify(claim, opts):
    """The claim verified as `deluca_ct`'s, as :func:`dcl_sym.all_claims` states it."""
    return verify_claim(CONTROLLERS["deluca_ct"].own(claim), opts)


FAST = VerifyOptions(samples=1000, starts=4)
ROBOT = {"m": 3.0, "I": 0.1, "R": 0.25, "r": 0.3, "d": 0.1}
GAINS = {"k1": 2.2, "k2": 2.0, "k3": 2.2, "k4v": 20.0, "k4w": 20.0}


def _eval(expr, values):
    names = {s.name() for s in ca.symvar(expr)}
    return evaluate(expr, {n: values[n] for n in names})


def _values(rng, **fixed):
    names = ["x_e", "y_e", "theta_e", "v", "omega", "v_r", "omega_r", "v_r_dot",
             "omega_r_dot", "v_r_ddot", "omega_r_ddot"]
    return {**{n: float(rng.uniform(-2, 2)) for n in names}, **ROBOT, **GAINS, **fixed}


def test_registry_entry():
    c = CONTROLLERS["deluca_ct"]
    assert c is dl.DELUCA_CT
    assert c.state == ()
    assert c.heading_period == pytest.approx(2 * math.pi)
    assert c.param_names[5:] == ("k1", "k2", "k3", "k4v", "k4w")


def test_default_gains_are_wpilibs_at_the_figure_eights_speed():
    gains = dl.DeLucaCTGains()
    b, zeta, v_r = 2.0, 0.7, 1.1  # RamseteController defaults; omega_r = 0
    assert gains.k2 == b
    assert gains.k1 == gains.k3 == pytest.approx(2 * zeta * math.sqrt(b) * v_r, abs=0.03)


def test_gains_must_be_positive():
    with pytest.raises(ValueError, match=r"`k2` must be > 0 \(De Luca et al. 2001: k2 > 0\), "
                                         r"got -2.0"):
        dl.DeLucaCTGains(k2=-2.0)


def test_law_at_known_points():
    nu_c = dl.deluca_nu_c(sym.q_e, sym.nu_r)
    values = {"x_e": 0.0, "y_e": 0.0, "theta_e": 0.0, "v_r": -0.8, "omega_r": 0.4, **GAINS}
    np.testing.assert_allclose(_eval(nu_c, values), [-0.8, 0.4])
    values.update(x_e=0.2, y_e=-0.2, theta_e=-math.pi / 2)
    sinc = math.sin(-math.pi / 2) / (-math.pi / 2)
    expected = [2.2 * 0.2, 0.4 + 2.0 * -0.8 * sinc * -0.2 + 2.2 * -math.pi / 2]
    np.testing.assert_allclose(_eval(nu_c, values), expected, atol=1e-12)


def test_heading_is_wrapped_so_the_law_is_2pi_periodic():
    nu_c = dl.deluca_nu_c(sym.q_e, sym.nu_r)
    base = {"x_e": 0.1, "y_e": 0.3, "v_r": 1.1, "omega_r": 0.0, **GAINS}
    for theta in (-3.0, -0.5, 0.0, 1e-6, 2.5):
        np.testing.assert_allclose(_eval(nu_c, {**base, "theta_e": theta}),
                                   _eval(nu_c, {**base, "theta_e": theta + 4 * math.pi}),
                                   rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("theta", [0.0, 1e-9, -5e-5, 2e-4, 0.7, -3.1, 2 * math.pi, 7.0])
def test_sinc_is_finite_and_exact(theta):
    wrapped = math.atan2(math.sin(theta), math.cos(theta))
    value = _eval(dl.sinc(sym.theta_e), {"theta_e": theta})[0]
    assert value == pytest.approx(np.sinc(wrapped / math.pi), rel=1e-12, abs=1e-15)


def test_torque_and_its_rate_are_finite_at_the_goal():
    tau = CONTROLLERS["deluca_ct"].built.tau
    jac = ca.jacobian(tau, sym.q_e)
    values = {**_values(np.random.default_rng(0)), "x_e": 0.0, "y_e": 0.0, "theta_e": 0.0}
    assert np.all(np.isfinite(_eval(tau, values)))
    assert np.all(np.isfinite(_eval(jac, values)))


def test_computed_torque_identity_on_random_points():
    rng = np.random.default_rng(2)
    c = CONTROLLERS["deluca_ct"]
    nu_dot = plant_acceleration(ca.SX.zeros(3), sym.nu, c.built.tau, ca.SX.zeros(2))
    nu_c_dot = nu_c_rate(c.built.nu_c)
    for _ in range(20):
        values = _values(rng)
        e = _eval(c.built.nu_c - sym.nu, values)
        np.testing.assert_allclose(_eval(nu_c_dot - nu_dot, values), -20.0 * e,
                                   rtol=1e-9, atol=1e-9)


def test_V_dot_proven_for_any_sign_of_v_r():
    claim = dl.claim_deluca_V_dot()
    assert claim.box.get("v_r", BOX["v_r"])[0] < 0 < claim.box.get("v_r", BOX["v_r"])[1]
    result = _verify(claim, FAST)
    assert result.status == "proven", result.detail
    sign = result.checks[1]
    assert sign.definiteness == "negative semidefinite"
    assert abs(sign.witness["x_e"]) < 1e-6 and abs(sign.witness["theta_e"]) < 1e-6


def test_guarded_sinc_agrees_with_the_exact_one():
    assert _verify(dl.claim_deluca_sinc(), FAST).status == "holds-numerically"


def test_computed_torque_and_composite_claims():
    assert _verify(dl.claim_deluca_ct(), FAST).status == "proven"
    published = _verify(dl.claim_deluca_composite(), FAST)
    assert published.status == "conditional", published.detail
    point = published.counterexample
    assert 4 * point["k1"] * point["k4v"] < point["k2"] or 4 * point["k3"] * point["k4w"] < 1
    corrected = _verify(dl.claim_deluca_composite(corrected=True), FAST)
    assert corrected.status == "proven", corrected.detail


def _gain(name: str) -> ca.SX:
    """The descriptor's symbol of the gain ``name`` (the one the laws are written in)."""
    return dl.DELUCA_CT.gain_symbols[dl.DELUCA_CT.gain_names.index(name)]


@pytest.mark.parametrize("gain", ["k1", "k3"])
def test_flipped_gain_in_the_law_is_caught(gain):
    gain = _gain(gain)
    exact = ca.substitute(dl.deluca_nu_c(sym.q_e, sym.nu_r, guarded=False), gain, -gain)
    mutated = ca.substitute(dl.deluca_nu_c(sym.q_e, sym.nu_r), gain, -gain)
    result = _verify(dl.claim_deluca_V_dot(mutated, exact), FAST)
    assert result.status == "falsified"
    assert result.counterexample


def test_dropped_sinc_is_caught():
    K2, K3 = _gain("k2"), _gain("k3")
    # omega_c with y_e instead of sinc(theta_e) y_e: V_dot is no longer the published one
    nu_c = dl.deluca_nu_c(sym.q_e, sym.nu_r)
    mutated = ca.vertcat(nu_c[0], sym.omega_r + K2 * sym.v_r * sym.y_e
                         + K3 * dl.wrapped_heading(sym.theta_e))
    assert _verify(dl.claim_deluca_V_dot(mutated), FAST).status == "falsified"
