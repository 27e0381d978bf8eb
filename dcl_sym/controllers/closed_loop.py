"""Plant and any controller assembled into the functions that are simulated and
compiled.

Layouts (documented again in the generated README), for a controller ``c``
(:class:`dcl_sym.controllers.Controller`):

- closed-loop state ``X``: [x, y, theta, v, omega, *c.state_names, theta_r] — robot
  posture [m, m, rad], velocity [m/s, rad/s], the controller state, reference heading
  [rad] (:func:`state_names`);
- reference sample ``ref`` (9): [x_r, y_r, theta_r, v_r, omega_r, v_r_dot, omega_r_dot,
  v_r_ddot, omega_r_ddot];
- parameters ``p``: ``c.param_names`` (the controller's robot model, then its gains);
  plant parameters ``p_plant`` (8): [m, I, R, r, d] of the simulated robot, its wheels'
  spin inertia I_w, each wheel's torque limit (:data:`PLANT_PARAM_NAMES`);
- recorded outputs ``y``: tau [N m], q_e [m, m, rad], nu_c [m/s, rad/s], the controller's
  own outputs (e.g. the sliding variable ``s``), q_r [m, m, rad] (:func:`output_layout`).

A :class:`ClosedLoop` (reference, controller, torque limits) gives the closed loop's
rate, its compiled system and constants and their names; the functions of the
controller alone (its law, its discrete step, its layouts) and of the plant alone (the
torque held, per reference) are functions here.  Every function is named after its
controller (``dcl_sys_<reference>_<controller>``, ``dcl_controller_step_<controller>``,
...); nothing here depends on which controller.  A run with a finite torque limit steps
``dcl_sys_limited_<reference>_<controller>``, the closed loop under the anti-windup rule
of :mod:`dcl_sym.controllers.anti_windup` (for a controller with integrators;
:attr:`ClosedLoop.system_name`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from ..core import symbols as sym
from ..core.calculus import reduce_angle_trig
from ..core.model import BODY_FRAME, plant_acceleration, velocity_matrix
from ..core.params import ROBOT_NAMES
from ..core.reference import Reference, reference_signals
from ..core.tracking import error_transform
from . import Controller
from .anti_windup import limited_state_rate, limited_step_state
from .layout import (
    PLANT_OUTPUTS,
    PLANT_PARAMS,
    PLANT_STATE,
    PLANT_WHEEL_PARAMS,
    REFERENCE,
    SIGNALS,
    Layout,
    closed_loop_state,
    error_loop_state,
)

__all__ = [
    "ClosedLoop",
    "REF_NAMES",
    "PLANT_PARAM_NAMES",
    "PLANT_STATE_NAMES",
    "PLANT_OUTPUT_NAMES",
    "error_state_layout",
    "plant_state",
    "state_layout",
    "state_names",
    "applied_torque",
    "torque_limits",
    "output_layout",
    "controller_function",
    "controller_step_function",
    "plant_system",
    "plant_rk4_step",
    "rk4",
    "reference_function",
    "plant_vector",
    "reference_input",
]

#: The reference sample's components (:data:`~dcl_sym.controllers.layout.REFERENCE`).
REF_NAMES = REFERENCE.names
#: The plant state's (:data:`~dcl_sym.controllers.layout.PLANT_STATE`).
PLANT_STATE_NAMES = PLANT_STATE.names
#: The simulated robot: its physical parameters, its wheels' spin inertia I_w
#: [kg m^2], then each wheel's actuator torque limit [N m] (infinite: no limit; the
#: torque applied is the demand saturated to it)
#: (:data:`~dcl_sym.controllers.layout.PLANT_PARAMS`).
PLANT_PARAM_NAMES = PLANT_PARAMS.names
#: What the plant alone records (sampled controller): posture error, reference posture.
PLANT_OUTPUT_NAMES = tuple(block.name for block in PLANT_OUTPUTS.blocks)


def plant_vector(robot: Sequence[float], I_w: float = 0.0,
                 tau_max: Sequence[float] = (math.inf, math.inf)) -> np.ndarray:
    """The plant's parameters ``p_plant`` in the order of :data:`PLANT_PARAM_NAMES`: the
    simulated robot's [m, I, R, r, d], its wheels' spin inertia I_w [kg m^2] (0: the
    paper's massless wheels) and each wheel's torque limit [N m] (inf: none)."""
    values = {**dict(zip(ROBOT_NAMES, robot, strict=True)), "I_w": I_w,
              "tau_max_l": tau_max[0], "tau_max_r": tau_max[1]}
    return np.array([values[name] for name in PLANT_PARAM_NAMES], dtype=float)


def reference_input(signals, theta_r):
    """The ``ref`` input of a controller (layout :data:`REF_NAMES`): x_r, y_r of the
    reference signals (layout :data:`dcl_sym.core.reference.SIGNAL_NAMES`), the
    reference heading theta_r [rad] (integrated from omega_r: continuous), then the
    rates.  Symbolic (``signals`` an SX column) or numeric (a 1-D array)."""
    position, rates = signals[SIGNALS["p_r"]], signals[SIGNALS.through("nu_r", "nu_r_ddot")]
    if isinstance(signals, ca.SX):
        return ca.vertcat(position, theta_r, rates)
    return np.concatenate([position, np.ravel(theta_r), rates])


_ref = ca.vertcat(sym.q_r, sym.nu_r, sym.nu_r_dot, sym.nu_r_ddot)
_robot = ca.vertcat(*(sym.ROBOT_SYMBOLS[n] for n in PLANT_PARAMS.block("robot").components),
                    sym.I_w)
#: omega_r of the reference signals: the rate of the reference heading.
_OMEGA_R = SIGNALS.index("omega_r")


def state_layout(controller: Controller) -> Layout:
    """The closed-loop state's layout under ``controller``: [q, nu, xc, theta_r]
    (:func:`dcl_sym.controllers.layout.closed_loop_state`)."""
    return closed_loop_state(controller.state_names, [unit for _, unit in controller.state])


def error_state_layout(controller: Controller) -> Layout:
    """The loop state in error coordinates under ``controller``: [q_e, nu, xc]
    (:func:`dcl_sym.controllers.layout.error_loop_state`)."""
    return error_loop_state(controller.state_names, [unit for _, unit in controller.state])


def plant_state(controller: Controller, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plant's state Y (6,) (:data:`~dcl_sym.controllers.layout.PLANT_STATE`) and
    the controller state (n_xc,) in the closed-loop state ``X`` (6 + n_xc,) under
    ``controller``."""
    layout = state_layout(controller)
    return (np.concatenate([X[layout.through("q", "nu")], X[layout.span("theta_r")]]),
            X[layout["xc"]])


def state_names(controller: Controller) -> tuple[str, ...]:
    """The closed-loop state's components under ``controller``."""
    return state_layout(controller).names


def output_layout(controller: Controller) -> tuple[tuple[str, int], ...]:
    """(name, size) of each recorded output, in the order of ``y``."""
    extra = tuple((name, expr.numel()) for name, expr in controller.built.outputs.items())
    return (("tau", 2), ("q_e", 3), ("nu_c", 2), *extra, ("q_r", 3))


@cache
def _controller_laws(controller: Controller) -> tuple[ca.SX, ...]:
    """tau, xc_dot, q_e, nu_c, *outputs in terms of q, nu, ref, xc and p, in the form
    compiled: sin/cos of theta_e from those of theta_e/2 (exact, fewer calls in the C;
    the verifier's ``codegen_trig`` claim proves the forms equal)."""
    laws = controller.built
    outs = [laws.tau, laws.xc_dot, sym.q_e, laws.nu_c, *laws.outputs.values()]
    outs = reduce_angle_trig(outs, sym.theta_e)
    return tuple(ca.substitute(outs, [sym.q_e], [error_transform(sym.q, sym.q_r)]))


def _function(name: str, inputs: list, outputs: list, names_in: list, names_out: list
              ) -> ca.Function:
    """A named SX Function with common subexpressions eliminated (fewer operations in
    the generated C; the same values)."""
    return ca.Function(name, inputs, ca.cse(outputs), names_in, names_out)


def _extra_names(controller: Controller) -> list[str]:
    return list(controller.built.outputs)


def controller_function(controller: Controller) -> ca.Function:
    """The continuous-time controller:
    (q, nu, ref, xc, p) -> (tau, xc_dot, q_e, nu_c, *outputs)."""
    return _function(
        f"dcl_controller_{controller.name}",
        [sym.q, sym.nu, _ref, controller.state_symbols, controller.p],
        list(_controller_laws(controller)),
        ["q", "nu", "ref", "xc", "p"],
        ["tau", "xc_dot", "q_e", "nu_c", *_extra_names(controller)],
    )


def controller_step_function(controller: Controller, name: str | None = None,
                             limited: bool = False) -> ca.Function:
    """The embeddable controller step:
    (q, nu, ref, xc, p, dt) -> (tau, xc_new, q_e, nu_c, *outputs), named
    :attr:`ClosedLoop.step_name` unless ``name`` is given; with ``limited`` (for a
    controller with integrators: :meth:`ClosedLoop.applies_limits`)
    ``dcl_controller_step_limited_<name>``, which takes the torque
    limits ``tau_max`` [N m] (2, > 0, may be inf) last and keeps xc_new by the
    anti-windup rule of the firmware step
    (:func:`dcl_sym.controllers.anti_windup.limited_step_state`).

    Called at each sample with the measured q, nu and the controller state xc returned by
    the previous call; dt is the time since that call (0 at the first).  The state is
    advanced first, from the current measurement (xc + dt xc_dot: for the paper's
    controller the integral of e_nu and the observer, by a semi-implicit Euler step),
    then the torque is computed with the advanced state and held until the next sample.
    Advancing from the current sliding variable keeps the fast observer loop stable at
    rates where forward Euler (the state advanced from the previous sample) is not.
    """
    tau, xc_dot, q_e, nu_c, *extra = _controller_laws(controller)
    xc = controller.state_symbols
    dt = ca.SX.sym("dt")
    xc_new = xc + dt * xc_dot
    inputs = [sym.q, sym.nu, _ref, xc, controller.p, dt]
    names = ["q", "nu", "ref", "xc", "p", "dt"]
    limited = limited and ClosedLoop.applies_limits(controller)
    if limited:
        tau_max = ca.SX.sym("tau_max", 2)
        xc_new = limited_step_state(
            controller, lambda state: ca.substitute(tau, xc, state), xc, xc_new, tau_max)
        inputs, names = [*inputs, tau_max], [*names, "tau_max"]
    outs = ca.substitute([tau, q_e, nu_c, *extra], [xc], [xc_new])
    return _function(
        name or _step_name(controller, limited), inputs, [outs[0], xc_new, *outs[1:]], names,
        ["tau", "xc_new", "q_e", "nu_c", *_extra_names(controller)],
    )


def reference_function(reference: Reference) -> ca.Function:
    """The reference generator: t -> the reference signals of
    :data:`dcl_sym.core.reference.SIGNAL_NAMES` (theta_r0 is the principal-branch heading)."""
    t, signals = reference_signals(reference)
    return _function(f"dcl_reference_{reference.name}", [t], [signals], ["t"], ["signals"])


def _step_name(controller: Controller, anti_windup: bool) -> str:
    kind = "controller_step_limited" if anti_windup else "controller_step"
    return f"dcl_{kind}_{controller.name}"


@dataclass(frozen=True)
class ClosedLoop:
    """A reference, a controller and the sample chain's torque limits: the closed loop
    that is simulated, compiled and verified, with its functions and their names.

    Parameters
    ----------
    reference : Reference
        The path followed (:data:`dcl_sym.core.reference.REFERENCES`).
    controller : Controller
        Any controller of :data:`dcl_sym.controllers.CONTROLLERS`.
    limited : bool
        The actuators have finite torque limits: the controller's integrators follow the
        anti-windup rule of :mod:`dcl_sym.controllers.anti_windup`.  Kept only where the
        rule applies (:meth:`applies_limits`): a controller without integrators has one
        closed loop, so ``ClosedLoop(r, c, True) == ClosedLoop(r, c)`` for it.

    Examples
    --------
    >>> from dcl_sym import CONTROLLERS, ClosedLoop
    >>> from dcl_sym.core.reference import REFERENCES
    >>> loop = ClosedLoop(REFERENCES["circle"], CONTROLLERS["paper"], limited=True)
    >>> loop.system_name, loop.constants_name
    ('dcl_sys_limited_circle_paper', 'dcl_const_limited_circle_paper')
    >>> loop.step_name
    'dcl_controller_step_limited_paper'
    >>> ClosedLoop(REFERENCES["circle"], CONTROLLERS["kanayama_ct"], limited=True).limited
    False
    """

    reference: Reference
    controller: Controller
    limited: bool = False

    def __post_init__(self):
        object.__setattr__(self, "limited",
                           bool(self.limited) and self.applies_limits(self.controller))

    @staticmethod
    def applies_limits(controller: Controller) -> bool:
        """Whether finite torque limits change the closed loop of ``controller``: it has
        integrators to protect (without them the anti-windup rule is the law itself)."""
        return bool(controller.integrators)

    @property
    def _suffix(self) -> str:
        return ("limited_" if self.limited else "") + \
            f"{self.reference.name}_{self.controller.name}"

    @property
    def system_name(self) -> str:
        """The compiled closed loop's name: ``dcl_sys_<reference>_<controller>``, or
        ``dcl_sys_limited_<reference>_<controller>`` under the anti-windup rule."""
        return f"dcl_sys_{self._suffix}"

    @property
    def constants_name(self) -> str:
        """The name of :meth:`constants`: ``dcl_const_...`` beside :attr:`system_name`."""
        return f"dcl_const_{self._suffix}"

    @property
    def step_name(self) -> str:
        """The name of the controller's discrete step in this loop:
        ``dcl_controller_step_<controller>``, or ``dcl_controller_step_limited_<controller>``
        under the anti-windup rule (:func:`controller_step_function`)."""
        return _step_name(self.controller, self.limited)

    def rate(self) -> ca.Function:
        """X_dot = f(t, X, tau_d, p, p_plant): the plant (its own parameters p_plant)
        under the continuous-time controller, the reference heading integrated from
        omega_r; X (:func:`state_layout`), tau_d [N m] (2,), p (the controller's
        ``param_names``), p_plant (:data:`PLANT_PARAM_NAMES`).

        Under :attr:`limited` the controller's integrators follow the anti-windup rule
        under the plant's torque limits
        (:func:`dcl_sym.controllers.anti_windup.limited_state_rate`, about 2.5 times the
        operations of the law alone: the rates of the torque by AD); without, the law's
        rates: the same values whenever the limits are infinite.
        """
        reference, controller = self.reference, self.controller
        t, signals = reference_signals(reference)
        layout = state_layout(controller)
        X = ca.SX.sym("X", layout.width)
        tau_d = ca.SX.sym("tau_d", 2)
        p = ca.SX.sym("p", len(controller.param_names))
        p_plant = ca.SX.sym("p_plant", PLANT_PARAMS.width)
        q, nu, xc, theta_r = (X[layout[name]] for name in ("q", "nu", "xc", "theta_r"))
        ref = reference_input(signals, theta_r)
        tau, xc_dot, *_ = controller_function(controller)(q, nu, ref, xc, p)
        plant = _plant_rate(q, nu, tau, tau_d, p_plant)
        if self.limited:
            xc_dot = limited_state_rate(controller, tau, torque_limits(p_plant), xc, xc_dot,
                                        ca.vertcat(t, q, nu, theta_r),
                                        ca.vertcat(1, plant, signals[_OMEGA_R]))
        return _function(
            f"dcl_rhs_{self._suffix}", [t, X, tau_d, p, p_plant],
            [ca.vertcat(plant, xc_dot, signals[_OMEGA_R])],
            ["t", "X", "tau_d", "p", "p_plant"], ["X_dot"],
        )

    def outputs(self) -> ca.Function:
        """What a run records besides the state: ``(t, X, p) -> (tau, q_e, nu_c,
        *outputs, q_r)`` of :func:`output_layout` (the law's demand: the same with or
        without limits)."""
        reference, controller = self.reference, self.controller
        t, signals = reference_signals(reference)
        layout = state_layout(controller)
        X = ca.SX.sym("X", layout.width)
        p = ca.SX.sym("p", len(controller.param_names))
        ref = reference_input(signals, X[layout["theta_r"]])
        q_r = ref[REFERENCE["q_r"]]
        tau, _, q_e, nu_c, *extra = controller_function(controller)(
            X[layout["q"]], X[layout["nu"]], ref, X[layout["xc"]], p)
        return _function(
            f"dcl_outputs_{reference.name}_{controller.name}", [t, X, p],
            [tau, q_e, nu_c, *extra, q_r], ["t", "X", "p"],
            [name for name, _ in output_layout(controller)],
        )

    def system(self) -> ca.Function:
        """The closed loop as the compiled integrator calls it, named
        :attr:`system_name`: (t, X, tau_d, p, p_plant, c) -> (X_dot, y), y = the outputs
        of :func:`output_layout` stacked (the torque the wheels get, saturated), so every
        evaluation of the rate also gives what is recorded.  ``c`` holds what depends on
        the parameters alone (the reduced inertia, its inverse ...), from
        :meth:`constants` once per run instead of at every evaluation: the same
        operations on the same values, so the same results."""
        return _split_system(self)[0]

    def constants(self) -> ca.Function:
        """(p, p_plant) -> c of :meth:`system`, named :attr:`constants_name`."""
        return _split_system(self)[1]


@cache
def _split_system(loop: ClosedLoop) -> tuple[ca.Function, ca.Function]:
    """The closed loop with its parameters' own subexpressions
    (``casadi.extract_parametric``) as the input c, and c of the parameters."""
    t = ca.SX.sym("t")
    X = ca.SX.sym("X", state_layout(loop.controller).width)
    tau_d = ca.SX.sym("tau_d", 2)
    p = ca.SX.sym("p", len(loop.controller.param_names))
    p_plant = ca.SX.sym("p_plant", PLANT_PARAMS.width)
    X_dot = loop.rate()(t, X, tau_d, p, p_plant)
    tau, *rest = loop.outputs()(t, X, p)
    y = ca.vertcat(applied_torque(tau, p_plant), *rest)  # the torque the wheels get
    # shared subexpressions first, so that each parametric one becomes one entry of c
    out, symbols, values = ca.extract_parametric(ca.cse(ca.vertcat(X_dot, y)),
                                                 ca.vertcat(p, p_plant))
    c, n = ca.vertcat(*symbols), X_dot.numel()
    system = _function(
        loop.system_name, [t, X, tau_d, p, p_plant, c],
        [out[:n], out[n:]], ["t", "X", "tau_d", "p", "p_plant", "c"], ["X_dot", "y"],
    )
    constants = _function(loop.constants_name, [p, p_plant], [ca.vertcat(*values)],
                          ["p", "p_plant"], ["c"])
    return system, constants


def plant_system(reference: Reference, wheels: bool = False) -> ca.Function:
    """The plant and the reference heading with the torque held (the sampled
    controller's zero-order hold), as the compiled integrator calls it:
    (t, Y, tau, tau_d, p_plant) -> (Y_dot, y), Y = [x, y, theta, v, omega, theta_r],
    y = [q_e, q_r] (:data:`PLANT_OUTPUT_NAMES`); with ``wheels``
    ``dcl_plant_sys_wheels_<reference>``, a plant whose wheels differ, its last input
    ``p_wheels`` (:data:`~dcl_sym.controllers.layout.PLANT_WHEEL_PARAMS`: p_plant, then
    r_left, r_right [m]) in place of p_plant."""
    t, signals = reference_signals(reference)
    Y = ca.SX.sym("Y", PLANT_STATE.width)
    tau, tau_d = ca.SX.sym("tau", 2), ca.SX.sym("tau_d", 2)
    params = PLANT_WHEEL_PARAMS if wheels else PLANT_PARAMS
    p_plant = ca.SX.sym("p_wheels" if wheels else "p_plant", params.width)
    radii = p_plant[PLANT_WHEEL_PARAMS["radii"]] if wheels else None
    q, nu = Y[PLANT_STATE["q"]], Y[PLANT_STATE["nu"]]
    q_r = ca.vertcat(signals[SIGNALS["p_r"]], Y[PLANT_STATE["theta_r"]])
    Y_dot = ca.vertcat(_plant_rate(q, nu, tau, tau_d, p_plant, radii), signals[_OMEGA_R])
    y = ca.vertcat(error_transform(q, q_r), q_r)
    kind = "plant_sys_wheels" if wheels else "plant_sys"
    return _function(
        f"dcl_{kind}_{reference.name}", [t, Y, tau, tau_d, p_plant], [Y_dot, y],
        ["t", "Y", "tau", "tau_d", "p_wheels" if wheels else "p_plant"], ["Y_dot", "y"],
    )


def applied_torque(tau: ca.SX, p_plant: ca.SX) -> ca.SX:
    """The torque the actuators apply: the demand saturated to +-tau_max per wheel (the
    demand itself, bit for bit, with infinite limits)."""
    limit = torque_limits(p_plant)
    return ca.fmin(ca.fmax(tau, -limit), limit)


def torque_limits(p_plant: ca.SX) -> ca.SX:
    """The actuators' limits [tau_max_l, tau_max_r] [N m] in the plant parameters."""
    return p_plant[PLANT_PARAMS["tau_max"]]


def _plant_rate(q: ca.SX, nu: ca.SX, tau: ca.SX, tau_d: ca.SX, p_plant: ca.SX,
                radii: ca.SX | None = None) -> ca.SX:
    """[q_dot, nu_dot] of the robot with its own parameters p_plant, eqs (2), (4), under
    the applied (saturated) torque; with ``radii`` (2) each wheel's own radius [m]
    (:mod:`dcl_sym.core.model`), else both r."""
    symbols, values = _robot, p_plant[PLANT_PARAMS.through("robot", "I_w")]
    wheels = None
    if radii is not None:
        wheels = (sym.r_left, sym.r_right)
        symbols, values = ca.vertcat(symbols, *wheels), ca.vertcat(values, radii)
    nu_dot = ca.substitute(
        plant_acceleration(BODY_FRAME, sym.nu, sym.tau, sym.tau_d, sym.I_w, wheels),
        symbols, values)
    nu_dot = ca.substitute([nu_dot], [sym.nu, sym.tau, sym.tau_d],
                           [nu, applied_torque(tau, p_plant), tau_d])[0]
    return ca.vertcat(velocity_matrix(q) @ nu, nu_dot)


def rk4(rate, t: ca.SX, X: ca.SX, h: ca.SX) -> ca.SX:
    """One classical RK4 step of X_dot = rate(t, X) over h."""
    k1 = rate(t, X)
    k2 = rate(t + h / 2, X + h / 2 * k1)
    k3 = rate(t + h / 2, X + h / 2 * k2)
    k4 = rate(t + h, X + h * k3)
    return X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def plant_rk4_step(reference: Reference) -> ca.Function:
    """One RK4 step of the plant and the reference heading with the torque held (the
    sampled controller's zero-order hold): (t, Y, tau, tau_d, p_plant, h) -> Y_next,
    Y = [x, y, theta, v, omega, theta_r]."""
    system = plant_system(reference)
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    Y = ca.SX.sym("Y", PLANT_STATE.width)
    tau, tau_d = ca.SX.sym("tau", 2), ca.SX.sym("tau_d", 2)
    p_plant = ca.SX.sym("p_plant", PLANT_PARAMS.width)
    return _function(
        f"dcl_plant_rk4_{reference.name}", [t, Y, tau, tau_d, p_plant, h],
        [rk4(lambda time, state: system(time, state, tau, tau_d, p_plant)[0], t, Y, h)],
        ["t", "Y", "tau", "tau_d", "p_plant", "h"], ["Y_next"],
    )
