"""The wheels' spin inertia in the model: derived by AD from the kinetic energy, with
the closed form it must have, and absent (expression for expression) by default."""

import casadi as ca
import numpy as np

from dcl_sym.core import symbols as sym
from dcl_sym.core.model import BODY_FRAME, reduced_coriolis, reduced_inertia
from tests.conftest import numeric


def test_wheel_spin_adds_I_w_times_the_wheel_map_to_M_bar():
    # M_w = I_w B B^T, so M_bar gains (S^T B)^-1 S^T B B^T S I_w = I_w B^T S
    # = I_w [[1/r, -R/r], [1/r, R/r]] (torque coordinates, tau = [tau_l, tau_r])
    added = reduced_inertia(sym.q, sym.I_w) - reduced_inertia(sym.q)
    expected = sym.I_w * ca.vertcat(ca.horzcat(1, -sym.R), ca.horzcat(1, sym.R)) / sym.r
    for theta in (0.0, 1.0, -2.5):
        np.testing.assert_allclose(numeric(added - expected, x=0.3, y=-1.0, theta=theta,
                                           I_w=0.01), 0, atol=1e-12)


def test_wheel_spin_adds_nothing_to_V_bar():
    added = reduced_coriolis(BODY_FRAME, sym.nu, sym.I_w) - reduced_coriolis(BODY_FRAME, sym.nu)
    np.testing.assert_allclose(numeric(added, v=1.2, omega=-0.7, I_w=0.01), 0, atol=1e-12)


def test_massless_wheels_by_default_leave_the_papers_model_unchanged():
    # the number 0 folds away: no I_w in the controllers' expressions
    assert "I_w" not in str(reduced_inertia(BODY_FRAME))
    assert ca.is_equal(reduced_inertia(BODY_FRAME), reduced_inertia(BODY_FRAME, 0), 20)
