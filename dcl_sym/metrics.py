"""Metrics of one closed-loop run (definitions in the README, "Metrics").

- ``settling_time`` [s]: the first time after which |x_e|, |y_e| [m] and |theta_e| [rad]
  all stay within ``band`` (default 0.01) until the end; NaN if the run never settles.
- ``rms_position_error``, ``peak_position_error`` [m]: RMS and peak of
  sqrt(x_e^2 + y_e^2) after settling; ``rms_heading_error``, ``peak_heading_error``
  [rad]: the same for |theta_e|.
- ``peak_torque`` [N m]: max |tau_l|, |tau_r| over the run.
- ``observer``: for each disturbance step (a switch of tau_dl or tau_dr), the estimate's
  ``convergence_time`` [s] (until |tau_hat - tau_d| stays within 5 % of the step height
  before the next disturbance switch of either wheel; NaN if it does not), ``overshoot``
  [%] (largest excursion of tau_hat beyond the new value, in % of the step height) and
  ``error_0_5s`` [N m] (|tau_hat - tau_d| 0.5 s after the step).
- ``chattering`` [N m]: mean of |tau_{k+1} - 2 tau_k + tau_{k-1}| (both wheels) over the
  recorded samples, leaving out samples next to a disturbance switch: near zero for a
  smooth torque, of the order of the switching amplitude for a chattering one.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["compute_metrics", "settling_time", "observer_steps", "chattering_index"]


def settling_time(t: np.ndarray, q_e: np.ndarray, band: float = 0.01) -> float:
    """First time after which every |q_e| component stays within ``band``."""
    outside = np.flatnonzero((np.abs(q_e) > band).any(axis=1))
    if len(outside) == 0:
        return float(t[0])
    last = outside[-1]
    return math.nan if last == len(t) - 1 else float(t[last + 1])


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
        outside = np.flatnonzero(np.abs(error) > 0.05 * abs(height))
        if len(outside) == 0:
            convergence = 0.0
        elif outside[-1] == len(error) - 1:
            convergence = math.nan
        else:
            convergence = float(t[k + outside[-1] + 1] - t[k])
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


def chattering_index(t: np.ndarray, tau: np.ndarray, tau_d: np.ndarray) -> float:
    """Mean |second difference| of tau over samples away from disturbance switches."""
    if len(t) < 3:
        return 0.0
    second = np.abs(tau[2:] - 2 * tau[1:-1] + tau[:-2]).sum(axis=1)
    near = np.zeros(len(t), dtype=bool)
    for k, _ in _switches(t, tau_d):
        near[max(k - 2, 0):k + 2] = True
    keep = ~near[1:-1]
    return float(second[keep].mean()) if keep.any() else 0.0


def compute_metrics(result, band: float = 0.01) -> dict:
    """Every metric of a :class:`dcl_sym.simulate.SimulationResult` (see module doc)."""
    t, q_e = result.t, result.q_e
    ts = settling_time(t, q_e, band)
    after = t >= ts if not math.isnan(ts) else np.zeros(len(t), dtype=bool)
    position = np.hypot(q_e[:, 0], q_e[:, 1])
    heading = np.abs(q_e[:, 2])

    def rms(x):
        return float(np.sqrt(np.mean(x[after] ** 2))) if after.any() else math.nan

    def peak(x):
        return float(np.max(x[after])) if after.any() else math.nan

    return {
        "settling_band": band,
        "settling_time": ts,
        "rms_position_error": rms(position),
        "peak_position_error": peak(position),
        "rms_heading_error": rms(heading),
        "peak_heading_error": peak(heading),
        "peak_torque": float(np.max(np.abs(result.tau))),
        "chattering": chattering_index(t, result.tau, result.tau_d),
        "observer": observer_steps(t, result.tau_d, result.tau_hat),
    }
