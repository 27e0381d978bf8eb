"""paper_robust_i: paper_robust with each wheel's radius estimated on line."""

from dataclasses import asdict

import casadi as ca
import numpy as np
import pytest

import dcl_sym
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.paper import robust_i
from dcl_sym.controllers.paper import symbols as sym
from dcl_sym.controllers.paper.robust import RobustGains
from dcl_sym.controllers.paper.robust_i import PAPER_ROBUST_I, RobustIGains, claims
from dcl_sym.core.calculus import time_derivative
from dcl_sym.sim.metrics import errors_after
from dcl_sym.studies.compare_rows import TRANSIENT, shipped_scenario
from dcl_sym.verify.engine import VerifyOptions, verify_claim


def test_it_is_registered_beside_paper_robust_with_its_gains():
    assert CONTROLLERS["paper_robust_i"] is PAPER_ROBUST_I
    robust = CONTROLLERS["paper_robust"]
    assert PAPER_ROBUST_I.gain_names == (*robust.gain_names, "gamma", "e_i")
    assert PAPER_ROBUST_I.state_names == (*robust.state_names, "eps_hat_l", "eps_hat_r")
    assert {"eps_hat_l", "eps_hat_r"} <= set(PAPER_ROBUST_I.integrators)
    assert {"gamma", "e_i"} <= set(PAPER_ROBUST_I.gain_bounds)
    # the inner loop's defaults are paper_robust's
    assert {k: v for k, v in asdict(RobustIGains()).items() if k in asdict(RobustGains())} \
        == asdict(RobustGains())


def test_gains_are_validated_naming_the_condition():
    with pytest.raises(ValueError, match=r"`gamma` must be > 0 \(the extended Theorem 1\), "
                                         r"got 0.0"):
        RobustIGains(gamma=0.0)
    with pytest.raises(ValueError, match=r"`l_v` must be > 0"):
        RobustIGains(l_v=-1.0)


def _at_random_points(expr: ca.SX, expected: ca.SX, count: int = 20) -> None:
    """expr and expected agree at random values of their symbols (positive ones, as the
    gains and the robot's, where a symbol is in the box only as positive)."""
    symbols = ca.symvar(ca.veccat(expr, expected))
    f = ca.Function("f", [ca.vertcat(*symbols)], [expr, expected])
    rng = np.random.default_rng(3)
    for _ in range(count):
        x = rng.uniform(-1.0, 1.0, len(symbols))
        x = [abs(v) + 0.1 if s.name() in PAPER_ROBUST_I.param_names else v
             for s, v in zip(symbols, x, strict=True)]
        got, want = (np.asarray(v).ravel() for v in f(x))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_the_estimates_law_is_the_gradient_of_W_dot_in_eps_tilde():
    # the chain-rule form of the law (one derivative of W for both wheels) against the
    # forward sweep of d W_dot / d eps_tilde through W_dot itself
    nu_c = sym.nu_c
    rate = robust_i._along(robust_i.normalized_V1(), robust_i._true_velocity(nu_c))
    sweep = ca.substitute(ca.jacobian(rate, robust_i.eps_tilde), robust_i.eps_tilde,
                          ca.SX.zeros(2))
    _at_random_points(robust_i.adaptation_rate(nu_c), robust_i.gamma * sweep.T)


def test_the_wheel_commands_rate_is_its_time_derivative():
    command = robust_i.radius_command(sym.nu_c, robust_i.eps_hat)
    by_ad = time_derivative(command, [(sym.nu_c, sym.nu_c_dot),
                                      (robust_i.eps_hat, robust_i.eps_hat_dot)])
    rate = ca.solve(robust_i._wheel_map(), robust_i._wheel_command_rate(
        sym.nu_c, sym.nu_c_dot, robust_i.eps_hat, robust_i.eps_hat_dot))
    _at_random_points(rate, by_ad)


def test_the_claims_are_proven():
    opts = VerifyOptions(samples=300, starts=2)
    results = {c.id: verify_claim(PAPER_ROBUST_I.own(c), opts) for c in claims()}
    assert {k: r.status for k, r in results.items()} == {"robust_i_thm1": "proven",
                                                         "robust_i_thm2": "proven"}


@pytest.mark.slow
def test_a_radius_error_paper_robust_cannot_remove_is_estimated(simulator):
    # encoder_lag with both wheels 5 % larger than the model's, 8 s: paper_robust keeps
    # the steady error of the velocity bias (about 24 mm), paper_robust_i estimates the
    # radii (about 4 mm); one deterministic run each, a factor far beyond the noise's
    rms, estimates = {}, {}
    for name in ("paper_robust", "paper_robust_i"):
        scenario = dcl_sym.with_overrides(shipped_scenario("encoder_lag"), [
            f"controller.name={name}", "plant.r_left=0.315", "plant.r_right=0.315",
            "simulation.T=8.0"])
        result = simulator.run(scenario)
        rms[name] = errors_after(result.t, result.q_e, TRANSIENT)["rms_position_error"]
        estimates[name] = result.xc[-1, -2:]
    assert rms["paper_robust"] > 15e-3 and rms["paper_robust_i"] < 6e-3
    np.testing.assert_allclose(estimates["paper_robust_i"], 0.05, atol=0.02)
