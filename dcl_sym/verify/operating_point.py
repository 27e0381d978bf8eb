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
from ..core.checks import MEASUREMENTS
from ..core.params import RobotParams
from ..core.reference import REFERENCES
from ..errors import MarginError
from .loop_models import loop_model, loop_state_layout, nominal_trajectory, sampled_trajectory

__all__ = ["MarginOptions", "Nominal", "check_jitter", "check_measurement", "check_request",
           "closed_loop_jacobian",
           "largest_real_part", "loop_jacobians", "measurement_lags", "nominal_run", "selection"]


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
                                      options.substeps, lag, options.torque_limit)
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
