import casadi as ca
import numpy as np
import pytest

from dcl_sym.closed_loop import (
    closed_loop_rhs,
    controller_function,
    controller_step_function,
    outputs_function,
    plant_rk4_step,
    reference_function,
)
from dcl_sym.params import param_vector
from dcl_sym.reference import REFERENCES

FIG8 = REFERENCES["figure_eight"]


def _random_state(rng, t=0.0):
    """A random state whose reference heading is the path's heading at t (the error
    dynamics assume the reference moves along its heading)."""
    X = rng.normal(scale=0.3, size=10)
    X[7:9] = [20.0, 25.0]
    X[9] = float(reference_function(FIG8)(t)[8])
    return X


def _sliding_rate_error(law, d, c2, rng):
    """max |S_dot - reaching law| along the closed-loop RHS with an exact estimate."""
    rhs = closed_loop_rhs(FIG8, law)
    outputs = outputs_function(FIG8, law)
    t, X = ca.SX.sym("t"), ca.SX.sym("X", 10)
    p = param_vector()
    p[4], p[13] = d, c2
    S = outputs(t, X, p)[3]
    X_dot = rhs(t, X, X[7:9], p, p[:5])  # tau_d = tau_hat: the estimate is exact
    S_dot = ca.jacobian(S, X) @ X_dot + ca.jacobian(S, t)
    reach = -5 * ca.tanh(10 * S) - 5 * S
    f = ca.Function("f", [t, X], [S_dot - reach])
    times = rng.uniform(0, 10, size=10)
    return max(np.abs(np.array(f(tk, _random_state(rng, tk)))).max() for tk in times)


def test_derived_law_gives_the_reaching_law_in_closed_loop(rng):
    assert _sliding_rate_error("derived", d=0.1, c2=4.0, rng=rng) < 1e-9


def test_printed_law_needs_d_zero(rng):
    assert _sliding_rate_error("printed", d=0.1, c2=4.0, rng=rng) > 1e-3
    assert _sliding_rate_error("printed", d=0.0, c2=4.0, rng=rng) < 1e-9


def test_controller_step_advances_the_state_first(rng):
    ctrl, step = controller_function(), controller_step_function()
    q, nu, xc = rng.normal(size=3), rng.normal(size=2), rng.normal(size=4)
    ref = rng.normal(size=9)
    p = param_vector()
    tau0, xc_dot, *_ = (np.array(v).ravel() for v in ctrl(q, nu, ref, xc, p))
    tau, xc_new, *_ = (np.array(v).ravel() for v in step(q, nu, ref, xc, p, 0.0))
    assert np.allclose(tau, tau0) and np.allclose(xc_new, xc)
    tau, xc_new, *_ = (np.array(v).ravel() for v in step(q, nu, ref, xc, p, 1e-3))
    assert np.allclose(xc_new, xc + 1e-3 * xc_dot)
    assert np.allclose(tau, np.array(ctrl(q, nu, ref, xc_new, p)[0]).ravel())


def test_plant_step_holds_the_torque():
    plant = plant_rk4_step(FIG8)
    p = param_vector()
    Y = np.array([0, 0, 0, 1.0, 0, 0.46])
    # no torque, no disturbance, d > 0: the robot coasts straight; theta_r turns with omega_r
    Y1 = np.array(plant(0.0, Y, [0, 0], [0, 0], p[:5], 0.01)).ravel()
    assert Y1[0] == pytest.approx(0.01) and Y1[1] == pytest.approx(0, abs=1e-15)
    assert Y1[5] == pytest.approx(0.46 + 0.01 * 0.0, abs=1e-4)


def test_unknown_law():
    with pytest.raises(ValueError, match="`law` must be one of"):
        controller_function("best")
