import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers.paper import printed as paper
from dcl_sym.controllers.paper import symbols as sym
from tests.conftest import numeric


def test_eq5_as_printed():
    vals = dict(x_e=0.2, y_e=-0.3, theta_e=0.4, v_c=1.0, omega_c=0.5, v_r=0.8, omega_r=-0.1)
    expected = [0.8 * np.cos(0.4) + 0.5 * -0.3 - 1.0, 0.8 * np.sin(0.4) - 0.5 * 0.2, -0.1 - 0.5]
    assert np.allclose(numeric(paper.eq5_error_dynamics(sym.q_e, sym.nu_c, sym.nu_r), **vals),
                       expected)


def test_eq10_as_printed_at_a_point():
    # by hand with delta = 1, k1 = k2 = 2: frac = 2 w/(1 + w^2)
    w, wd = 0.5, -0.2
    x, y, th, vr = 0.2, -0.3, 0.4, 0.8
    frac = 2 * w / (1 + w**2)
    expected = (vr * np.cos(th) + 2 * frac * x - 2 * vr * frac * np.sin(th)
                - 2 * (2 - 2 * w**2) / (w**4 + 2 * w**2 + 1) * wd * y + 2 * x - 4 * frac * y)
    value = numeric(paper.eq10_v_c(sym.q_e, sym.nu_r, sym.omega_c, sym.omega_c_dot),
                    x_e=x, y_e=y, theta_e=th, v_r=vr, omega_c=w, omega_c_dot=wd)
    assert value == pytest.approx(expected)


def test_Mbar_is_neither_symmetric_nor_positive_definite_at_the_papers_values():
    # M_bar = [[0.45, -0.06], [0.45, 0.06]]: asymmetry -r (I + R m)/(2R) = -0.51, and
    # z^T M_bar z = 0.45 z1^2 + 0.39 z1 z2 + 0.06 z2^2 < 0 at z = (1, -3.25)
    z = ca.SX.sym("z", 2)
    asymmetry, quadratic = paper.Mbar_spd_claim(sym.q, z)
    at = dict(x=0, y=0, theta=0.7)
    assert numeric(asymmetry, **at) == pytest.approx(-0.51)
    assert numeric(quadratic, z_0=1.0, z_1=-3.25, **at) == pytest.approx(-0.18375)


def test_printed_V2_and_V3_dot_agree():
    s = ca.DM([0.2, -0.1])
    expected = -5 * (0.2 * np.tanh(2.0) + 0.1 * np.tanh(1.0)) - 5 * 0.05
    assert numeric(paper.V2_dot_printed(s)) == pytest.approx(expected)
    assert numeric(paper.V3_dot_printed(s)) == pytest.approx(expected)
