import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.closed_loop import ClosedLoop, plant_vector
from dcl_sym.controllers.inner_loop import (
    _gradient,
    check_structure,
    inner_loop_matrices,
    z_of_state,
    z_system,
)
from dcl_sym.controllers.paper import symbols as sym
from dcl_sym.core.reference import REFERENCES
from dcl_sym.errors import ParameterError

PAPER = CONTROLLERS["paper"]
REF = REFERENCES["figure_eight"]
P = PAPER.param_vector()
MODEL = P[:5]  # the controller's robot: m, I, R, r, d


def test_the_gradient_depends_on_the_model_parameters_alone():
    G = _gradient()
    moving = ca.vertcat(sym.q, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e, sym.tau, sym.tau_d,
                        sym.tau_hat_d)
    assert not ca.depends_on(G, moving)  # constant along any motion
    assert ca.depends_on(G, ca.vertcat(sym.PARAM_SYMBOLS["m"], sym.PARAM_SYMBOLS["I"]))


def _residual(p_plant, samples=25, seed=1):
    """max |z_dot - (L z + B tau_d - sigma1 tanh(kappa S))| / (1 + |z_dot|) over random
    closed-loop states, times and disturbances; z_dot by AD along the closed loop."""
    rhs = ClosedLoop(REF, PAPER).rate()
    t, X, tau_d = ca.SX.sym("t"), ca.SX.sym("X", 10), ca.SX.sym("tau_d", 2)
    z = z_of_state(REF, PAPER)(t, X, P)
    z_dot = ca.jtimes(z, X, rhs(t, X, tau_d, P, p_plant)) + ca.jacobian(z, t)
    L, B = (np.array(m) for m in inner_loop_matrices()(P))
    sigma1, kappa = P[PAPER.param_names.index("sigma1")], P[PAPER.param_names.index("kappa")]
    f = ca.Function("f", [t, X, tau_d], [z, z_dot])
    xy_dot = ca.jacobian(REF.path(t), t)
    heading = ca.Function("heading", [t], [ca.atan2(xy_dot[1], xy_dot[0])])
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(samples):
        when = rng.uniform(0, 12)
        # anywhere, but theta_r on the path's heading at t (where every run stays: it is
        # integrated from omega_r)
        x = np.concatenate([rng.normal(size=3), rng.normal(0.3, 0.3, 2), rng.normal(size=4),
                            [float(heading(when))]])
        u = rng.normal(0, 30, 2)
        zz, zd = (np.array(v).ravel() for v in f(when, x, u))
        model = L @ zz + B @ u
        model[:2] -= sigma1 * np.tanh(kappa * zz[:2])
        worst = max(worst, float(np.max(np.abs(zd - model) / (1 + np.abs(zd)))))
    return worst


def test_the_inner_loop_is_linear_with_constant_coefficients_up_to_the_tanh():
    # z_dot by AD along the whole closed loop (plant = model) is L z + B tau_d - the tanh,
    # at states, times and disturbances anywhere: it depends on none of them otherwise
    assert _residual(plant_vector(MODEL)) < 1e-11


def test_the_structure_is_lost_on_a_plant_that_is_not_the_model():
    heavier = plant_vector([MODEL[0] * 1.1, *MODEL[1:]])
    assert _residual(heavier) > 1e-3
    with pytest.raises(ParameterError, match=r"the plant's `m` \(3.3\) differs from the "
                                             r"controller's model \(3\)"):
        check_structure(PAPER, P, heavier)
    with pytest.raises(ParameterError, match="`I_w` must be 0 .*got 0.01"):
        check_structure(PAPER, P, plant_vector(MODEL, I_w=0.01))
    check_structure(PAPER, P, plant_vector(MODEL))  # the paper's scenario


@pytest.mark.parametrize("name", ["paper_printed", "kanayama_ct"])
def test_other_controllers_are_refused_by_name(name):
    with pytest.raises(ParameterError, match=f"the inner loop of `{name}` is not known"):
        check_structure(CONTROLLERS[name])


def test_the_observer_ring_is_the_fast_pair_of_L():
    L, _ = inner_loop_matrices()(P)
    eig = np.linalg.eigvals(np.array(L))
    fastest = eig[np.argmax(np.abs(eig))]
    # the lightly damped pair near 527 rad/s that caps an explicit method's step
    assert 450 < abs(fastest.imag) < 600 and abs(fastest.real) < 0.05 * abs(fastest.imag)


def test_the_z_system_is_the_closed_loop_in_z():
    # at random w: [X, y] maps back to the same z, the outputs are the closed loop's at
    # X, X alone is [X, y]'s, and w_dot is the closed loop's rate seen in w (z_dot by AD
    # along it)
    rate, outputs, state = z_system(REF, PAPER)
    n = 10
    rhs = ClosedLoop(REF, PAPER).rate()
    t, X, tau_d = ca.SX.sym("t"), ca.SX.sym("X", n), ca.SX.sym("tau_d", 2)
    z = z_of_state(REF, PAPER)(t, X, P)
    p_plant = plant_vector(MODEL)
    seen = ca.Function("seen", [t, X, tau_d], [
        z, ca.vertcat(rhs(t, X, tau_d, P, p_plant)[0:3],
                      ca.jtimes(z, X, rhs(t, X, tau_d, P, p_plant)) + ca.jacobian(z, t),
                      rhs(t, X, tau_d, P, p_plant)[9]),
        ca.vertcat(*ClosedLoop(REF, PAPER).outputs()(t, X, P))])
    xy_dot = ca.jacobian(REF.path(t), t)
    heading = ca.Function("heading", [t], [ca.atan2(xy_dot[1], xy_dot[0])])
    rng = np.random.default_rng(3)
    for _ in range(10):
        when, u = rng.uniform(0, 12), rng.normal(0, 30, 2)
        w = np.concatenate([rng.normal(size=3), rng.normal(size=6), [float(heading(when))]])
        Xy = np.array(outputs(when, w, u, P, p_plant)).ravel()
        assert np.allclose(np.array(state(when, w, u, P, p_plant)).ravel(), Xy[:n], rtol=0,
                           atol=1e-12)
        z_back, w_dot, y = (np.array(v).ravel() for v in seen(when, Xy[:n], u))
        assert np.allclose(z_back, w[3:9], rtol=0, atol=1e-12)
        got = np.array(rate(when, w, u, P, p_plant)).ravel()
        assert np.max(np.abs(got - w_dot) / (1 + np.abs(w_dot))) < 1e-11
        assert np.allclose(Xy[n:], y, rtol=1e-12, atol=1e-12)
