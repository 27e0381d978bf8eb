import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers.paper import printed as paper
from dcl_sym.controllers.paper import symbols as sym
from dcl_sym.controllers.paper.design import close_outer_loop, omega_c_dot_design, synthesized_v_c
from dcl_sym.controllers.paper.lyapunov import V1_dot
from tests.conftest import numeric


def _outer_point(rng):
    names = ["x_e", "y_e", "theta_e", "v_r", "omega_r", "v_r_dot", "omega_r_dot"]
    return dict(zip(names, rng.uniform(-2, 2, size=len(names)), strict=True))


def test_synthesized_v_c_gives_the_printed_V1_dot(rng):
    v_c = synthesized_v_c()
    lhs = close_outer_loop(V1_dot(), v_c)
    rhs = close_outer_loop(paper.V1_dot_printed(sym.q_e, sym.omega_c), v_c)
    for _ in range(20):
        pt = _outer_point(rng)
        assert numeric(lhs, **pt) == pytest.approx(numeric(rhs, **pt), rel=1e-9, abs=1e-12)


def test_synthesized_v_c_differs_from_10_by_the_missing_omega_c_factor(rng):
    # v_c - v_c(10) = k1 2 delta omega_c (omega_c - 1) x_e / (1 + omega_c^2)
    diff = synthesized_v_c() - paper.eq10_v_c(sym.q_e, sym.nu_r, sym.omega_c, sym.omega_c_dot)
    for _ in range(20):
        pt = dict(_outer_point(rng), omega_c=rng.normal(), omega_c_dot=rng.normal())
        w = pt["omega_c"]
        expected = 2 * 2 * 1.0 * w * (w - 1) * pt["x_e"] / (1 + w**2)
        assert numeric(diff, **pt) == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_synthesized_v_c_is_defined_at_x_bar_zero():
    # the exact division leaves no 1/x_bar_e: finite on the surface x_bar_e = 0
    v_c = close_outer_loop(synthesized_v_c(), synthesized_v_c())
    pt = dict(x_e=0.0, y_e=0.0, theta_e=0.3, v_r=1.0, omega_r=0.2, v_r_dot=0.1, omega_r_dot=0.0)
    assert np.isfinite(numeric(v_c, **pt))


def test_close_outer_loop_leaves_only_primary_signals():
    closed = close_outer_loop(V1_dot(), synthesized_v_c())
    names = {s.name() for s in ca.symvar(closed)}
    assert not names & {"v_c", "omega_c", "omega_c_dot"}
    assert not ca.depends_on(omega_c_dot_design(), sym.v_c)
