"""Metrics of one closed-loop run (definitions in docs/guide/simulation.md, "Metrics").

- ``settling_time`` [s]: the first time after which |x_e|, |y_e| [m] and |theta_e| [rad]
  all stay within ``band`` (default 0.01) until the end, interpolated linearly between
  the samples around the last exit; NaN if the run never settles.
- ``rms_position_error``, ``peak_position_error`` [m]: RMS (time-weighted) and peak of
  sqrt(x_e^2 + y_e^2) after settling; ``rms_heading_error``, ``peak_heading_error``
  [rad]: the same for |theta_e|.
- ``peak_torque`` [N m]: max |tau_l|, |tau_r| over the run.
- ``observer`` (for a controller with a disturbance estimate; empty otherwise): for
  each disturbance step (a switch of tau_dl or tau_dr), the estimate's
  ``convergence_time`` [s] (until |tau_hat - tau_d| stays within 5 % of the step height
  before the next disturbance switch of either wheel, interpolated in the same way; NaN
  if it does not), ``overshoot``
  [%] (largest excursion of tau_hat beyond the new value, in % of the step height) and
  ``error_0_5s`` [N m] (|tau_hat - tau_d| 0.5 s after the step).
- ``chattering`` [N m/s]: the total variation of the torque per second,
  sum_k (|tau_l(t_{k+1}) - tau_l(t_k)| + |tau_r(t_{k+1}) - tau_r(t_k)|) / T.  For a
  continuous torque it converges to the integral of |tau_dot| as the samples refine (so
  it does not depend on the sampling once the samples resolve the torque); a held
  (sampled) torque adds its jumps.  A chattering torque has a total variation many
  times that of a smooth one of the same size.
- ``peak_wheel_slip``, ``peak_side_slip`` [m/s], ``slip_time`` [s] (a run on MuJoCo,
  whose output ``slip`` holds each wheel's rim speed less its hub's ground speed and the
  axle's sideways speed): the largest |slip| of a wheel, the largest sideways speed, and
  the time during which a wheel or the axle slips by more than :data:`SLIP_THRESHOLD`.
- ``control_effort`` [N^2 m^2 s]: the integral of |tau|^2 = tau_l^2 + tau_r^2 over the
  run (trapezoidal over the solution's samples; for a held torque the trapezoid across a
  sample instant mixes the old and the new value over one integrator step).

:func:`errors_after` gives the RMS and peak errors after a fixed time instead of after
settling (``dcl-sym compare``: after the transient, for runs that never settle).

They are computed from the solution (every accepted step of the integrator), never
from the record (:mod:`dcl_sym.simulate`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["METRIC_UNITS", "SLIP_THRESHOLD", "compute_metrics", "slip_metrics", "settling_time",
           "observer_steps", "chattering_index", "control_effort", "errors_after"]

#: The unit of every metric (and of the fields of each ``observer`` entry).
METRIC_UNITS = {
    "settling_band": "m, rad", "settling_time": "s", "rms_position_error": "m",
    "peak_position_error": "m", "rms_heading_error": "rad", "peak_heading_error": "rad",
    "peak_torque": "N m", "chattering": "N m/s", "control_effort": "N^2 m^2 s", "observer.t": "s",
    "observer.height": "N m", "observer.convergence_time": "s", "observer.overshoot": "%",
    "observer.error_0_5s": "N m", "peak_wheel_slip": "m/s", "peak_side_slip": "m/s",
    "slip_time": "s",
}
#: A wheel slips when its rim and its hub's ground speed differ by more than this [m/s].
SLIP_THRESHOLD = 0.01


def _last_exit(t: np.ndarray, excess: np.ndarray) -> float:
    """The time after which ``excess`` (> 0 outside a band) stays <= 0 until the end,
    interpolated linearly between the samples around the last exit; the first time if
    it never leaves, NaN if it is still outside at the end."""
    outside = np.flatnonzero(excess > 0)
    if len(outside) == 0:
        return float(t[0])
    k = outside[-1]
    if k == len(t) - 1:
        return math.nan
    fraction = excess[k] / (excess[k] - excess[k + 1])
    return float(t[k] + fraction * (t[k + 1] - t[k]))


def settling_time(t: np.ndarray, q_e: np.ndarray, band: float = 0.01) -> float:
    """First time after which every |q_e| component stays within ``band``."""
    return _last_exit(t, np.abs(q_e).max(axis=1) - band)


def _switches(t: np.ndarray, tau_d: np.ndarray) -> list[tuple[int, int]]:
    """(sample index, wheel) of every change of tau_d."""
    changes = np.flatnonzero(np.abs(np.diff(tau_d, axis=0)).max(axis=1) > 0) + 1
    return [(int(k), w) for k in changes for w in (0, 1) if tau_d[k, w] != tau_d[k - 1, w]]


def observer_steps(t: np.ndarray, tau_d: np.ndarray, tau_hat: np.ndarray) -> list[dict]:
    """Convergence time, overshoot and residual error of the estimate after each step."""
    events = _switches(t, tau_d)
    out = []
    for k, wheel in events:
        later = [j for j, _ in events if j > k]
        end = later[0] if later else len(t)
        height = tau_d[k, wheel] - tau_d[k - 1, wheel]
        error = tau_hat[k:end, wheel] - tau_d[k:end, wheel]
        convergence = _last_exit(t[k:end], np.abs(error) - 0.05 * abs(height)) - t[k]
        beyond = np.max(np.sign(height) * error)
        at = np.searchsorted(t, t[k] + 0.5)
        out.append({
            "t": float(t[k]),
            "wheel": "left" if wheel == 0 else "right",
            "height": float(height),
            "convergence_time": convergence,
            "overshoot": float(max(beyond, 0.0) / abs(height) * 100),
            "error_0_5s": float(abs(tau_hat[at, wheel] - tau_d[at, wheel]))
            if at < end else math.nan,
        })
    return out


def chattering_index(t: np.ndarray, tau: np.ndarray) -> float:
    """Total variation of tau (both wheels) per second of the run [N m/s]."""
    if len(t) < 2 or t[-1] <= t[0]:
        return 0.0
    return float(np.abs(np.diff(tau, axis=0)).sum() / (t[-1] - t[0]))


def control_effort(t: np.ndarray, tau: np.ndarray) -> float:
    """The control effort, the integral of |tau|^2 dt [N^2 m^2 s] (trapezoidal).

    Parameters
    ----------
    t : (N,) floats
        Sample times [s], increasing.
    tau : (N, 2) floats
        Wheel torques [N m].
    """
    if len(t) < 2:
        return 0.0
    power = np.sum(np.asarray(tau, dtype=float) ** 2, axis=1)
    return float(np.sum((power[1:] + power[:-1]) / 2 * np.diff(t)))


def _rms(t: np.ndarray, x: np.ndarray) -> float:
    """Time-weighted (trapezoidal) RMS of x over t: the samples of an adaptive solution
    are dense where the solution is fast, so a plain mean would weight those times."""
    if len(t) == 0:
        return math.nan
    xx = x ** 2
    if t[-1] <= t[0]:
        return float(np.sqrt(xx[0]))
    return float(np.sqrt(np.sum((xx[1:] + xx[:-1]) / 2 * np.diff(t)) / (t[-1] - t[0])))


def errors_after(t: np.ndarray, q_e: np.ndarray, start: float) -> dict:
    """RMS (time-weighted) and peak of the position error sqrt(x_e^2 + y_e^2) [m] and of
    |theta_e| [rad] on [start, t_end], q_e interpolated linearly at ``start``.

    Parameters
    ----------
    t : (N,) floats
        Sample times [s], increasing.
    q_e : (N, 3) floats
        Posture error [x_e m, y_e m, theta_e rad].
    start : float
        Start of the window [s]; NaN everywhere if it is not before t_end.

    Returns
    -------
    dict
        ``rms_position_error``, ``peak_position_error`` [m], ``rms_heading_error``,
        ``peak_heading_error`` [rad].
    """
    keys = ("rms_position_error", "peak_position_error", "rms_heading_error",
            "peak_heading_error")
    if len(t) == 0 or not start < t[-1]:
        return dict.fromkeys(keys, math.nan)
    inside = t > start
    q0 = np.array([np.interp(start, t, q_e[:, k]) for k in range(3)])
    tw = np.concatenate([[max(start, t[0])], t[inside]])
    qw = np.vstack([q0, q_e[inside]])
    position, heading = np.hypot(qw[:, 0], qw[:, 1]), np.abs(qw[:, 2])
    return dict(zip(keys, (_rms(tw, position), float(position.max()), _rms(tw, heading),
                           float(heading.max())), strict=True))


def slip_metrics(t: np.ndarray, slip: np.ndarray) -> dict:
    """peak_wheel_slip, peak_side_slip [m/s] and slip_time [s] of ``slip`` (N, 3):
    [left wheel, right wheel, sideways] [m/s] at times t (N,)."""
    slipping = (np.abs(slip) > SLIP_THRESHOLD).any(axis=1).astype(float)
    return {"peak_wheel_slip": float(np.max(np.abs(slip[:, 0:2]))),
            "peak_side_slip": float(np.max(np.abs(slip[:, 2]))),
            "slip_time": float(np.sum(np.diff(t) * slipping[:-1]))}


def compute_metrics(result, band: float = 0.01, dense=None) -> dict:
    """Every metric of a :class:`dcl_sym.sim.results.SimulationResult` (see module doc).

    ``dense``: optional (t, tau_d, tau_hat) on a finer grid than the result's (the
    integrator's dense output of the state inside each step), for the observer metrics.
    """
    t, q_e = result.t, result.q_e
    ts = settling_time(t, q_e, band)
    after = t >= ts if not math.isnan(ts) else np.zeros(len(t), dtype=bool)
    position = np.hypot(q_e[:, 0], q_e[:, 1])
    heading = np.abs(q_e[:, 2])

    def rms(x):
        return _rms(t[after], x[after])

    def peak(x):
        return float(np.max(x[after])) if after.any() else math.nan

    slip = getattr(result, "outputs", {}).get("slip")
    return {
        **({} if slip is None else slip_metrics(t, slip)),
        "settling_band": band,
        "settling_time": ts,
        "rms_position_error": rms(position),
        "peak_position_error": peak(position),
        "rms_heading_error": rms(heading),
        "peak_heading_error": peak(heading),
        "peak_torque": float(np.max(np.abs(result.tau))),
        "chattering": chattering_index(t, result.tau),
        "control_effort": control_effort(t, result.tau),
        "observer": [] if result.tau_hat is None else observer_steps(
            *(dense or (t, result.tau_d, result.tau_hat))),
    }
