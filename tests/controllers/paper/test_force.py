import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers.paper import symbols as sym
from dcl_sym.controllers.paper.force import (
    integral_gain,
    observer_rate,
    reaching_law,
    sliding_rate,
    sliding_surface,
    torque_law,
    virtual_velocity_rate,
)
from dcl_sym.core.model import reduced_inertia
from tests.conftest import numeric

nu_c_dot = ca.SX.sym("nu_c_dot", 2)


def _random_point(rng):
    names = ["x", "y", "theta", "v", "omega", "v_c", "omega_c", "int_e_v", "int_e_omega",
             "tau_dl", "tau_dr", "tau_hat_l", "tau_hat_r", "nu_c_dot_0", "nu_c_dot_1"]
    return dict(zip(names, rng.normal(size=len(names)), strict=True))


def test_sliding_surface_is_eq11():
    value = numeric(sliding_surface(sym.nu_c, sym.nu, sym.int_e), v_c=1, omega_c=2, v=0.5,
                    omega=1.0, int_e_v=0.1, int_e_omega=-0.2)
    assert np.allclose(value, [0.5 + 4 * 0.1, 1.0 + 4 * -0.2])
    assert np.allclose(numeric(integral_gain(), c1=3, c2=7), np.diag([3, 7]))


@pytest.mark.parametrize("disturbance", [sym.tau_d, sym.tau_hat_d])
def test_torque_law_gives_the_reaching_law(rng, disturbance):
    tau = torque_law(sym.q, sym.nu, sym.nu_c, nu_c_dot, sym.int_e, disturbance)
    # plant driven by the law against the disturbance the law assumed
    rate = sliding_rate(sym.q, sym.nu, sym.nu_c, nu_c_dot, sym.int_e, tau, disturbance)
    target = reaching_law(sliding_surface(sym.nu_c, sym.nu, sym.int_e))
    for _ in range(10):
        pt = _random_point(rng)
        assert np.allclose(numeric(rate - target, **pt), 0, atol=1e-10)


def test_observer_is_mu_inverse_transpose_of_Mbar_times_S(rng):
    obs = observer_rate(sym.q, sym.nu, sym.nu_c, nu_c_dot, sym.int_e)
    pt = _random_point(rng)
    M_bar = numeric(reduced_inertia(sym.q), **pt)
    S = numeric(sliding_surface(sym.nu_c, sym.nu, sym.int_e), **pt)
    assert np.allclose(numeric(obs, **pt), 2000 * np.linalg.inv(M_bar).T @ S)


def test_virtual_velocity_rate_is_the_chain_rule():
    a = ca.SX.sym("a")
    rate = virtual_velocity_rate(ca.vertcat(a**2, ca.sin(a)), [(a, ca.SX(3.0))])
    assert np.allclose(numeric(rate, a=0.5), [3.0, 3 * np.cos(0.5)])
