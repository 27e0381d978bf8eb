"""Plausibility limits of the firmware step: the largest measurement, reference sample,
change of heading error per sample and controller state it accepts (beyond them a sample
is ``IMPLAUSIBLE_INPUT``, a state ``STATE_OUT_OF_RANGE``: zero torque, the state
unchanged), derived from the robot and the scenario (:func:`plausibility_limits`).

The derivation (the firmware README states it too), with M = :data:`MARGIN` and
t_c = :data:`CHARACTERISTIC_TIME`, the peaks taken over :data:`REFERENCE_WINDOW` of the
reference (and the initial state, when given):

- position box L = M max(1 m, peak |x_r|, |y_r|, |x_0|, |y_0|) for |x|, |y|, |x_r|, |y_r|;
- speed V = M max(1 m/s, peak |v_r|, |v_0|) for |v| and |v_r|;
- turn rate W = max(M peak |omega_r|, M |omega_0|, V / R): at least the robot turning on
  the spot with each wheel rim at V (R the half track), for |omega| and |omega_r|;
- rates of the reference: M max(peak, floor) with the floors V / t_c (v_r_dot), W / t_c
  (omega_r_dot), V / t_c^2 (v_r_ddot), W / t_c^2 (omega_r_ddot): a reference of constant
  speed still has a nonzero limit;
- headings: |theta|, |theta_r| <= HEADING_MAX;
- change of theta_r - theta between samples: min(2 W dt_max, pi/2) (both headings turning
  at W the other way, over the longest sample accepted);
- controller state, by its unit: m: L; rad: L / min(r, R) (the wheel or body angle that
  covers L); m/s: V; rad/s: W; N m: M (r / 2) (m V + I W / R) / t_c (the torque per wheel
  that stops the robot from V and W within t_c, M times over).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from ...controllers import Controller
from ...core.params import RobotParams
from ...core.reference import REFERENCES, reference_signals
from ...errors import ParameterError

__all__ = ["CHARACTERISTIC_TIME", "MARGIN", "REFERENCE_WINDOW", "Plausibility",
           "plausibility_limits", "reference_peaks"]

#: How far beyond the scenario's peaks a sample is still plausible (a factor): the
#: paper's own run, started 90 degrees off, reaches 8.8 times the reference's peak speed
#: (9.8 m/s) and 23 times its peak turn rate (66 rad/s) in its transient; 100 leaves a
#: factor of 6.8 over that, and still refuses an encoder glitch of 1e4 m/s.
MARGIN = 100.0
#: The time [s] over which a rate of the reference may change by its whole range.
CHARACTERISTIC_TIME = 1.0
#: The reference is sampled on [0, REFERENCE_WINDOW[0]] s at REFERENCE_WINDOW[1] points
#: (several laps of each shipped reference).
REFERENCE_WINDOW = (60.0, 6001)
#: Largest accepted change of theta_r - theta between samples [rad] (below pi: the
#: principal value of the change must be the change).
_JUMP_CAP = math.pi / 2
#: Plausibility entries, by unit of a controller state: a function of (L, V, W, robot).
_STATE_SCALE = {
    "m": lambda L, V, W, rb: L,
    "rad": lambda L, V, W, rb: L / min(rb.r, rb.R),
    "m/s": lambda L, V, W, rb: V,
    "rad/s": lambda L, V, W, rb: W,
    "N m": lambda L, V, W, rb: MARGIN * rb.r / 2 * (rb.m * V + rb.I * W / rb.R)
    / CHARACTERISTIC_TIME,
    # a relative error (a wheel's radius estimate): a wheel half again or half as large
    # as the model's is no estimate of it
    "1": lambda L, V, W, rb: 0.5,
}


@dataclass(frozen=True)
class Plausibility:
    """The plausibility limits of one controller's firmware step (all > 0).

    Parameters
    ----------
    q_max : (3,) floats
        |x|, |y| [m], |theta| [rad].
    nu_max : (2,) floats
        |v| [m/s], |omega| [rad/s].
    ref_max : (9,) floats
        Per entry of the reference sample (layout of
        :data:`dcl_sym.controllers.closed_loop.REF_NAMES`).
    jump_max : float
        Largest change of theta_r - theta between samples [rad], below pi.
    xc_max : floats
        Per entry of the controller state (empty for a static law).
    """

    q_max: tuple[float, ...]
    nu_max: tuple[float, ...]
    ref_max: tuple[float, ...]
    jump_max: float
    xc_max: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in ("q_max", "nu_max", "ref_max", "xc_max"):
            values = getattr(self, name)
            for i, value in enumerate(values):
                if not (math.isfinite(value) and value > 0):
                    raise ParameterError(f"`{name}[{i}]` must be > 0 and finite, got {value}")
        if not 0 < self.jump_max < math.pi:
            raise ParameterError(f"`jump_max` must be in (0, pi) rad, got {self.jump_max}")


@cache
def reference_peaks(reference: str) -> dict[str, float]:
    """The peaks of |signal| of a shipped reference over :data:`REFERENCE_WINDOW`, by
    signal name (x_r, y_r, v_r, omega_r, v_r_dot, omega_r_dot, v_r_ddot,
    omega_r_ddot)."""
    if reference not in REFERENCES:
        raise ParameterError(f"`reference` must be one of {', '.join(REFERENCES)}, got "
                             f"{reference!r}")
    t, signals = reference_signals(REFERENCES[reference])
    window, count = REFERENCE_WINDOW
    values = np.array(ca.Function("signals", [t], [signals]).map(count)(
        np.linspace(0.0, window, count)).full())
    names = ("x_r", "y_r", "v_r", "omega_r", "v_r_dot", "omega_r_dot", "v_r_ddot",
             "omega_r_ddot")
    return {n: float(np.max(np.abs(values[i]))) for i, n in enumerate(names)}


def plausibility_limits(controller: Controller, robot: RobotParams | None = None,
                        reference: str = "figure_eight", dt_max: float = 0.05,
                        initial: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
                        heading_max: float = 1.0e5) -> Plausibility:
    """The plausibility limits of ``controller``'s firmware step for a robot (default:
    the paper's), a shipped reference, the largest sample time ``dt_max`` [s] and the
    initial state ``initial`` = (x_0, y_0, v_0, omega_0); see the module doc."""
    rb = robot or RobotParams()
    peaks = reference_peaks(reference)
    x0, y0, v0, omega0 = (abs(float(v)) for v in initial)
    L = MARGIN * max(1.0, peaks["x_r"], peaks["y_r"], x0, y0)
    V = MARGIN * max(1.0, peaks["v_r"], v0)
    W = max(MARGIN * peaks["omega_r"], MARGIN * omega0, V / rb.R)
    tc = CHARACTERISTIC_TIME
    rates = (MARGIN * max(peaks["v_r_dot"], V / tc), MARGIN * max(peaks["omega_r_dot"], W / tc),
             MARGIN * max(peaks["v_r_ddot"], V / tc ** 2),
             MARGIN * max(peaks["omega_r_ddot"], W / tc ** 2))
    units = dict(controller.state)
    return Plausibility(
        q_max=(L, L, heading_max), nu_max=(V, W),
        ref_max=(L, L, heading_max, V, W, *rates),
        jump_max=min(2 * W * dt_max, _JUMP_CAP),
        xc_max=tuple(_STATE_SCALE[units[n]](L, V, W, rb) for n in controller.state_names))
