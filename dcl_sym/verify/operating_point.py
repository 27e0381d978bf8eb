"""Where the stability margins linearize (:mod:`dcl_sym.verify.margins`,
:mod:`dcl_sym.verify.delay_margin`): the options, the nominal trajectory and its frozen
points, and the Jacobians of the continuous loop there.

The **nominal trajectory** is the closed loop started on the reference: the continuous
one (:func:`dcl_sym.verify.loop_models.nominal_trajectory`), or with
:attr:`MarginOptions.nominal_rate` > 0 the sampled one at that rate, the simulator's rule
(:func:`dcl_sym.verify.loop_models.sampled_trajectory`: the generated controller step,
the torque held, :attr:`MarginOptions.nominal_delay` samples of sensor delay).  Gains
whose sampled loop is stable at the rate they run at while the continuous loop is not
(a fast observer far from its continuous limit) need the sampled run: the continuous
one diverges there.  The analyses freeze it at
:attr:`MarginOptions.points` times evenly spread over ``[settle, settle + span)`` and
report the worst point.  For the paper's controller it is the reference itself (q_e = 0,
nu = nu_r, xc = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np

from ..controllers import Controller
from ..controllers.layout import PLANT_WHEEL_PARAMS
from ..core.checks import MEASUREMENTS
from ..core.params import ROBOT_NAMES, RobotParams
from ..core.reference import REFERENCES
from ..errors import MarginError
from .loop_models import loop_model, loop_state_layout, nominal_trajectory, sampled_trajectory

__all__ = ["MarginOptions", "MarginPlant", "Nominal", "check_jitter", "check_measurement",
           "check_request", "closed_loop_jacobian", "largest_real_part", "loop_jacobians",
           "measurement_lags", "nominal_run", "selection"]


@dataclass(frozen=True)
class MarginPlant:
    """A plant that is not the controller's model, for the sampled analyses
    (:attr:`MarginOptions.plant`): the robot the torque moves, and the wheels the
    encoders count.

    Parameters
    ----------
    robot : RobotParams
        The plant's m [kg], I [kg m^2], R [m], r [m], d [m].
    I_w : float
        Each wheel's spin inertia [kg m^2], finite and >= 0.
    radii : (float, float) or None
        Each wheel's radius (left, right) [m], > 0; None: both ``robot.r``.
    odometry : (float, float) or None
        The radii [m] the encoders' turns are converted with (the controller's model's
        wheels, ``[robot] r_left, r_right``), > 0; None: the velocity is measured true
        (no encoders).

    Examples
    --------
    >>> from dcl_sym import MarginPlant, RobotParams
    >>> plant = MarginPlant(RobotParams(), radii=(0.3, 0.3), odometry=(0.303, 0.297))
    >>> [round(float(x), 4) for x in plant.encoder_map(RobotParams()).ravel()]
    [1.0, -0.0025, -0.04, 1.0]
    """

    robot: RobotParams
    I_w: float = 0.0
    radii: tuple[float, float] | None = None
    odometry: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        _number("I_w", self.I_w, "0 kg m^2", 0.0, strict=False)
        for name in ("radii", "odometry"):
            value = getattr(self, name)
            if value is None:
                continue
            if not (isinstance(value, (tuple, list)) and len(value) == 2):
                raise MarginError(f"`{name}` must be two wheel radii (left, right) [m], got "
                                  f"{value!r}")
            for k, radius in enumerate(value):
                _number(f"{name}[{k}]", radius, "0 m", 0.0)
            object.__setattr__(self, name, tuple(float(v) for v in value))

    def wheels(self) -> np.ndarray:
        """p_wheels (:data:`~dcl_sym.controllers.layout.PLANT_WHEEL_PARAMS`): the robot,
        I_w, no torque limit (the sampled map clips the command itself), the radii."""
        values = {**{n: getattr(self.robot, n) for n in ROBOT_NAMES}, "I_w": self.I_w,
                  "tau_max_l": math.inf, "tau_max_r": math.inf}
        values["r_left"], values["r_right"] = self.radii or (self.robot.r, self.robot.r)
        return np.array([float(values[n]) for n in PLANT_WHEEL_PARAMS.names])

    def encoder_map(self, model: RobotParams) -> np.ndarray:
        """S_nu (2, 2): the velocity [v, omega] the controller is given, S_nu nu, for the
        plant's nu, each wheel's turn (its rim speed v -+ R omega over its radius)
        converted with the ``odometry`` radii and the ``model``'s R (as the sensors'
        ``encoders`` in ``dcl_sampled.c``); the identity without ``odometry``."""
        if self.odometry is None:
            return np.eye(2)
        radii = np.array(self.radii or (self.robot.r, self.robot.r))
        rims = np.array([[1.0, -self.robot.R], [1.0, self.robot.R]])  # (v, omega) -> rims
        measured = np.diag(np.array(self.odometry) / radii) @ rims
        return np.array([[0.5, 0.5], [-0.5 / model.R, 0.5 / model.R]]) @ measured


@dataclass(frozen=True)
class MarginOptions:
    """Where and how finely the margins are computed.

    Parameters
    ----------
    reference : str
        A key of :data:`dcl_sym.core.reference.REFERENCES`.
    robot : RobotParams
        The controller's robot model, also the plant.
    gains : dataclass instance or None
        The controller's gains (its own gains dataclass); None: its defaults.
    points : int
        Frozen points along the nominal trajectory, >= 1.
    settle : float
        Time [s] before the first frozen point (transients of the nominal run decay).
    span : float
        Time [s] the frozen points cover (4 pi: one lap of the figure-eight).
    substeps : int
        RK4 steps of the plant per sample, >= 1.
    min_rate, max_rate : float
        Range [Hz] of the lowest-stable-rate search, 0 < min_rate < max_rate.
    actuator_lag : float
        Time constant [s] of the wheels' first-order actuator lag (``[actuators] lag``),
        finite and >= 0 (0: none): the lagged torque joins the loop state
        (:func:`dcl_sym.verify.loop_models.loop_state_layout`) of the nominal run, the
        sampled step map and the delay margins.
    nominal_rate : float
        The rate [Hz] of the nominal run, finite and >= 0: 0, the continuous loop; > 0,
        the sampled loop at that rate (the rate the controller runs at).
    nominal_delay : int
        The sensor delay [samples] of a sampled nominal run (posture and velocity),
        >= 0.
    torque_limit : float
        Each wheel's torque limit [N m] of a sampled nominal run, > 0 (inf: none).
    held : tuple of str
        Controller state entries held in the sampled analyses: their rows and columns
        of the step map's Jacobian dropped (the loop at frozen values of them, e.g. the
        adaptive estimates of :attr:`dcl_sym.controllers.Controller.adaptive`); () none.
    plant : MarginPlant or None
        The robot the sampled analyses move (the sampled nominal run, the step map of
        :func:`dcl_sym.verify.margins.worst_radius` and :func:`sampled_loop
        <dcl_sym.verify.margins.sampled_loop>`), when it is not the controller's model
        ``robot``; it needs ``nominal_rate`` > 0.  None: the model is the plant.  The
        continuous analyses take the model.

    Examples
    --------
    >>> from dcl_sym import MarginOptions
    >>> MarginOptions(points=4).points
    4
    """

    reference: str = "figure_eight"
    robot: RobotParams = field(default_factory=RobotParams)
    gains: Any = None
    points: int = 16
    settle: float = 10.0
    span: float = 4 * math.pi
    substeps: int = 8
    min_rate: float = 10.0
    max_rate: float = 1e5
    actuator_lag: float = 0.0
    nominal_rate: float = 0.0
    nominal_delay: int = 0
    torque_limit: float = math.inf
    plant: MarginPlant | None = None
    held: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.reference not in REFERENCES:
            raise MarginError(f"`reference` must be one of {', '.join(REFERENCES)}, got "
                              f"{self.reference!r}")
        for name in ("points", "substeps"):
            _whole(name, getattr(self, name), 1)
        _number("settle", self.settle, "0 s", 0.0, strict=False)
        _number("span", self.span, "0 s", 0.0)
        _number("min_rate", self.min_rate, "0 Hz", 0.0)
        _number("max_rate", self.max_rate, f"min_rate = {self.min_rate:g} Hz", self.min_rate)
        _number("actuator_lag", self.actuator_lag, "0 s (0: no lag)", 0.0, strict=False)
        object.__setattr__(self, "actuator_lag", float(self.actuator_lag))
        _number("nominal_rate", self.nominal_rate, "0 Hz (0: the continuous loop)", 0.0,
                strict=False)
        _whole("nominal_delay", self.nominal_delay, 0, " of samples")
        object.__setattr__(self, "nominal_rate", float(self.nominal_rate))
        if not (isinstance(self.torque_limit, (int, float)) and self.torque_limit > 0):
            raise MarginError(f"`torque_limit` must be a torque [N m] > 0 (inf: none), got "
                              f"{self.torque_limit!r}")
        if self.plant is not None and not self.nominal_rate:
            raise MarginError("`plant` (a plant other than the model) needs the sampled "
                              "nominal run: `nominal_rate` must be > 0, got 0")

    def plant_inputs(self) -> tuple[np.ndarray, ...]:
        """The step map's plant inputs (p_wheels, S_nu) of :attr:`plant`; () for none
        (:func:`dcl_sym.verify.loop_models.step_map` with ``plant``)."""
        if self.plant is None:
            return ()
        return self.plant.wheels(), self.plant.encoder_map(self.robot)


def _number(name: str, value: Any, bound: str, low: float, strict: bool = True) -> None:
    """Refuse a value that is not a finite number above ``low`` (or at it, not strict);
    ``bound`` is ``low`` in words, with its unit."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value < low or (strict and value == low):
        raise MarginError(f"`{name}` must be a finite number {'>' if strict else '>='} "
                          f"{bound}, got {value!r}")


def _whole(name: str, value: Any, low: int, unit: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise MarginError(f"`{name}` must be a whole number{unit} >= {low}, got {value!r}")


def check_request(rate: float, delay: int, measurement: str) -> None:
    """Refuse a sampled analysis that cannot be made.

    Parameters
    ----------
    rate : float
        Sample rate [Hz]: a finite number > 0.
    delay : int
        Lag [samples]: a whole number >= 0.
    measurement : str
        One of :data:`dcl_sym.core.checks.MEASUREMENTS`.
    """
    _number("rate", rate, "0 Hz", 0.0)
    _whole("delay", delay, 0, " of samples")
    check_measurement(measurement)


def check_jitter(jitter: float) -> None:
    """Refuse a timing jitter that is not a fraction of the period in [0, 1) (as
    ``[timing] jitter``).

    Parameters
    ----------
    jitter : float
        Each period uniform in ``(1 +- jitter)`` times the nominal one.
    """
    if isinstance(jitter, bool) or not isinstance(jitter, (int, float)) \
            or not 0 <= jitter < 1:
        raise MarginError(f"`jitter` must be a fraction of the period in [0, 1), got "
                          f"{jitter!r}")


def check_measurement(measurement: str) -> None:
    """Refuse a measurement that is not one of :data:`dcl_sym.core.checks.MEASUREMENTS`.

    Parameters
    ----------
    measurement : str
        What a lag delays.
    """
    if measurement not in MEASUREMENTS:
        raise MarginError(f"`measurement` must be one of {', '.join(MEASUREMENTS)}, got "
                          f"{measurement!r}")


def measurement_lags(delay: int, measurement: str) -> tuple[int, int]:
    """(lags of nu, lags of q) for a lag of ``delay`` samples on ``measurement``."""
    return (0 if measurement == "q" else delay, 0 if measurement == "nu" else delay)


@dataclass(frozen=True)
class Nominal:
    """The nominal trajectory of one controller: times [s], states X, the parameter
    vector, the frozen points [s]."""

    times: np.ndarray
    X: np.ndarray
    p: np.ndarray
    points: np.ndarray

    def at(self, t: float) -> np.ndarray:
        """X at time t [s] (linear interpolation on the integration grid; before t = 0,
        a lagged sample of an early frozen point, the initial state)."""
        return np.array([np.interp(t, self.times, column) for column in self.X.T])


@cache
def nominal_run(controller: Controller, options: MarginOptions) -> Nominal:
    """The nominal trajectory of ``controller`` under ``options`` and its frozen points
    (computed once per controller and options).

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    options : MarginOptions
        Reference, robot, gains and the frozen points.

    Returns
    -------
    Nominal
        The continuous run on an RK4 grid of at most 1 ms (finer for a faster loop), or
        the sampled run at :attr:`MarginOptions.nominal_rate`, each sample.
    """
    p = controller.param_vector(options.robot, options.gains)
    lag = options.actuator_lag
    end = options.settle + options.span
    if options.nominal_rate:
        times, X = sampled_trajectory(controller, options.reference, p, end,
                                      options.nominal_rate, options.nominal_delay,
                                      options.substeps, lag, options.torque_limit,
                                      options.plant_inputs() or None)
    else:
        X0 = np.zeros(loop_state_layout(controller, lag).width)
        A = closed_loop_jacobian(controller, options.reference, 0.0, X0, p, lag)
        fastest = float(np.max(np.abs(np.linalg.eigvals(A))))
        step = min(1e-3, 1.0 / max(fastest, 1.0))  # RK4 well inside its stability region
        times, X = nominal_trajectory(controller, options.reference, p, end, step, lag)
    points = options.settle + options.span * np.arange(options.points) / options.points
    return Nominal(times, X, p, points)


def loop_jacobians(controller: Controller, reference: str, t: float, X: np.ndarray,
                   p: np.ndarray, lag: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dX_dot/dX, dX_dot/dq_e_m, dX_dot/dnu_m at X, the measurements true, with an
    actuator ``lag`` [s] (0: none)."""
    jacobians = loop_model(controller, reference, lag).jacobians
    layout = loop_state_layout(controller, lag)
    return tuple(np.array(m) for m in jacobians(t, X, X[layout["q_e"]], X[layout["nu"]], p))


def closed_loop_jacobian(controller: Controller, reference: str, t: float, X: np.ndarray,
                         p: np.ndarray, lag: float = 0.0) -> np.ndarray:
    """The Jacobian of the continuous closed loop (measurements true) at X, time t, with
    an actuator ``lag`` [s] (0: none)."""
    A, B_q, B_nu = loop_jacobians(controller, reference, t, X, p, lag)
    return A + B_q @ selection(len(X), 0, 3) + B_nu @ selection(len(X), 3, 5)


def largest_real_part(A: np.ndarray) -> float:
    """The largest real part of an eigenvalue of A [1/s]; inf when A is not finite (the
    nominal run diverged there: the continuous loop is unstable)."""
    return float(np.max(np.linalg.eigvals(A).real)) if np.all(np.isfinite(A)) else math.inf


def selection(n: int, start: int, stop: int) -> np.ndarray:
    """The matrix selecting entries [start, stop) of a vector of n."""
    return np.eye(n)[start:stop]
