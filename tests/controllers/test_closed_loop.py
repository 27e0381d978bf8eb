import math

import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.closed_loop import (
    ClosedLoop,
    applied_torque,
    controller_function,
    controller_step_function,
    output_layout,
    plant_rk4_step,
    plant_system,
    plant_vector,
    reference_function,
    state_names,
)
from dcl_sym.controllers.paper.gains import param_vector
from dcl_sym.core.reference import REFERENCES

FIG8 = REFERENCES["figure_eight"]
#: The paper's robot as the simulated plant, without actuator limits.
PLANT = plant_vector(param_vector()[:5])  # no wheel inertia, no limit


def _random_state(rng, t=0.0):
    """A random state whose reference heading is the path's heading at t (the error
    dynamics assume the reference moves along its heading)."""
    X = rng.normal(scale=0.3, size=10)
    X[7:9] = [20.0, 25.0]
    X[9] = float(reference_function(FIG8)(t)[8])
    return X


def _sliding_rate_error(name, d, c2, rng):
    """max |S_dot - reaching law| along the closed-loop RHS with an exact estimate."""
    rhs = ClosedLoop(FIG8, CONTROLLERS[name]).rate()
    outputs = ClosedLoop(FIG8, CONTROLLERS[name]).outputs()
    t, X = ca.SX.sym("t"), ca.SX.sym("X", 10)
    p = param_vector()
    p[4], p[13] = d, c2
    S = outputs(t, X, p)[3]
    plant = plant_vector(p[:5])  # the plant is the model
    X_dot = rhs(t, X, X[7:9], p, plant)  # tau_d = tau_hat: the estimate is exact
    S_dot = ca.jacobian(S, X) @ X_dot + ca.jacobian(S, t)
    reach = -5 * ca.tanh(10 * S) - 5 * S
    f = ca.Function("f", [t, X], [S_dot - reach])
    times = rng.uniform(0, 10, size=10)
    return max(np.abs(np.array(f(tk, _random_state(rng, tk)))).max() for tk in times)


def test_derived_law_gives_the_reaching_law_in_closed_loop(rng):
    assert _sliding_rate_error("paper", d=0.1, c2=4.0, rng=rng) < 1e-9


def test_printed_law_needs_d_zero(rng):
    assert _sliding_rate_error("paper_printed", d=0.1, c2=4.0, rng=rng) > 1e-3
    assert _sliding_rate_error("paper_printed", d=0.0, c2=4.0, rng=rng) < 1e-9


def test_controller_step_advances_the_state_first(rng):
    ctrl = controller_function(CONTROLLERS["paper"])
    step = controller_step_function(CONTROLLERS["paper"])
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
    Y = np.array([0, 0, 0, 1.0, 0, 0.46])
    # no torque, no disturbance, d > 0: the robot coasts straight; theta_r turns with omega_r
    Y1 = np.array(plant(0.0, Y, [0, 0], [0, 0], PLANT, 0.01)).ravel()
    assert Y1[0] == pytest.approx(0.01) and Y1[1] == pytest.approx(0, abs=1e-15)
    assert Y1[5] == pytest.approx(0.46 + 0.01 * 0.0, abs=1e-4)


def test_a_closed_loop_is_a_value_whose_functions_carry_its_names():
    """Equal loops are one key (the compiled functions are built once per loop); the
    functions are named by the loop's names; the limit rule is kept only where it
    changes the loop."""
    paper, kanayama = CONTROLLERS["paper"], CONTROLLERS["kanayama_ct"]
    loop = ClosedLoop(FIG8, paper, limited=True)
    assert loop == ClosedLoop(FIG8, paper, True) and hash(loop) == hash(ClosedLoop(FIG8, paper, 1))
    assert loop != ClosedLoop(FIG8, paper) and loop.limited
    assert loop.system() is ClosedLoop(FIG8, paper, True).system()
    assert loop.system().name() == loop.system_name == "dcl_sys_limited_figure_eight_paper"
    assert loop.constants().name() == loop.constants_name
    assert loop.rate().name() == "dcl_rhs_limited_figure_eight_paper"
    assert controller_step_function(paper, limited=True).name() == loop.step_name
    assert controller_step_function(paper).name() == ClosedLoop(FIG8, paper).step_name
    plain = ClosedLoop(FIG8, kanayama, limited=True)
    assert not plain.limited and plain == ClosedLoop(FIG8, kanayama)
    assert controller_step_function(kanayama, limited=True).name() == plain.step_name
    # the limited loop's integrators hold beyond a limit; the plain loop's do not
    assert loop.rate().n_instructions() > ClosedLoop(FIG8, paper).rate().n_instructions()


def test_the_plant_of_each_wheel_s_radius_is_the_plant_where_the_wheels_agree():
    """``dcl_plant_sys_wheels``: with both radii r the plant of the single r; with
    massless wheels the single-r plant under the torques scaled by r / r_i; with
    spinning wheels not that (their inertia depends on the radii too)."""
    plain, wheels = plant_system(FIG8), plant_system(FIG8, wheels=True)
    assert wheels.name() == "dcl_plant_sys_wheels_figure_eight"
    Y, tau, tau_d = np.array([0.1, -0.2, 0.3, 0.8, 0.4, 0.46]), [1.5, -0.7], [0.2, -0.1]
    scale = 0.3 / np.array([0.306, 0.297])
    for I_w in (0.0, 0.02):
        p_plant = plant_vector(param_vector()[:5], I_w=I_w)
        same = np.array(wheels(0.2, Y, tau, tau_d, [*p_plant, 0.3, 0.3])[0])
        np.testing.assert_allclose(same, np.array(plain(0.2, Y, tau, tau_d, p_plant)[0]),
                                   rtol=1e-13, atol=1e-13)
        unequal = np.array(wheels(0.2, Y, tau, tau_d, [*p_plant, 0.306, 0.297])[0])
        scaled = np.array(plain(0.2, Y, tau * scale, tau_d * scale, p_plant)[0])
        gap = np.abs(unequal - scaled).max()
        assert gap < 1e-12 if I_w == 0 else gap > 1e-4


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controller_closes_the_loop_with_its_own_layout(name):
    controller = CONTROLLERS[name]
    n = len(controller.state)
    assert state_names(controller) == ("x", "y", "theta", "v", "omega",
                                       *controller.state_names, "theta_r")
    rhs = ClosedLoop(FIG8, controller).rate()
    assert rhs.name() == f"dcl_rhs_figure_eight_{name}"
    assert rhs.size1_in(1) == 6 + n and rhs.size1_in(3) == 5 + len(controller.gain_names)
    system = ClosedLoop(FIG8, controller).system()
    sizes = [size for _, size in output_layout(controller)]
    assert system.size1_out(1) == sum(sizes)
    # on the reference with zero error and no disturbance: the torque is finite
    X = np.zeros(6 + n)
    X[5 + n] = float(reference_function(FIG8)(0.0)[8])
    X[0:3] = [0.0, 0.0, X[5 + n]]
    c = ClosedLoop(FIG8, controller).constants()(controller.param_vector(), PLANT)
    X_dot, y = system(0.0, X, [0, 0], controller.param_vector(), PLANT, c)
    assert np.isfinite(np.array(X_dot)).all() and np.isfinite(np.array(y)).all()


@pytest.mark.parametrize("name", list(CONTROLLERS))
@pytest.mark.parametrize("limited", [False, True])
def test_the_compiled_system_with_its_constants_is_the_closed_loop_bit_for_bit(name, limited,
                                                                              rng):
    """c (the parameters' own subexpressions, once per run) changes no operation: with
    its constants the system gives exactly the rate and outputs of the closed loop, and
    the evaluation has fewer operations."""
    controller = CONTROLLERS[name]
    loop = ClosedLoop(FIG8, controller, limited)
    system, constants = loop.system(), loop.constants()
    assert constants.name() == system.name().replace("dcl_sys", "dcl_const", 1)
    rhs, outputs = loop.rate(), loop.outputs()
    n = len(controller.state)
    for k in range(10):
        p = controller.param_vector() * rng.uniform(0.5, 2.0, len(controller.param_names))
        p_plant = plant_vector(p[:5], I_w=0.01 * k, tau_max=(5.0 + k, math.inf))
        X = rng.normal(scale=0.5, size=6 + n)
        args = (0.3 * k, X, rng.normal(scale=10.0, size=2), p, p_plant)
        X_dot, y = system(*args, constants(p, p_plant))
        tau, *rest = outputs(*args[0:2], p)
        assert np.array_equal(np.array(X_dot), np.array(rhs(*args)))
        assert np.array_equal(np.array(y), np.array(ca.vertcat(applied_torque(tau, p_plant),
                                                               *rest)))
    t, X, tau_d, p, p_plant, _ = system.sx_in()
    tau, *rest = outputs(t, X, p)
    whole = ca.Function("whole", [t, X, tau_d, p, p_plant], ca.cse(
        [rhs(t, X, tau_d, p, p_plant), ca.vertcat(applied_torque(tau, p_plant), *rest)]))
    assert system.n_instructions() < whole.n_instructions()


def test_the_plant_saturates_the_torque_to_its_limits():
    system = plant_system(FIG8)
    Y = np.array([0, 0, 0, 0.0, 0, 0.46])
    limited = plant_vector(param_vector()[:5], tau_max=(10.0, 20.0))
    free, held, same = (np.array(system(0.0, Y, tau, [0, 0], plant)[0]) for tau, plant in (
        ([100.0, -100.0], PLANT), ([100.0, -100.0], limited), ([10.0, -20.0], PLANT)))
    assert not np.allclose(free, held) and np.array_equal(held, same)
