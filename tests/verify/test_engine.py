import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.paper import printed as paper
from dcl_sym.controllers.paper import symbols as sym
from dcl_sym.controllers.paper.claims import (
    _law_args,
    claim_eq5,
    claim_omega_c_dot,
    claim_thm1_synth,
    claim_thm2_synth,
    claim_thm3_synth,
)
from dcl_sym.controllers.paper.design import synthesized_v_c
from dcl_sym.controllers.paper.force import observer_rate, torque_law
from dcl_sym.errors import ParameterError
from dcl_sym.verify.engine import VerifyOptions, evaluate, verify_claim


def _verify(claim, opts):
    """The claim verified as `paper`'s, as :func:`dcl_sym.all_claims` states it."""
    return verify_claim(CONTROLLERS["paper"].own(claim), opts)


FAST = VerifyOptions(samples=1000, starts=4)


def _breaks(claim, point):
    """Re-evaluate every check of the claim at the counterexample: True if one fails."""
    for check in claim.checks:
        names = {s.name() for s in ca.symvar(check.expr)}
        if not names <= set(point):
            continue
        value = evaluate(check.expr, point)
        if check.kind == "zero":
            scale = evaluate(check.scale, point)
            if np.any(np.abs(value) > 1e-9 * (1 + np.abs(scale))):
                return True
        elif np.max(value) > 0:
            return True
    return False


def _assert_falsified(claim):
    result = _verify(claim, FAST)
    assert result.status == "falsified", result.detail
    assert result.counterexample
    assert _breaks(claim, result.counterexample)
    return result


def test_flipped_sign_in_v_c_is_caught():
    mutated = ca.substitute(synthesized_v_c(), sym.k2, -sym.k2)
    _assert_falsified(claim_thm1_synth(v_c_law=mutated))


def test_dropped_factor_omega_c_in_v_c_is_caught():
    # the printed (10) is the synthesized law with one factor omega_c dropped
    printed = paper.eq10_v_c(sym.q_e, sym.nu_r, sym.omega_c, sym.omega_c_dot)
    result = _assert_falsified(claim_thm1_synth(v_c_law=printed))
    assert "V1_dot" in result.detail


def test_flipped_reaching_gain_in_torque_is_caught():
    law = ca.substitute(torque_law(*_law_args(sym.tau_d)), sym.sigma2, -sym.sigma2)
    _assert_falsified(claim_thm2_synth(law=law))


def test_observer_without_mu_is_caught_even_with_constant_disturbance():
    observer = observer_rate(*_law_args(sym.tau_d)[:5]) / sym.mu
    result = _assert_falsified(claim_thm3_synth(observer=observer))
    assert "still fails under the condition" in result.detail


def test_flipped_sign_in_a_printed_identity_is_caught():
    def eq5_mutated(q_e, nu_c, nu_r):
        rate = paper.eq5_error_dynamics(q_e, nu_c, nu_r)
        return ca.vertcat(rate[0] - 2 * nu_c[1] * q_e[1], rate[1], rate[2])  # +w y -> -w y

    _assert_falsified(claim_eq5(printed=eq5_mutated))


def test_dropped_half_in_omega_c_dot_is_caught():
    def mutated(q_e, nu_r, nu_r_dot, omega_c):
        extra = sym.k4 / 2 * (nu_r[1] - omega_c) * ca.cos(q_e[2] / 2)
        return paper.omega_c_dot_printed(q_e, nu_r, nu_r_dot, omega_c) + extra

    _assert_falsified(claim_omega_c_dot(printed=mutated))


def test_correct_laws_are_proven():
    assert _verify(claim_thm1_synth(), FAST).status == "proven"
    assert _verify(claim_thm2_synth(), FAST).status == "proven"


def test_conditional_claim_reports_its_counterexample_and_condition():
    result = _verify(claim_thm3_synth(), FAST)
    assert result.status == "conditional"
    assert abs(result.counterexample["tau_dl_dot"]) + abs(result.counterexample["tau_dr_dot"]) > 0
    assert _breaks(claim_thm3_synth(), result.counterexample)
    assert result.as_json()["condition"] == "tau_d is constant (tau_d_dot = 0)"


def test_semidefinite_witness_is_a_real_zero_away_from_the_origin():
    result = _verify(claim_thm1_synth(), FAST)
    sign = result.checks[1]
    assert sign.definiteness == "negative semidefinite"
    w = sign.witness
    assert np.hypot(np.hypot(w["x_e"], w["y_e"]), w["theta_e"]) > 0.1
    assert abs(evaluate(claim_thm1_synth().checks[1].expr, w)[0]) < 1e-8


@pytest.mark.parametrize("options, message", [
    ({"samples": 0}, "`samples` must be an integer >= 1, got 0"),
    ({"samples": 2.5}, "`samples` must be an integer >= 1, got 2.5"),
    ({"starts": -1}, "`starts` must be an integer >= 0, got -1"),
    ({"seed": -1}, "`seed` must be an integer >= 0, got -1"),
    ({"region_levels": (0.003, 0.0)}, r"`region_levels` must be a non-empty tuple of "
                                      r"finite numbers > 0, got \(0.003, 0.0\)"),
    ({"region_levels": ()}, "`region_levels` must be a non-empty tuple"),
    ({"region_evaluations": 0}, "`region_evaluations` must be an integer >= 1, got 0"),
    ({"samples": 10**10}, r"10,000,000,000 samples per check \(about 2048 B each\) would need "
                          r"about 19073.5 GiB \(more than half of .*give fewer --samples"),
])
def test_options_are_validated_before_any_sample_is_drawn(options, message):
    with pytest.raises(ParameterError, match=message):
        VerifyOptions(**options)


def test_evaluate_names_missing_values():
    with pytest.raises(KeyError, match="x_e"):
        evaluate(sym.x_e + 1, {})


def test_the_checks_can_stop_at_the_first_that_fails():
    from dcl_sym.core.checks import Check, Claim
    from dcl_sym.verify.engine import _run_checks

    v, w = ca.SX.sym("v_r"), ca.SX.sym("omega_r")  # boxed in BOX
    claim = Claim("two", "-", "v^2 = 0 and -w^2 <= 0", (
        Check("zero", "v^2 = 0", v**2), Check("nonpositive", "-w^2 <= 0", -w**2)))
    quick = VerifyOptions(samples=200, starts=1, exact=False)
    every = _run_checks(claim, quick)
    first = _run_checks(claim, quick, first_failure=True)
    assert [r.ok for r in every] == [False, True] and [r.ok for r in first] == [False]
