"""paper_robust: the paper's laws closed around a model-based velocity estimate."""

from dataclasses import asdict, replace

import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.paper.controller import laws_in_error_coordinates
from dcl_sym.controllers.paper.robust import (
    DESIGN_BANDWIDTH,
    LEARNING_RATE,
    PAPER_ROBUST,
    RobustGains,
    channel_polynomial,
    claims,
    nu_hat,
    pole_placement,
)
from dcl_sym.core import symbols as sym
from dcl_sym.core.model import reduced_inertia
from dcl_sym.verify.engine import VerifyOptions, verify_claim


def _verify(claim, opts):
    """The claim verified as `paper_robust`'s, as :func:`dcl_sym.all_claims` states it."""
    return verify_claim(CONTROLLERS["paper_robust"].own(claim), opts)


ROBUST = CONTROLLERS["paper_robust"]
PAPER = CONTROLLERS["paper"]


def _point(rng):
    """Random q_e, nu, nu_r, nu_r_dot, nu_r_ddot."""
    return [rng.uniform(-0.5, 0.5, 3), rng.uniform(-1, 1, 2), [1.0, 0.3],
            rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)]


def _evaluate(expr, controller, point, xc, p):
    """expr of a controller's laws at a point, its state xc, its parameters p."""
    inputs = [sym.q_e, sym.nu, sym.nu_r, sym.nu_r_dot, sym.nu_r_ddot,
              controller.state_symbols, controller.p]
    return np.array(ca.Function("f", inputs, [expr])(*point, xc, p)).ravel()


def test_the_defaults_are_the_pole_placement_of_the_design_bandwidth():
    defaults = asdict(RobustGains())
    assert {k: defaults[k] for k in pole_placement(DESIGN_BANDWIDTH)} == \
        pole_placement(DESIGN_BANDWIDTH)
    assert (defaults["delta"], defaults["k1"], defaults["k4"]) == (1.0, 2.0, 3.0)  # paper's
    assert PAPER_ROBUST.estimate == ("tau_hat_l", "tau_hat_r")
    assert "v_hat" not in PAPER_ROBUST.integrators  # an estimate, not an integrator


@pytest.mark.parametrize("bandwidth", [95.0, DESIGN_BANDWIDTH, 400.0])
def test_pole_placement_puts_the_slow_root_near_the_learning_rate(bandwidth):
    g = pole_placement(bandwidth)
    args = (g["sigma1"], g["sigma2"], g["kappa"], g["c1"], g["l_v"], g["mu_v"])
    roots = np.roots(channel_polynomial(*args))
    assert np.all(roots.real < 0)
    slow = roots[np.argmin(np.abs(roots))]
    # the approximation -mu (l + c) / (sigma2 l + sigma1 kappa (l + c)) = -r, closer the
    # faster the rest
    assert abs(slow.imag) < 1e-9 and LEARNING_RATE < -slow.real < 1.25 * LEARNING_RATE
    saturated = np.roots(channel_polynomial(*args[:2], 0.0, *args[3:]))
    assert np.all(saturated.real < 0)  # with tanh flat too


def test_the_channel_polynomial_is_that_of_the_linearized_loop():
    # one channel, d = 0, exact measurement: S_dot = -sigma2 S - (l + c) e, e the
    # estimate's error, e_dot = sigma1 kappa S - l e + a, a_dot = mu S (a: the observer's
    # error as an acceleration); its characteristic polynomial
    sigma1, sigma2, kappa, c, l, mu = 5.0, 137.0, 10.0, 45.0, 274.0, 3000.0
    A = np.array([[-sigma2, -(l + c), 0.0], [sigma1 * kappa, -l, 1.0], [mu, 0.0, 0.0]])
    np.testing.assert_allclose(np.poly(A), channel_polynomial(sigma1, sigma2, kappa, c, l,
                                                              mu), rtol=1e-12)


def test_gains_are_validated_naming_the_condition():
    with pytest.raises(ValueError, match=r"`l_v` must be > 0 \(the velocity estimate "
                                         r"converges\), got 0.0"):
        RobustGains(l_v=0.0)
    with pytest.raises(ValueError, match=r"`mu_omega` must be > 0 \(Theorem 3\), got -1.0"):
        RobustGains(mu_omega=-1.0)


def test_on_the_command_the_torque_is_the_papers(rng):
    # the derived torque evaluated at nu_hat, nu_c_dot along the command: where the
    # robot and the estimate move at the command (nu = nu_hat = nu_c), the paper's own
    tau = ca.substitute(ROBUST.built.tau, nu_hat, sym.nu)
    robust_p, paper_p = ROBUST.param_vector(), PAPER.param_vector()
    given = asdict(RobustGains())
    paper_p[5:] = [given.get(n, 1.0) for n in PAPER.gain_names]  # mu: not in the torque
    tau_paper, _, _, nu_c, _ = laws_in_error_coordinates("derived")
    for _ in range(5):
        point, xc = _point(rng), rng.uniform(-1, 1, 6)
        point[1] = _evaluate(nu_c, PAPER, point, xc[0:4], paper_p)
        np.testing.assert_allclose(_evaluate(tau, ROBUST, point, xc, robust_p),
                                   _evaluate(tau_paper, PAPER, point, xc[0:4], paper_p),
                                   rtol=1e-12, atol=1e-9)


def test_the_observer_is_15_with_its_gain_generalized(rng):
    # diag(mu_v, mu_omega) = mu M_bar^-1 M_bar^-T gives the printed mu (M_bar^-1)^T S
    M_bar = np.array(ca.evalf(ca.substitute(reduced_inertia(ca.SX.zeros(3)),
                                            ca.vertcat(sym.m, sym.I, sym.R, sym.r, sym.d),
                                            ca.DM(ROBUST.param_vector()[:5])))).reshape(2, 2)
    inverse = np.linalg.inv(M_bar)
    weights = 2000.0 * inverse @ inverse.T
    assert abs(weights[0, 1]) < 1e-12 * abs(weights).max()  # diagonal for every robot
    gains = replace(RobustGains(), mu_v=weights[0, 0], mu_omega=weights[1, 1])
    surface = ROBUST.built.outputs["s"]
    rate = ROBUST.built.xc_dot[2:4]
    printed = 2000.0 * inverse.T @ np.eye(2)
    p = ROBUST.param_vector(gains=gains)
    for _ in range(3):
        values = _evaluate(ca.vertcat(rate, surface), ROBUST, _point(rng),
                           rng.uniform(-1, 1, 6), p)
        np.testing.assert_allclose(values[0:2], printed @ values[2:4], rtol=1e-9)


def test_the_claims_carry_over_to_the_design():
    results = {c.id: _verify(c, VerifyOptions(samples=300, starts=2)) for c in claims()}
    assert results["robust_thm2"].status == "proven"
    # Theorem 3 needs a constant tau_d, as the paper's does
    assert results["robust_thm3"].status == "conditional"
    assert "tau_d is constant" in results["robust_thm3"].claim.condition_text
