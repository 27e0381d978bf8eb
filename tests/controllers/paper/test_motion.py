import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers.paper import symbols as sym
from dcl_sym.controllers.paper.gains import param_vector
from dcl_sym.controllers.paper.motion import (
    omega_c_law,
    omega_c_rate,
    omega_r_given_omega_c,
    stabilizer,
    x_bar_e,
)
from dcl_sym.core.tracking import error_dynamics
from tests.conftest import numeric

POINT = dict(x_e=0.2, y_e=-0.2, theta_e=-np.pi / 2, v_r=1.1, omega_r=0.3)


def test_omega_c_reference_value():
    # (9) by hand: 0.3 + 2*1.1*2*(-0.2)*cos(-pi/4) + 3*sin(-pi/4)
    expected = 0.3 + 2 * 1.1 * 2 * -0.2 * np.cos(-np.pi / 4) + 3 * np.sin(-np.pi / 4)
    assert numeric(omega_c_law(sym.q_e, sym.nu_r), **POINT) == pytest.approx(expected)


def test_x_bar_e_and_stabilizer():
    w = 0.7
    alpha = 2 * 2 * 1.0 * w / (1 + w**2)
    assert numeric(stabilizer(sym.omega_c), omega_c=w) == pytest.approx(alpha)
    assert numeric(x_bar_e(sym.q_e, sym.omega_c), omega_c=w, x_e=0.5, y_e=0.3) == \
        pytest.approx(0.5 - alpha * 0.3)


def test_omega_c_rate_matches_finite_difference_along_the_error_dynamics(rng):
    # integrate q_e with a fixed nu and reference rates for +-h and difference (9)
    nu = np.array([0.4, -0.9])
    nu_r_dot = np.array([0.2, -0.5])
    q_e0 = np.array([0.2, -0.2, -1.0])
    nu_r0 = np.array([1.1, 0.3])
    f = ca.Function("f", [sym.q_e, sym.nu_r], [error_dynamics(sym.q_e, ca.DM(nu), sym.nu_r)])
    w = ca.Function("w", [sym.q_e, sym.nu_r, sym.p], [omega_c_law(sym.q_e, sym.nu_r)])
    p = param_vector()
    h = 1e-5

    def state(t):
        q_e = q_e0 + np.array(f(q_e0, nu_r0)).ravel() * t  # first order is enough for a 2nd
        return q_e, nu_r0 + nu_r_dot * t                   # order central difference

    fd = (float(w(*state(h), p)) - float(w(*state(-h), p))) / (2 * h)
    rate = numeric(omega_c_rate(sym.q_e, ca.DM(nu), sym.nu_r, ca.DM(nu_r_dot)),
                   x_e=q_e0[0], y_e=q_e0[1], theta_e=q_e0[2], v_r=nu_r0[0], omega_r=nu_r0[1])
    assert rate == pytest.approx(fd, rel=1e-6)


def test_omega_r_given_omega_c_inverts_9():
    w = omega_c_law(sym.q_e, ca.vertcat(sym.v_r, omega_r_given_omega_c(sym.q_e, sym.v_r,
                                                                       sym.omega_c)))
    assert numeric(w - sym.omega_c, x_e=0.1, y_e=0.7, theta_e=2.0, v_r=-0.4,
                   omega_c=1.3) == pytest.approx(0, abs=1e-14)
