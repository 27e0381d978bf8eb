"""Kanayama et al. (1990) and Fierro & Lewis (1997): ``kanayama_ct``."""

import math

import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers import kanayama as kan
from dcl_sym.controllers._computed_torque import (
    backstepping_term,
    computed_torque,
    k4v,
    k4w,
    nu_c_rate,
)
from dcl_sym.core import symbols as sym
from dcl_sym.core.model import plant_acceleration
from dcl_sym.verify.engine import VerifyOptions, evaluate, verify_claim


def _verify(claim, opts):
    """The claim verified as `kanayama_ct`'s, as :func:`dcl_sym.all_claims` states it."""
    return verify_claim(CONTROLLERS["kanayama_ct"].own(claim), opts)


FAST = VerifyOptions(samples=1000, starts=4)
ROBOT = {"m": 3.0, "I": 0.1, "R": 0.25, "r": 0.3, "d": 0.1}
GAINS = {"K_x": 10.0, "K_y": 64.0, "K_theta": 16.0, "k4v": 20.0, "k4w": 20.0}


def _values(rng, **fixed):
    """Random values of every symbol the laws use, robot and gains at their defaults."""
    names = ["x_e", "y_e", "theta_e", "v", "omega", "v_r", "omega_r", "v_r_dot",
             "omega_r_dot", "v_r_ddot", "omega_r_ddot", "e_v", "e_omega"]
    values = {n: float(rng.uniform(-2, 2)) for n in names}
    return {**values, **ROBOT, **GAINS, **fixed}


def _eval(expr, values):
    names = {s.name() for s in ca.symvar(expr)}
    return evaluate(expr, {n: values[n] for n in names})


def test_registry_entry():
    c = CONTROLLERS["kanayama_ct"]
    assert c is kan.KANAYAMA_CT
    assert c.state == () and c.integrators == ()
    assert c.heading_period == pytest.approx(2 * math.pi)
    assert c.param_names == ("m", "I", "R", "r", "d", "K_x", "K_y", "K_theta", "k4v", "k4w")
    # the laws are written in the descriptor's own gain symbols
    laws = c.built
    used = {s.name() for s in ca.symvar(laws.tau)}
    assert {"K_x", "K_y", "K_theta", "k4v", "k4w"} <= used
    assert laws.xc_dot.numel() == 0


def test_default_gains_are_kanayamas_in_si_units():
    gains = kan.KanayamaCTGains()
    # 10 1/s, 6.4e-3 1/cm^2, 0.16 1/cm; critical damping K_y = K_theta^2 / 4
    assert (gains.K_x, gains.K_y, gains.K_theta) == (10.0, 64.0, 16.0)
    assert gains.K_y == pytest.approx(gains.K_theta**2 / 4)
    assert kan.KanayamaGains().K_y == 64.0


@pytest.mark.parametrize("field", ["K_x", "K_y", "K_theta"])
def test_gains_must_be_positive(field):
    with pytest.raises(ValueError, match=rf"`{field}` must be > 0 \(Kanayama et al. 1990: "
                                         rf"{field} > 0\), got -1.0"):
        kan.KanayamaCTGains(**{field: -1.0})


def test_k4_must_be_positive():
    with pytest.raises(ValueError, match=r"`k4w` must be > 0 \(Fierro & Lewis 1997: K_4 > 0\)"
                                         r", got 0.0"):
        kan.KanayamaCTGains(k4w=0.0)


def test_law_at_known_points():
    nu_c = kan.kanayama_nu_c(sym.q_e, sym.nu_r)
    values = {"x_e": 0.0, "y_e": 0.0, "theta_e": 0.0, "v_r": 1.1, "omega_r": -0.3, **GAINS}
    np.testing.assert_allclose(_eval(nu_c, values), [1.1, -0.3])
    values.update(x_e=0.2, y_e=-0.2, theta_e=-math.pi / 2)
    # v_c = v_r cos(-pi/2) + 10 * 0.2; omega_c = -0.3 + 1.1 (64 (-0.2) + 16 sin(-pi/2))
    np.testing.assert_allclose(_eval(nu_c, values), [2.0, -0.3 + 1.1 * (-12.8 - 16.0)],
                               atol=1e-12)


def test_computed_torque_identity_on_random_points():
    rng = np.random.default_rng(2)
    c = CONTROLLERS["kanayama_ct"]
    nu_dot = plant_acceleration(ca.SX.zeros(3), sym.nu, c.built.tau, ca.SX.zeros(2))
    e_nu_dot = nu_c_rate(c.built.nu_c) - nu_dot
    for _ in range(20):
        values = _values(rng)
        e = _eval(c.built.nu_c - sym.nu, values)
        np.testing.assert_allclose(_eval(e_nu_dot, values), -20.0 * e, rtol=1e-9, atol=1e-9)


def test_laws_are_2pi_periodic_in_theta_e():
    rng = np.random.default_rng(3)
    tau = CONTROLLERS["kanayama_ct"].built.tau
    values = _values(rng)
    shifted = {**values, "theta_e": values["theta_e"] + 2 * math.pi}
    np.testing.assert_allclose(_eval(tau, values), _eval(tau, shifted), rtol=1e-9)


def test_kanayama_V_dot_identity_proven_and_semidefinite():
    result = _verify(kan.claim_kanayama_V_dot(), FAST)
    assert result.status == "proven", result.detail
    identity, sign = result.checks
    assert identity.proven and sign.proven
    assert sign.definiteness == "negative semidefinite"
    # the witness: V_dot = 0 with x_e = theta_e = 0 and y_e away from 0
    w = sign.witness
    assert abs(w["x_e"]) < 1e-6 and abs(w["theta_e"]) < 1e-6 and abs(w["y_e"]) > 0.1


def test_kanayama_sign_fails_for_reversing_references():
    result = _verify(kan.claim_kanayama_reversing(), FAST)
    assert result.status == "falsified"
    point = result.counterexample
    assert point["v_r"] < 0
    assert _eval(kan.claim_kanayama_reversing().checks[0].expr, point)[0] > 0


def test_computed_torque_claim_proven():
    assert _verify(kan.claim_fierro_lewis_ct(), FAST).status == "proven"


def test_composite_as_published_holds_only_under_the_gain_condition():
    claim = kan.claim_fierro_lewis_composite()
    result = _verify(claim, FAST)
    assert result.status == "conditional", result.detail
    assert result.checks[0].proven  # the cross term is derived exactly
    point = result.counterexample
    # the counterexample violates the gain condition
    assert (4 * point["K_x"] * point["k4v"] < 1
            or 4 * point["v_r"] * point["K_theta"] * point["K_y"] * point["k4w"] < 1)
    assert "4 K_x k4v >= 1" in claim.condition_text


def test_composite_with_the_cross_term_proven():
    result = _verify(kan.claim_fierro_lewis_corrected(), FAST)
    assert result.status == "proven", result.detail
    assert result.checks[1].definiteness == "negative semidefinite"


def test_flipped_gain_in_the_law_is_caught():
    mutated = ca.substitute(kan.kanayama_nu_c(sym.q_e, sym.nu_r), kan.K_x, -kan.K_x)
    result = _verify(kan.claim_kanayama_V_dot(mutated), FAST)
    assert result.status == "falsified"
    assert result.counterexample


def test_flipped_k4_in_the_torque_is_caught():
    nu_c = kan.kanayama_nu_c(sym.q_e, sym.nu_r)
    tau = computed_torque(nu_c, ca.vertcat(-k4v, k4w))
    assert _verify(kan.claim_fierro_lewis_ct(tau=tau), FAST).status == "falsified"


def test_flipped_cross_term_is_caught():
    nu_c = kan.kanayama_nu_c(sym.q_e, sym.nu_r)
    tau = computed_torque(nu_c, ca.vertcat(k4v, k4w),
                              -backstepping_term(kan.kanayama_V(sym.q_e)))
    assert _verify(kan.claim_fierro_lewis_corrected(tau), FAST).status == "falsified"


def test_claims_are_the_modules_claims():
    ids = [c.id for c in CONTROLLERS["kanayama_ct"].claims()]
    assert ids == ["kanayama_Vdot", "kanayama_reverse", "fierro_lewis_ct",
                   "fl_composite", "fl_composite_bs"]
