"""Kanayama's law with a per-wheel PI velocity loop: ``kanayama_pi``."""

import math

import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers import kanayama_pi as kpi
from dcl_sym.controllers.kanayama import kanayama_nu_c
from dcl_sym.core import symbols as sym
from dcl_sym.verify.engine import evaluate

ROBOT = {"m": 3.0, "I": 0.1, "R": 0.25, "r": 0.3, "d": 0.1}
GAINS = {"K_x": 10.0, "K_y": 64.0, "K_theta": 16.0, "K_p": 4.0, "K_i": 40.0, "k_s": 0.0}


def _eval(expr, values):
    names = {s.name() for s in ca.symvar(expr)}
    return evaluate(expr, {n: values[n] for n in names})


def _values(rng, **fixed):
    names = ["x_e", "y_e", "theta_e", "v", "omega", "v_r", "omega_r", "int_e_l", "int_e_r"]
    return {**{n: float(rng.uniform(-2, 2)) for n in names}, **ROBOT, **GAINS, **fixed}


def test_registry_entry():
    c = CONTROLLERS["kanayama_pi"]
    assert c is kpi.KANAYAMA_PI
    assert c.state == (("int_e_l", "rad"), ("int_e_r", "rad"))
    assert c.integrators == ("int_e_l", "int_e_r")
    assert c.heading_period == pytest.approx(2 * math.pi)
    assert c.claims() == []
    assert c.param_names[5:] == ("K_x", "K_y", "K_theta", "K_p", "K_i", "k_s")


def test_wheel_speeds_are_the_wheel_kinematics():
    values = {"v": 1.2, "omega": -0.8, **ROBOT}
    expected = [(1.2 + 0.25 * 0.8) / 0.3, (1.2 - 0.25 * 0.8) / 0.3]
    np.testing.assert_allclose(_eval(kpi.wheel_speeds(sym.nu), values), expected)


def test_no_model_in_the_torque():
    # the torque depends on the robot only through the wheel kinematics R, r
    used = {s.name() for s in ca.symvar(CONTROLLERS["kanayama_pi"].built.tau)}
    assert not used & {"m", "I", "d"}
    assert not used & {"v_r_dot", "omega_r_dot", "v_r_ddot", "omega_r_ddot"}


def test_on_the_reference_only_the_integrals_act():
    rng = np.random.default_rng(0)
    laws = CONTROLLERS["kanayama_pi"].built
    for _ in range(5):
        values = _values(rng, x_e=0.0, y_e=0.0, theta_e=0.0)
        values.update(v=values["v_r"], omega=values["omega_r"])
        np.testing.assert_allclose(_eval(laws.xc_dot, values), [0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(_eval(laws.tau, values),
                                   [40.0 * values["int_e_l"], 40.0 * values["int_e_r"]],
                                   atol=1e-12)


def test_pi_law_on_random_points():
    rng = np.random.default_rng(1)
    laws = CONTROLLERS["kanayama_pi"].built
    nu_c = kanayama_nu_c(sym.q_e, sym.nu_r)
    for _ in range(10):
        values = _values(rng, k_s=0.7)
        set_point = _eval(kpi.wheel_speeds(nu_c), values)
        e = set_point - _eval(kpi.wheel_speeds(sym.nu), values)
        integral = np.array([values["int_e_l"], values["int_e_r"]])
        np.testing.assert_allclose(_eval(laws.xc_dot, values), e, rtol=1e-12)
        np.testing.assert_allclose(_eval(laws.tau, values),
                                   0.7 * np.sign(set_point) + 4.0 * e + 40.0 * integral,
                                   rtol=1e-12)
        np.testing.assert_allclose(_eval(laws.nu_c, values), _eval(nu_c, values))


@pytest.mark.parametrize(("field", "value", "message"), [
    ("K_p", 0.0, r"`K_p` must be > 0 \(PI velocity loop: K_p > 0\), got 0.0"),
    ("K_i", -1.0, r"`K_i` must be > 0 \(PI velocity loop: K_i > 0\), got -1.0"),
    ("K_theta", -1.0, r"`K_theta` must be > 0 \(Kanayama et al. 1990: K_theta > 0\)"),
    ("k_s", -0.1, r"`k_s` must be >= 0 \(a friction estimate\), got -0.1"),
])
def test_gains_validation(field, value, message):
    with pytest.raises(ValueError, match=message):
        kpi.KanayamaPIGains(**{field: value})


def test_param_vector_layout():
    p = CONTROLLERS["kanayama_pi"].param_vector()
    np.testing.assert_allclose(p, [3.0, 0.1, 0.25, 0.3, 0.1, 10.0, 64.0, 16.0, 4.0, 40.0, 0.0])
