import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers.paper import symbols as sym
from dcl_sym.controllers.paper.force import torque_law
from dcl_sym.controllers.paper.lyapunov import V1, V2, V3, V1_dot, V2_dot
from dcl_sym.core.tracking import error_dynamics
from tests.conftest import numeric


def test_V1_is_zero_at_the_origin_and_positive_nearby(rng):
    assert numeric(V1(ca.DM.zeros(3), sym.omega_c), omega_c=0.7) == 0
    for _ in range(50):
        q_e = rng.uniform(-2, 2, size=3)
        assert numeric(V1(ca.DM(q_e), sym.omega_c), omega_c=rng.normal()) > 0


def test_V1_vanishes_at_theta_e_4pi():
    # the half-angle term is 4 pi periodic: V1 is not positive definite on R^3
    assert numeric(V1(ca.DM([0, 0, 4 * np.pi]), sym.omega_c), omega_c=0.2) == \
        pytest.approx(0, abs=1e-15)


def test_V1_dot_matches_finite_difference_along_the_error_dynamics():
    # V1(q_e(t), omega_c(t)) with q_e moving by (5) at nu_c, omega_c with rate omega_c_dot
    vals = dict(x_e=0.3, y_e=-0.4, theta_e=0.9, v_c=0.8, omega_c=-0.6, omega_c_dot=1.3,
                v_r=1.0, omega_r=0.5)
    q_e0 = np.array([vals["x_e"], vals["y_e"], vals["theta_e"]])
    q_e_dot = numeric(error_dynamics(sym.q_e, sym.nu_c, sym.nu_r), **vals)
    h = 1e-6
    values = [numeric(V1(ca.DM(q_e0 + s * h * q_e_dot), sym.omega_c),
                      omega_c=vals["omega_c"] + s * h * vals["omega_c_dot"]) for s in (-1, 1)]
    assert numeric(V1_dot(), **vals) == pytest.approx((values[1] - values[0]) / (2 * h), rel=1e-6)


def test_V2_V3_values():
    s = ca.DM([0.3, -0.4])
    assert numeric(V2(s)) == pytest.approx(0.125)
    assert numeric(V3(s, ca.DM([2.0, 0.0])), mu=4.0) == pytest.approx(0.125 + 4 / 8)


def test_V2_dot_with_the_derived_law_is_the_reaching_law(rng):
    nu_c_dot = ca.SX.sym("nu_c_dot", 2)
    law = torque_law(sym.q, sym.nu, sym.nu_c, nu_c_dot, sym.int_e, sym.tau_d)
    value = V2_dot(sym.q, nu_c_dot, law, sym.tau_d)
    pt = dict(x=0, y=0, theta=0.2, v=0.1, omega=-0.3, v_c=0.5, omega_c=0.2, int_e_v=0.05,
              int_e_omega=0.1, nu_c_dot_0=1.0, nu_c_dot_1=-1.0, tau_dl=20, tau_dr=25)
    s = np.array([0.5 - 0.1 + 4 * 0.05, 0.2 + 0.3 + 4 * 0.1])
    assert numeric(value, **pt) == pytest.approx(-5 * s @ np.tanh(10 * s) - 5 * s @ s)
