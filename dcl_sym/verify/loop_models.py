"""The loops whose stability margins :mod:`dcl_sym.verify.margins` computes, built by AD
from a controller's descriptor (its laws, state and estimate entries; never its name).

Coordinates: the robot in error coordinates, X = [x_e, y_e, theta_e, v, omega, *xc]
(posture error of §3, velocity, controller state).  The plant is eq. (4) with the
controller's own robot model (model = plant, tau_d = 0, no torque limit) and the error
dynamics (5) with the robot's velocity; the reference enters as time signals.  M_bar and
V_bar are posture-independent (claim ``Mbar_invariant``), so nothing is lost by the body
frame.  The controller is given *measured* values (q_e_m, nu_m), which are the true ones
unless a lag is modelled.  With an actuator lag (``lag`` [s] > 0, the first-order lag of
``[actuators] lag``) the wheels get the lagged torque tau_a, tau_a_dot = (tau - tau_a) /
lag, and tau_a joins the loop state after xc (:func:`loop_state_layout`); over a sample
the sampled loop takes it exactly as ``dcl_sym/codegen/csrc/dcl_actuators.c`` applies
it (the torque held is the lag's mean over the interval).

- :func:`loop_model`: the continuous closed loop X_dot = f(t, X, q_e_m, nu_m, p), its
  Jacobians, and the relative transform of a posture measured earlier.
- :func:`step_map`: the sampled loop over one period h: the controller step of
  :func:`dcl_sym.controllers.closed_loop.controller_step_function` (state advanced first
  from the measurement, torque from the advanced state), the torque held while the plant
  is integrated by RK4 (``substeps`` steps), d samples of measurement lag as buffer
  states; Z_next and the Jacobian dZ_next/dZ by AD.
- :func:`inner_loop_model`: the velocity-error loop z = [e_nu, xc] (the estimate entries
  taken as estimation errors), its rate with the robot's velocity nu = nu_c - e_nu, and
  its Jacobians with respect to z and to the outer-loop variables (q_e and the
  reference): when the latter vanish the loop is autonomous (exactly LTI once
  linearized).
- :func:`nominal_trajectory`: the continuous closed loop started on the reference and
  integrated (RK4); :func:`sampled_trajectory`: the sampled loop from the same start,
  :func:`step_map` folded: the trajectories the frozen-time analyses linearize along.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from ..controllers import Controller
from ..controllers.closed_loop import (
    ClosedLoop,
    controller_step_function,
    error_state_layout,
    plant_system,
    reference_input,
    rk4,
)
from ..controllers.layout import PLANT_STATE, PLANT_WHEEL_PARAMS, SIGNALS, Block, Layout
from ..core import symbols as sym
from ..core.calculus import time_derivative
from ..core.model import BODY_FRAME, plant_acceleration
from ..core.reference import REFERENCES, reference_signals
from ..core.tracking import error_dynamics, error_transform, inverse_error_transform

__all__ = ["LoopModel", "InnerLoopModel", "inner_loop_model", "loop_model",
           "loop_state_layout", "nominal_trajectory", "sampled_trajectory", "step_map"]

#: The reference rates the laws take: nu_r, nu_r_dot, nu_r_ddot (6).
_NU_R = ca.vertcat(sym.nu_r, sym.nu_r_dot, sym.nu_r_ddot)
#: Wheel names of the estimate entries' disturbances, in order.
_WHEELS = ("tau_dl", "tau_dr")


@dataclass(frozen=True)
class LoopModel:
    """The continuous closed loop of one controller on one reference.

    Parameters
    ----------
    controller : Controller
        Its descriptor.
    reference : str
        A key of :data:`dcl_sym.core.reference.REFERENCES`.
    rate : casadi.Function
        (t, X, q_e_m, nu_m, p) -> X_dot.
    jacobians : casadi.Function
        (t, X, q_e_m, nu_m, p) -> (dX_dot/dX, dX_dot/dq_e_m, dX_dot/dnu_m).
    virtual_velocity : casadi.Function
        (t, X, p) -> nu_c, the outer loop's command at the true posture error.
    torque : casadi.Function
        (t, X, q_e_m, nu_m, p) -> tau [N m] (2), the controller's torque command.
    relative : casadi.Function
        (t_old, t_new, q_e_old) -> (q_e_m, dq_e_m/dq_e_old): the error of the posture
        of t_old measured against the reference of t_new.
    signals : casadi.Function
        t -> the reference signals (:data:`dcl_sym.core.reference.SIGNAL_NAMES`).
    """

    controller: Controller
    reference: str
    rate: ca.Function
    jacobians: ca.Function
    virtual_velocity: ca.Function
    torque: ca.Function
    relative: ca.Function
    signals: ca.Function


@cache
def _signals_at(reference: str):
    """time -> the reference signals (SX column of SIGNAL_NAMES) at that time (one
    Function per reference, called at every time asked)."""
    t, signals = reference_signals(REFERENCES[reference])
    function = ca.Function(f"signals_{reference}", [t], [signals])
    return lambda time: function(time)


def _laws_function(controller: Controller) -> ca.Function:
    """(q_e, nu, nu_r6, xc, p) -> (tau, xc_dot, nu_c): the descriptor's laws."""
    laws = controller.built
    return ca.Function(f"laws_{controller.name}",
                       [sym.q_e, sym.nu, _NU_R, controller.state_symbols, controller.p],
                       [laws.tau, laws.xc_dot, laws.nu_c],
                       ["q_e", "nu", "nu_r", "xc", "p"], ["tau", "xc_dot", "nu_c"])


@cache
def _plant_rate_function() -> tuple[ca.Function, tuple[ca.SX, ...]]:
    """(q_e, nu, tau, nu_r, *robot) -> [q_e_dot, nu_dot] of :func:`_plant_rate`, and the
    robot symbols it takes: eqs. (4)-(5) derived once, then called at each RK4 stage of
    every loop instead of derived again."""
    q_e, nu, tau, nu_r = (ca.SX.sym(name, k) for name, k in
                          (("q_e", 3), ("nu", 2), ("tau", 2), ("nu_r", 2)))
    rate = ca.vertcat(error_dynamics(q_e, nu, nu_r),
                      plant_acceleration(BODY_FRAME, nu, tau, ca.SX.zeros(2)))
    given = ca.vertcat(q_e, nu, tau, nu_r)
    robot = tuple(s for s in ca.symvar(rate) if not ca.depends_on(given, s))
    return ca.Function("plant_rate", [q_e, nu, tau, nu_r, *robot], [rate]), robot


def _plant_rate(q_e: ca.SX, nu: ca.SX, tau: ca.SX, nu_r: ca.SX,
                plant: tuple[ca.Function, ca.SX] | None = None) -> ca.SX:
    """[q_e_dot, nu_dot]: eq. (5) with the robot's velocity and eq. (4) with the torque,
    tau_d = 0, the robot symbols of the parameter vector (:func:`_plant_rate_function`);
    with ``plant`` = (the plant's system
    :func:`dcl_sym.controllers.closed_loop.plant_system` with each wheel's radius, its
    p_wheels) the plant's own parameters instead (M_bar and V_bar do not depend on the
    posture, so the body frame's q = 0 serves)."""
    if plant is None:
        function, robot = _plant_rate_function()
        return function(q_e, nu, tau, nu_r, *robot)
    system, p_wheels = plant
    Y = ca.vertcat(BODY_FRAME, nu, 0)
    nu_dot = system(0, Y, tau, ca.SX.zeros(2), p_wheels)[0][PLANT_STATE["nu"]]
    return ca.vertcat(error_dynamics(q_e, nu, nu_r), nu_dot)


def _poses(old: ca.SX, new: ca.SX) -> tuple[ca.SX, ca.SX]:
    """The reference poses [x_r, y_r, theta_r] of two samples of the signals, their
    headings on one branch (the principal heading of ``old``, then the wrapped turn)."""
    turn = ca.atan2(ca.sin(new[8] - old[8]), ca.cos(new[8] - old[8]))
    return ca.vertcat(old[0:2], old[8]), ca.vertcat(new[0:2], old[8] + turn)


def loop_state_layout(controller: Controller, lag: float = 0.0) -> Layout:
    """The loop state X in error coordinates under ``controller``: [q_e, nu, xc], and the
    wheels' lagged torque tau_a [N m] after them when the actuator ``lag`` [s] is > 0.

    Parameters
    ----------
    controller : Controller
        Its descriptor.
    lag : float
        The actuators' first-order time constant [s], >= 0 (0: none).

    Returns
    -------
    Layout
        Width 5 + the controller's state, + 2 with a lag.
    """
    layout = error_state_layout(controller)
    if lag == 0:
        return layout
    return Layout(layout.name, (*layout.blocks, Block("tau_a", ("tau_a_l", "tau_a_r"),
                                                      ("N m", "N m"))))


def _lagged(X: ca.SX, layout: Layout, tau: ca.SX, lag: float) -> tuple[ca.SX, ca.SX]:
    """(the torque the wheels get, the rate of the actuators' state): the command itself
    and nothing without a lag; tau_a and (tau - tau_a) / lag with one."""
    if lag == 0:
        return tau, ca.SX(0, 1)
    tau_a = X[layout["tau_a"]]
    return tau_a, (tau - tau_a) / lag


@cache
def loop_model(controller: Controller, reference: str, lag: float = 0.0) -> LoopModel:
    """The continuous closed loop of ``controller`` on ``reference`` with an actuator
    ``lag`` [s] (0: none) (built once)."""
    at = _signals_at(reference)
    layout = loop_state_layout(controller, lag)
    t, t_old = ca.SX.sym("t"), ca.SX.sym("t_old")
    X = ca.SX.sym("X", layout.width)
    q_e_m, nu_m, q_e_old = ca.SX.sym("q_e_m", 3), ca.SX.sym("nu_m", 2), ca.SX.sym("q_e_old", 3)
    p = controller.p
    signals = at(t)
    laws = _laws_function(controller)
    q_e, nu, xc = (X[layout[name]] for name in ("q_e", "nu", "xc"))
    rates = signals[SIGNALS.through("nu_r", "nu_r_ddot")]
    tau, xc_dot, _ = laws(q_e_m, nu_m, rates, xc, p)
    _, _, nu_c = laws(q_e, nu, rates, xc, p)
    applied, tau_a_dot = _lagged(X, layout, tau, lag)
    X_dot = ca.vertcat(_plant_rate(q_e, nu, applied, signals[SIGNALS["nu_r"]]), xc_dot,
                       tau_a_dot)
    then, now = _poses(at(t_old), signals)
    q_e_rel = error_transform(inverse_error_transform(then, q_e_old), now)
    args, names = [t, X, q_e_m, nu_m, p], ["t", "X", "q_e_m", "nu_m", "p"]
    return LoopModel(
        controller, reference,
        ca.Function("rate", args, [X_dot], names, ["X_dot"]),
        ca.Function("jacobians", args, [ca.jacobian(X_dot, X), ca.jacobian(X_dot, q_e_m),
                                        ca.jacobian(X_dot, nu_m)],
                    names, ["A_x", "B_q", "B_nu"]),
        ca.Function("nu_c", [t, X, p], [nu_c], ["t", "X", "p"], ["nu_c"]),
        ca.Function("tau", args, [tau], names, ["tau"]),
        ca.Function("relative", [t_old, t, q_e_old], [q_e_rel, ca.jacobian(q_e_rel, q_e_old)],
                    ["t_old", "t_new", "q_e_old"], ["q_e_m", "R"]),
        ca.Function("signals", [t], [signals], ["t"], ["signals"]),
    )


@cache
def step_map(controller: Controller, reference: str, lags_nu: int, lags_q: int,
             substeps: int, lag: float = 0.0, limited: bool = False,
             plant: bool = False) -> ca.Function:
    """One sample of the sampled loop: (t, h, Z, p) -> (Z_next, J = dZ_next/dZ).

    Z = [X (:func:`loop_state_layout`), nu of the ``lags_nu`` previous samples (latest
    first), q_e of the ``lags_q`` previous samples (latest first)]; the controller at
    sample k is given nu_{k-lags_nu} and the posture of sample k - lags_q measured
    against the reference of sample k (the sensor delay of the simulator: the
    measurement of sample max(k - delay, 0)).  With an actuator ``lag`` [s] > 0 the
    torque held over the sample is the lag's mean over it from tau_a, and tau_a moves to
    the lag's value at its end, as ``dcl_actuators.c`` applies it.  With ``limited`` the
    map takes the torque limits tau_max [N m] (2) last, as the simulator's loop: the
    limited controller step (its anti-windup rule) and the command clipped to them before
    the lag.  With ``plant`` the robot moved is not the controller's model: the map takes
    the plant's ``p_wheels`` (:data:`~dcl_sym.controllers.layout.PLANT_WHEEL_PARAMS`: its
    m, I, R, r, d, wheels' spin inertia, limits (unused: the torque is clipped by
    ``tau_max``) and each wheel's radius) and the encoders' map ``S_nu`` (2 x 2, the
    velocity the controller is given, S_nu nu: the plant's wheel turns converted with the
    model's radii; the identity for a velocity measured true) after the others.
    """
    at = _signals_at(reference)
    layout = loop_state_layout(controller, lag)
    n = layout.width
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    Z = ca.SX.sym("Z", n + 2 * lags_nu + 3 * lags_q)
    q_e, nu, xc = (Z[layout[name]] for name in ("q_e", "nu", "xc"))
    nu_lagged, q_lagged = Z[n:n + 2 * lags_nu], Z[n + 2 * lags_nu:]
    now = at(t)
    nu_m = nu_lagged[-2:] if lags_nu else nu
    p_wheels = ca.SX.sym("p_wheels", PLANT_WHEEL_PARAMS.width)
    S_nu = ca.SX.sym("S_nu", 2, 2)
    moved = (plant_system(REFERENCES[reference], wheels=True), p_wheels) if plant else None
    if plant:
        nu_m = S_nu @ nu_m
    if lags_q:
        then, pose = _poses(at(t - lags_q * h), now)
        q_m = inverse_error_transform(then, q_lagged[-3:])
    else:
        _, pose = _poses(now, now)
        q_m = inverse_error_transform(pose, q_e)
    tau_max = ca.SX.sym("tau_max", 2)
    step = controller_step_function(controller, limited=limited)
    args = [q_m, nu_m, reference_input(now, pose[2]), xc, controller.p, h]
    if limited and ClosedLoop.applies_limits(controller):
        args.append(tau_max)
    tau, xc_new = step(*args)[0:2]
    if limited:
        tau = ca.fmin(ca.fmax(tau, -tau_max), tau_max)
    if lag:  # exact for the command held: the mean over the interval, the end value
        tau_a, decay = Z[layout["tau_a"]], ca.exp(-h / lag)
        held, tau_a_next = tau + (tau_a - tau) * (lag / h * (1 - decay)), \
            tau + (tau_a - tau) * decay
    else:
        held, tau_a_next = tau, ca.SX(0, 1)
    w, dt = ca.vertcat(q_e, nu), h / substeps

    def rate(time: ca.SX, state: ca.SX) -> ca.SX:
        return _plant_rate(state[0:3], state[3:5], held, at(time)[2:4], moved)

    for k in range(substeps):  # the torque held (zero-order hold)
        w = rk4(rate, t + k * dt, w, dt)
    # the buffers shift by one sample: the current measurement in, the oldest out
    Z_next = ca.vertcat(w, xc_new, tau_a_next, ca.vertcat(nu, nu_lagged)[0:2 * lags_nu],
                        ca.vertcat(q_e, q_lagged)[0:3 * lags_q])
    name = f"step_{controller.name}_{lags_nu}_{lags_q}" + ("_lagged" if lag else "") \
        + ("_limited" if limited else "") + ("_plant" if plant else "")
    inputs, names = [t, h, Z, controller.p], ["t", "h", "Z", "p"]
    if limited:
        inputs, names = [*inputs, tau_max], [*names, "tau_max"]
    if plant:
        inputs, names = [*inputs, p_wheels, S_nu], [*names, "p_wheels", "S_nu"]
    return ca.Function(name, inputs, [Z_next, ca.jacobian(Z_next, Z)], names,
                       ["Z_next", "J"])


@dataclass(frozen=True)
class InnerLoopModel:
    """The velocity-error loop of one controller (tau_d = 0: a constant tau_d only
    shifts the estimates, whose errors are the state).

    Parameters
    ----------
    names : tuple of str
        The state z: e_v, e_omega, then the controller state (each estimate entry as its
        error, e.g. ``tau_hat_l - tau_dl``).
    jacobians : casadi.Function
        (z, q_e, nu_r6, p) -> (z_dot, dz_dot/dz, dz_dot/d(q_e, nu_r6)); nu_r6 =
        [nu_r, nu_r_dot, nu_r_ddot].
    """

    names: tuple[str, ...]
    jacobians: ca.Function


@cache
def inner_loop_model(controller: Controller) -> InnerLoopModel:
    """The velocity-error loop of ``controller`` (built once)."""
    laws = controller.built
    if ca.depends_on(laws.nu_c, ca.vertcat(sym.nu, sym.nu_r_ddot)):
        raise ValueError(f"controller `{controller.name}`: nu_c depends on nu or on "
                         "nu_r_ddot; its velocity-error loop is not defined here")
    rates = [(sym.q_e, error_dynamics(sym.q_e, sym.nu, sym.nu_r)), (sym.nu_r, sym.nu_r_dot),
             (sym.nu_r_dot, sym.nu_r_ddot)]
    nu_c_dot = time_derivative(laws.nu_c, rates)  # along the robot's actual motion
    nu_dot = plant_acceleration(BODY_FRAME, sym.nu, laws.tau, ca.SX.zeros(2))
    e = ca.SX.sym("e_nu", 2)
    z = ca.vertcat(e, controller.state_symbols)
    z_dot = ca.substitute([ca.vertcat(nu_c_dot - nu_dot, laws.xc_dot)], [sym.nu],
                          [laws.nu_c - e])[0]
    outer = ca.vertcat(sym.q_e, _NU_R)
    wheel = dict(zip(controller.estimate, _WHEELS, strict=False))  # no estimate: {}
    names = ("e_v", "e_omega", *(f"{n} - {wheel[n]}" if n in wheel else n
                                 for n in controller.state_names))
    return InnerLoopModel(names, ca.Function(
        f"inner_{controller.name}", [z, sym.q_e, _NU_R, controller.p],
        [z_dot, ca.jacobian(z_dot, z), ca.jacobian(z_dot, outer)],
        ["z", "q_e", "nu_r", "p"], ["z_dot", "A", "K"]))


def _initial_state(controller: Controller, reference: str, p: np.ndarray, lag: float
                   ) -> np.ndarray:
    """X(0) of the nominal runs: on the reference, moving at the command nu_c(0), the
    controller state at rest, the actuators (with a ``lag`` [s] > 0) at the command."""
    model = loop_model(controller, reference, lag)
    layout = loop_state_layout(controller, lag)
    X0 = np.zeros(layout.width)
    X0[layout["nu"]] = np.array(model.virtual_velocity(0.0, X0, p)).ravel()
    if lag:
        X0[layout["tau_a"]] = np.array(model.torque(0.0, X0, X0[layout["q_e"]],
                                                    X0[layout["nu"]], p)).ravel()
    return X0


def nominal_trajectory(controller: Controller, reference: str, p: np.ndarray, t_end: float,
                       step: float, lag: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The continuous closed loop from X(0) = [0, 0, 0, nu_c(0), 0] (on the reference,
    moving at the command, controller state at rest; with an actuator ``lag`` [s] > 0
    the actuators at the command, tau_a(0) = tau(0)), by RK4 with ``step`` [s] up to
    ``t_end`` [s].

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The times, shape (N,), and the states X, shape (N, the width of
        :func:`loop_state_layout`).
    """
    model = loop_model(controller, reference, lag)
    layout = loop_state_layout(controller, lag)
    n_x = layout.width
    X0 = _initial_state(controller, reference, p, lag)
    tX = ca.SX.sym("tX", 1 + n_x)
    time, X = tX[0], tX[1:]

    def rate(at: ca.SX, state: ca.SX) -> ca.SX:
        return model.rate(at, state, state[layout["q_e"]], state[layout["nu"]], p)

    one = ca.Function("rk4", [tX], [ca.vertcat(time + step, rk4(rate, time, X, step))])
    count = int(np.ceil(t_end / step))
    out = np.array(one.mapaccum(count)(np.concatenate([[0.0], X0])))
    return np.concatenate([[0.0], out[0]]), np.vstack([X0, out[1:].T])


def sampled_trajectory(controller: Controller, reference: str, p: np.ndarray, t_end: float,
                       rate: float, delay: int, substeps: int, lag: float = 0.0,
                       tau_max: float = math.inf,
                       plant: tuple[np.ndarray, np.ndarray] | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The sampled closed loop at ``rate`` [Hz] with ``delay`` samples of lag on the
    posture and the velocity (the sensor delay of the simulator): :func:`step_map`
    folded from the X(0) of :func:`nominal_trajectory` (the buffers holding it; the
    actuators at 0, as the simulator's start) up to
    ``t_end`` [s], each wheel's torque limited to ``tau_max`` [N m] (inf: none).  It is
    the loop the simulator runs on the model plant (the generated controller step under
    its anti-windup rule, the torque clipped and held, the actuator lag), without noise or
    disturbance; with ``plant`` = (p_wheels, S_nu) on that plant and through those
    encoders (:func:`step_map` with ``plant``).  Gains whose start from rest asks for
    more torque than a motor has can diverge in the continuous loop without a limit and
    track in the simulator's:
    the transient saturates, the loop settles where it is stable.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The sample times k / rate, shape (N,), and the states X at them, shape (N, the
        width of :func:`loop_state_layout`).
    """
    layout = loop_state_layout(controller, lag)
    X0 = _initial_state(controller, reference, p, lag)
    step = step_map(controller, reference, delay, delay, substeps, lag, limited=True,
                    plant=plant is not None)
    h = 1.0 / rate
    tZ = ca.SX.sym("tZ", 1 + step.size1_in(2))
    Z_next = step(tZ[0], h, tZ[1:], p, np.full(2, tau_max), *(plant or ()))[0]
    one = ca.Function("sample", [tZ], [ca.vertcat(tZ[0] + h, Z_next)])
    if lag:  # the simulator's actuators start from 0 (dcl_actuators.c)
        X0[layout["tau_a"]] = 0.0
    Z0 = np.concatenate([X0, np.tile(X0[layout["nu"]], delay),
                         np.tile(X0[layout["q_e"]], delay)])
    count = int(np.ceil(t_end * rate))
    out = np.array(one.mapaccum(count)(np.concatenate([[0.0], Z0])))
    return (np.concatenate([[0.0], out[0]]),
            np.vstack([X0, out[1:1 + layout.width].T]))
