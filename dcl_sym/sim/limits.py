"""What a run can be, derived from its scenario before it starts: its parameter vectors,
the reference's start and extremes, the least rate a sampled controller needs, and the
bounds beyond which a run has diverged.

**The least rate.**  A sampled controller that samples the continuous closed loop's
fastest mode (|lambda|max of the loop linearized by AD at the reference's start: zero
error, the controller state zero) less than once per period cannot see it at all; such a
rate, below |lambda|max / (2 pi), is refused up front (:func:`check_sampling`).  For the
paper's controller that mode is the observer's, 527 rad/s at mu = 2000: 84 Hz (measured,
250 Hz still diverges and 300 Hz tracks); for the classic ones it is 20-30 rad/s, below
the 20 Hz floor of :data:`dcl_sym.sim.scenario.MIN_CONTROLLER_RATE`.  The bound is far
below the Nyquist rate (twice that) on purpose: a saturating law is that fast only
inside its boundary layer (the paper's sliding term tanh(kappa S) gives sigma1 kappa =
5000 rad/s at kappa = 1000, and at 1 kHz it chatters but stays bounded,
docs/guide/simulation.md), so
between the two the run is allowed, and diverges or not as below.

**Divergence.**  A run has diverged when the robot moves or turns :data:`FACTOR` times
faster than the scale of its scenario (the faster of its reference and its initial
velocity, and at least 1 m/s, 1 rad/s), when its heading is more than :data:`FACTOR`
turns off the reference, or when a wheel torque exceeds :data:`FACTOR` times the largest
disturbance torque (and at least 1 N m).  No faithful run comes near: over the shipped
comparison scenarios, with the published and the tuned gains, the peaks stay below 74
times the speed scale, 422 times the turn rate scale, 48 turns and 1700 times the torque
scale (the tuned runs under model mismatch: 92 kN m against 55 N m of disturbance), while
a runaway sampled loop passes the torque bound within a fraction of a second.  The same
bounds are checked on the continuous loop's solution and after every sample interval of
the sampled loop (:func:`first_breach`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from ..controllers import ROBOT_NAMES, Controller
from ..controllers.closed_loop import ClosedLoop, plant_vector
from ..controllers.layout import SIGNALS
from ..core.reference import REFERENCES, reference_signals
from ..errors import ScenarioError

__all__ = ["FACTOR", "RunBounds", "check_sampling", "closed_loop", "fastest_mode", "first_breach",
           "limited", "reference_extremes", "reference_start", "run_bounds", "scenario_params"]

#: How many times the scale of its scenario a run may reach before it has diverged.
FACTOR = 1e4


def scenario_params(scenario) -> tuple[np.ndarray, np.ndarray]:
    """The controller's parameter vector p (its robot model, then its gains) and the
    plant's p_plant (8: the simulated robot, its wheels' spin inertia, then each wheel's
    torque limit)."""
    p = scenario.descriptor.param_vector(scenario.robot, scenario.gains)
    robot = [getattr(scenario.plant_params, n) for n in ROBOT_NAMES]
    return p, plant_vector(robot, scenario.physics.I_w, scenario.tau_max)


def limited(scenario) -> bool:
    """Whether a wheel of the scenario has a finite torque limit: then its
    continuous-time run steps the closed loop under the anti-windup rule
    (:func:`closed_loop`)."""
    return any(math.isfinite(limit) for limit in scenario.tau_max)


def closed_loop(scenario) -> ClosedLoop:
    """The closed loop a scenario runs: its reference, its controller, under the
    anti-windup rule when a wheel's torque limit is finite (:func:`limited`)."""
    return ClosedLoop(REFERENCES[scenario.reference], scenario.descriptor, limited(scenario))


@cache
def reference_start(reference: str) -> np.ndarray:
    """The reference's signals (:data:`dcl_sym.core.reference.SIGNAL_NAMES`) at t = 0."""
    t, signals = reference_signals(REFERENCES[reference])
    return np.array(ca.Function("r", [t], [signals])(0.0)).ravel()


@cache
def _speeds(reference: str) -> ca.Function:
    t, signals = reference_signals(REFERENCES[reference])
    return ca.Function("nu_r", [t], [signals[SIGNALS["nu_r"]]])


@cache
def reference_extremes(reference: str, T: float, samples: int = 4001
                       ) -> tuple[float, float, float]:
    """(least v_r [m/s], greatest v_r [m/s], greatest |omega_r| [rad/s]) over [0, T], on
    ``samples`` uniform times."""
    times = np.linspace(0.0, T, samples)
    nu_r = np.array(_speeds(reference).map(samples)(times))
    return float(nu_r[0].min()), float(nu_r[0].max()), float(np.abs(nu_r[1]).max())


@cache
def _jacobian(reference: str, controller: Controller) -> ca.Function:
    """(X, p, p_plant) -> d X_dot / d X of the continuous closed loop at t = 0, tau_d = 0."""
    rhs = ClosedLoop(REFERENCES[reference], controller).rate()
    X = ca.SX.sym("X", rhs.size1_in(1))
    p, p_plant = ca.SX.sym("p", rhs.size1_in(3)), ca.SX.sym("p_plant", rhs.size1_in(4))
    rate = rhs(ca.SX(0), X, ca.SX.zeros(2), p, p_plant)
    return ca.Function("J", [X, p, p_plant], [ca.jacobian(rate, X)])


def fastest_mode(scenario) -> float:
    """|lambda|max [rad/s] of the continuous closed loop of ``scenario``, linearized at
    the reference's start: the posture and velocity of the reference, the controller
    state zero."""
    r0 = reference_start(scenario.reference)
    n = len(scenario.descriptor.state)
    X = np.concatenate([[r0[0], r0[1], r0[8], r0[2], r0[3]], np.zeros(n), [r0[8]]])
    A = np.array(_jacobian(scenario.reference, scenario.descriptor)(X, *scenario_params(
        scenario)))
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def check_sampling(scenario) -> None:
    """Refuse a sampled run the controller cannot keep up with: a rate that samples the
    loop's fastest mode less than once per period, or a measurement delay as long as
    the run."""
    rate = scenario.controller_rate
    if rate <= 0:
        return
    samples = math.floor(scenario.T * rate + 1e-9)
    if scenario.sensors.delay >= samples:
        raise ScenarioError(
            f"`sensors.delay` = {scenario.sensors.delay} samples is "
            f"{scenario.sensors.delay / rate:.3g} s at {rate:g} Hz, as long as the run or "
            f"longer (T = {scenario.T:g} s, {samples} samples): the controller would never "
            f"see a measurement; give a delay below {samples} samples")
    mode = fastest_mode(scenario)
    least = mode / (2 * math.pi)
    if rate < least:
        raise ScenarioError(
            f"`controller_rate` = {rate:g} Hz cannot track this loop: its fastest mode is "
            f"{mode:.3g} rad/s, {least:.3g} Hz (controller `{scenario.controller}`, the "
            "loop linearized at the reference's start), which it would sample less than "
            f"once per period; give at least {math.ceil(least):d} Hz (e.g. --set "
            "simulation.controller_rate=1000)")


@dataclass(frozen=True)
class RunBounds:
    """The bounds of a run (see the module docstring), each with what it is ``FACTOR``
    times, in words."""

    speed: float  # m/s
    turn_rate: float  # rad/s
    heading_error: float  # rad
    torque: float  # N m
    scales: dict


@cache
def _bounds(reference: str, T: float, nu0: tuple, theta_e0: float, torque: float
            ) -> RunBounds:
    v_low, v_high, omega_high = reference_extremes(reference, T)
    speed = max(1.0, abs(v_low), abs(v_high), abs(nu0[0]))
    turn = max(1.0, omega_high, abs(nu0[1]))
    scale = max(1.0, torque)
    return RunBounds(FACTOR * speed, FACTOR * turn, abs(theta_e0) + 2 * math.pi * FACTOR,
                     FACTOR * scale,
                     {"speed": f"{FACTOR:g} x the scenario's speed scale, {speed:.3g} m/s",
                      "turn_rate": f"{FACTOR:g} x its turn rate scale, {turn:.3g} rad/s",
                      "heading_error": f"{FACTOR:g} turns off the reference",
                      "torque": f"{FACTOR:g} x its largest disturbance torque, {scale:.3g} "
                                "N m"})


def run_bounds(scenario) -> RunBounds:
    """The bounds of a run of ``scenario``."""
    torque = max(abs(v) for d in (scenario.left, scenario.right)
                 for v in (d.base, *(value for _, _, value in d.steps)))
    return _bounds(scenario.reference, scenario.T, scenario.nu0, scenario.q_e0[2], torque)


def first_breach(bounds: RunBounds, t: np.ndarray, nu: np.ndarray, theta_e: np.ndarray,
                 tau: np.ndarray) -> str | None:
    """Where a run of these arrays (times (N,), nu (N, 2), theta_e (N,), tau (N, 2))
    first leaves its bounds, as "at t = ... s: `name` is ..., beyond ..."; None if it
    never does."""
    checks = (("v", np.abs(nu[:, 0]), "m/s", "speed"),
              ("omega", np.abs(nu[:, 1]), "rad/s", "turn_rate"),
              ("theta_e", np.abs(theta_e), "rad", "heading_error"),
              ("tau", np.abs(tau).max(axis=1), "N m", "torque"))
    first = None
    for name, values, unit, key in checks:
        limit = getattr(bounds, key)
        out = np.flatnonzero(~(values <= limit))  # a NaN is out too
        if len(out) and (first is None or t[out[0]] < first[0]):
            first = (t[out[0]], name, values[out[0]], unit, key)
    if first is None:
        return None
    when, name, value, unit, key = first
    shown = "|tau| (a wheel's)" if name == "tau" else f"|{name}|"
    return (f"at t = {when:.6g} s: {shown} is {value:.3g} {unit}, beyond "
            f"{getattr(bounds, key):.3g} {unit} ({bounds.scales[key]})")
