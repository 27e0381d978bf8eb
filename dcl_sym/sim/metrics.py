"""Metrics of one closed-loop run (definitions in docs/guide/simulation.md, "Metrics").

- ``settling_time`` [s]: the first time after which |x_e|, |y_e| [m] and |theta_e| [rad]
  all stay within ``band`` (default 0.01) until the end, interpolated linearly between
  the samples around the last exit; NaN if the run never settles.  theta_e is taken on
  the branch the run converges to (:func:`heading_branch`): the laws are periodic in
  theta_e (the controller's ``heading_period``, 4 pi for the paper's half-angle laws),
  so a run that ends at theta_e = 4 pi has tracked the heading as well as one that ends
  at 0.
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

:func:`limit_fraction` gives the share of the run a motor spends at its torque limit
(``dcl-sym tune``'s requirement).

:func:`errors_after` gives the RMS and peak errors after a fixed time instead of after
settling (``dcl-sym compare``: after the transient, for runs that never settle).

They are computed from the solution (every accepted step of the integrator), never
from the record (:mod:`dcl_sym.sim.simulator`), in C (``dcl_sym/codegen/csrc/dcl_metrics.c``:
one pass over the samples each, the sums in NumPy's pairwise order, without the GIL);
these functions check and pass the arrays.  The simulator gives its own library, which
holds that C; called alone they compile it once into ``build/cache``.
"""

from __future__ import annotations

import ctypes
import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..codegen.build import METRICS_SOURCES, compile_sources, load_library

__all__ = ["METRIC_UNITS", "SLIP_THRESHOLD", "compute_metrics", "slip_metrics", "settling_time",
           "observer_steps", "chattering_index", "control_effort", "errors_after",
           "heading_branch", "limit_fraction", "held_fraction"]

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
#: The fields of an ``observer`` entry, in the order ``dcl_observer_steps`` writes them.
_OBSERVER_FIELDS = ("t", "wheel", "height", "convergence_time", "overshoot", "error_0_5s")
_D, _P, _L = ctypes.c_double, ctypes.c_void_p, ctypes.c_long


@lru_cache(maxsize=8)
def _library(path: str | None = None) -> ctypes.CDLL:
    """The metrics' C: of the library at ``path`` (a simulation library holds it), or
    compiled alone into ``build/cache``."""
    lib = load_library(path or compile_sources("dcl_metrics", METRICS_SOURCES))
    for name in ("dcl_settling_time", "dcl_rms", "dcl_chattering", "dcl_control_effort"):
        getattr(lib, name).restype = _D
    lib.dcl_metrics.restype = None
    lib.dcl_observer_steps.restype = _L
    return lib


def _rows(*arrays: np.ndarray) -> list[np.ndarray]:
    """Contiguous float64 copies (or the arrays themselves) for the C."""
    return [np.ascontiguousarray(a, dtype=float) for a in arrays]


def _value(x: float) -> float:
    """x as a Python float, NaN as :data:`math.nan` itself (so that equal metrics
    compare equal, NaN included)."""
    return math.nan if math.isnan(x) else float(x)


def _p(a: np.ndarray) -> ctypes.c_void_p:
    """The address of ``a``, which the caller keeps alive during the call."""
    return _P(a.ctypes.data)


def settling_time(t: np.ndarray, q_e: np.ndarray, band: float = 0.01) -> float:
    """First time after which every |q_e| component stays within ``band`` (interpolated
    linearly between the samples around the last exit; NaN if it never settles)."""
    t, q_e = _rows(t, q_e)
    scratch = np.empty(len(t))
    return _value(_library().dcl_settling_time(_L(len(t)), _p(t), _p(q_e), _D(band),
                                               _p(scratch)))


def observer_steps(t: np.ndarray, tau_d: np.ndarray, tau_hat: np.ndarray,
                   library: str | Path | None = None) -> list[dict]:
    """Convergence time, overshoot and residual error of the estimate after each step."""
    t, tau_d, tau_hat = _rows(t, tau_d, tau_hat)
    lib, cap, scratch = _library(None if library is None else str(library)), 16, np.empty(len(t))
    while True:
        out = np.empty((cap, len(_OBSERVER_FIELDS)))
        count = lib.dcl_observer_steps(_L(len(t)), _p(t), _p(tau_d), _p(tau_hat), _L(cap),
                                       _p(out), _p(scratch))
        if count <= cap:
            break
        cap = count
    steps = [dict(zip(_OBSERVER_FIELDS, map(_value, row), strict=True)) for row in out[:count]]
    for step in steps:
        step["wheel"] = "left" if step["wheel"] == 0 else "right"
    return steps


def chattering_index(t: np.ndarray, tau: np.ndarray) -> float:
    """Total variation of tau (both wheels) per second of the run [N m/s]."""
    t, tau = _rows(t, tau)
    return float(_library().dcl_chattering(_L(len(t)), _p(t), _p(tau)))


def control_effort(t: np.ndarray, tau: np.ndarray) -> float:
    """The control effort, the integral of |tau|^2 dt [N^2 m^2 s] (trapezoidal).

    Parameters
    ----------
    t : (N,) floats
        Sample times [s], increasing.
    tau : (N, 2) floats
        Wheel torques [N m].
    """
    t, tau = _rows(t, tau)
    return float(_library().dcl_control_effort(_L(len(t)), _p(t), _p(tau)))


def _rms(t: np.ndarray, x: np.ndarray) -> float:
    """Time-weighted (trapezoidal) RMS of x over t: the samples of an adaptive solution
    are dense where the solution is fast, so a plain mean would weight those times."""
    t, x = _rows(t, x)
    return _value(_library().dcl_rms(_L(len(t)), _p(t), _p(x)))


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


def limit_fraction(t: np.ndarray, tau: np.ndarray, tau_max) -> float:
    """The share of the run [0, 1] during which a wheel's torque is at its limit.

    Each interval [t_k, t_k+1) counts when |tau_l| or |tau_r| at t_k is at least its
    limit (to a relative 1e-9): for a held torque, whose rows repeat each sample's value,
    this is the share of the samples at the limit.

    Parameters
    ----------
    t : (N,) floats
        Sample times [s], increasing, N >= 2.
    tau : (N, 2) floats
        The torques the wheels get [N m].
    tau_max : (2,) floats
        The actuators' limits [N m] (inf: none, never at it).

    Returns
    -------
    float
        The fraction of t[-1] - t[0] at the limit.
    """
    t, tau = np.asarray(t, dtype=float), np.asarray(tau, dtype=float)
    at_limit = (np.abs(tau) >= (1 - 1e-9) * np.asarray(tau_max, dtype=float)).any(axis=1)
    span = t[-1] - t[0]
    return float(np.sum(np.diff(t) * at_limit[:-1]) / span) if span > 0 else 0.0


def held_fraction(xc: np.ndarray, protected) -> float:
    """The share [0, 1] of the controller's samples at which the anti-windup rule held its
    integrators: the command beyond a motor's limit (:mod:`dcl_sym.controllers.anti_windup`).

    Behind a motor lag the torque the wheels get reaches the limit only when the command
    stays there for several lag constants, so :func:`limit_fraction` of it misses a
    command that saturates sample by sample; the integrators held say it.  A sample is a
    row at which an entry of the state that is not protected changes (those always
    advance); it is held when the protected entries do not change there.

    Parameters
    ----------
    xc : (N, n) floats
        The controller's state, held per sample (the run's record).
    protected : (n,) bools
        Its integrators (:attr:`dcl_sym.controllers.Controller.integrators`).

    Returns
    -------
    float
        The share of the samples held; 0 without integrators, nan when every entry is
        protected (the samples cannot be told).
    """
    xc, protected = np.asarray(xc, dtype=float), np.asarray(protected, dtype=bool)
    if not protected.any():
        return 0.0
    if protected.all():
        return math.nan
    change = np.diff(xc, axis=0) != 0
    sample = change[:, ~protected].any(axis=1)
    held = sample & ~change[:, protected].any(axis=1)
    return float(held.sum() / sample.sum()) if sample.any() else 0.0


def slip_metrics(t: np.ndarray, slip: np.ndarray) -> dict:
    """peak_wheel_slip, peak_side_slip [m/s] and slip_time [s] of ``slip`` (N, 3):
    [left wheel, right wheel, sideways] [m/s] at times t (N,)."""
    slipping = (np.abs(slip) > SLIP_THRESHOLD).any(axis=1).astype(float)
    return {"peak_wheel_slip": float(np.max(np.abs(slip[:, 0:2]))),
            "peak_side_slip": float(np.max(np.abs(slip[:, 2]))),
            "slip_time": float(np.sum(np.diff(t) * slipping[:-1]))}


def heading_branch(q_e: np.ndarray, period: float) -> np.ndarray:
    """``q_e`` with theta_e shifted by the multiple of ``period`` nearest its final
    value: the error on the branch the run converges to (one shift for the whole run,
    so theta_e stays continuous).

    Parameters
    ----------
    q_e : (N, 3) floats
        Posture error [x_e m, y_e m, theta_e rad].
    period : float
        The controller's period in theta_e [rad] (``Controller.heading_period``).

    Returns
    -------
    numpy.ndarray, (N, 3)
        A copy, theta_e - k * period with k = round(theta_e(t_end) / period).
    """
    out = np.array(q_e, dtype=float)
    if len(out) and math.isfinite(out[-1, 2]):
        out[:, 2] -= period * round(out[-1, 2] / period)
    return out


def compute_metrics(result, band: float = 0.01, dense=None,
                    library: str | Path | None = None) -> dict:
    """Every metric of a :class:`dcl_sym.sim.results.SimulationResult` (see module doc;
    theta_e on the branch of :func:`heading_branch`, by the period of its scenario's
    controller; as given for a result without a scenario).

    ``dense``: optional (t, tau_d, tau_hat) on a finer grid than the result's (the
    integrator's dense output of the state inside each step), for the observer metrics;
    ``library``: a compiled library that holds the metrics' C (a simulation library).
    """
    lib = _library(None if library is None else str(library))
    scenario = getattr(result, "scenario", None)
    q_e = result.q_e if scenario is None else heading_branch(
        result.q_e, scenario.descriptor.heading_period)
    t, q_e, tau = _rows(result.t, q_e, result.tau)
    out, scratch = np.empty(8), np.empty(3 * len(t))
    lib.dcl_metrics(_L(len(t)), _p(t), _p(q_e), _p(tau), _D(band), _p(out), _p(scratch))
    slip = getattr(result, "outputs", {}).get("slip")
    names = ("settling_time", "rms_position_error", "peak_position_error", "rms_heading_error",
             "peak_heading_error", "peak_torque", "chattering", "control_effort")
    values = dict(zip(names, map(_value, out), strict=True))
    return {
        **({} if slip is None else slip_metrics(result.t, slip)),
        "settling_band": band,
        **values,
        "observer": [] if result.tau_hat is None else observer_steps(
            *(dense or (result.t, result.tau_d, result.tau_hat)), library=library),
    }
