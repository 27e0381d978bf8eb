"""Delay margins of every controller's continuous loop, frozen along the nominal
trajectory (:mod:`dcl_sym.verify.operating_point`).

The delay margin on a measurement is the smallest delay tau of it at which a root of the
frozen, linearized loop with that delay, det(s I - A0 - G R(tau) C e^(-s tau)) = 0,
reaches the imaginary axis (A0: the loop with the delayed channel open; G, C: that
channel's input and output; R: the measurement's transform, below).  With
L(jw) = C (jw I - A0)^-1 G R the roots on the axis are the eigenvalues lambda of L(jw)
on the unit circle, with tau = arg(lambda) / w: the count of eigenvalues outside the
circle is swept over a log grid of w and each change refined by bisection.  R is the
identity for the velocity (a body quantity) and, for the posture, the Jacobian of the
relative transform from the reference of t - tau to that of t (a fixed-point iteration
on tau).  The margin is the smallest over the frozen points; the limit of the sampled
analysis as the rate grows agrees with it (tested).
"""

from __future__ import annotations

import math

import numpy as np

from ..controllers import Controller
from .loop_models import loop_model
from .operating_point import (
    MarginOptions,
    Nominal,
    check_measurement,
    largest_real_part,
    loop_jacobians,
    nominal_run,
    selection,
)

__all__ = ["delay_margin"]

#: The frequency grid of :func:`delay_margin`: points, lowest frequency [rad/s], the
#: highest as a multiple of the loop's largest |eigenvalue|; bisection steps of a
#: crossing (each halves its log-frequency interval), and the relative tolerance of the
#: posture's fixed point.
_FREQUENCIES, _W_LOW, _W_HIGH = 2000, 1e-3, 100.0
_CROSSING_BISECTIONS, _FIXED_POINT_TOL = 30, 1e-7


def _crossing(A0: np.ndarray, G: np.ndarray, C: np.ndarray, R: np.ndarray
              ) -> tuple[float, float | None]:
    """(tau, w): the smallest delay putting a root of det(s I - A0 - G R C e^(-s tau))
    on the imaginary axis, at s = j w; (inf, None) when none does."""
    n = len(A0)
    top = _W_HIGH * max(1.0, float(np.max(np.abs(np.linalg.eigvals(A0 + G @ R @ C)))))

    def eigenvalues(w: np.ndarray) -> np.ndarray:
        shifted = 1j * w[:, None, None] * np.eye(n) - A0
        return np.linalg.eigvals(C @ np.linalg.solve(shifted, np.broadcast_to(
            G, (len(w), *G.shape))) @ R)

    def outside(w: float) -> int:
        return int(np.sum(np.abs(eigenvalues(np.array([w]))) > 1))

    grid = np.geomspace(_W_LOW, top, _FREQUENCIES)
    values = eigenvalues(grid)
    counts = np.sum(np.abs(values) > 1, axis=1)
    delays = np.angle(values) % (2 * math.pi) / grid[:, None]
    changes = np.nonzero(counts[1:] != counts[:-1])[0]
    # each change refined in the order of the least delay its ends suggest; one whose
    # ends suggest more than the best found (with a margin for the variation across
    # its small interval) cannot give a smaller delay
    estimates = np.minimum(delays[changes].min(axis=1), delays[changes + 1].min(axis=1))
    best: tuple[float, float | None] = (math.inf, None)
    for estimate, k in sorted(zip(estimates, changes, strict=True)):
        if estimate > 1.05 * best[0]:
            break
        low, high = grid[k], grid[k + 1]
        for _ in range(_CROSSING_BISECTIONS):
            middle = math.sqrt(low * high)
            low, high = (middle, high) if outside(middle) == counts[k] else (low, middle)
        at = eigenvalues(np.array([high]))[0]
        on_circle = at[np.argmin(np.abs(np.abs(at) - 1))]
        best = min(best, (float(np.angle(on_circle) % (2 * math.pi) / high), float(high)),
                   key=lambda found: found[0])
    return best


def _delay_at(controller: Controller, options: MarginOptions, nominal: Nominal, t: float,
              measurement: str) -> tuple[float, float | None]:
    """(tau, w) of :func:`_crossing` for the loop frozen at t, the lag on
    ``measurement``; (0, None) when the loop is unstable without the lag (or the nominal
    run diverged)."""
    X = nominal.at(t)
    A, B_q, B_nu = loop_jacobians(controller, options.reference, t, X, nominal.p,
                                  options.actuator_lag)
    channels = {"q": (B_q, selection(len(X), 0, 3)), "nu": (B_nu, selection(len(X), 3, 5))}
    lagged = [name for name in ("q", "nu") if measurement in (name, "both")]
    A0 = A + sum(B @ S for name, (B, S) in channels.items() if name not in lagged)
    G = np.hstack([channels[name][0] for name in lagged])
    C = np.vstack([channels[name][1] for name in lagged])
    if largest_real_part(A0 + G @ C) >= 0:
        return 0.0, None
    relative = loop_model(controller, options.reference, options.actuator_lag).relative

    def transform(tau: float) -> np.ndarray:
        """R(tau): the posture of t - tau against the reference of t; I for nu."""
        blocks = [np.array(relative(t - tau, t, nominal.at(t - tau)[0:3])[1])
                  if name == "q" else np.eye(2) for name in lagged]
        return _block_diagonal(blocks)

    tau, w = _crossing(A0, G, C, np.eye(len(C)))
    for _ in range(20 if "q" in lagged else 0):  # R depends on tau: a fixed point
        if not math.isfinite(tau):
            break
        new, w = _crossing(A0, G, C, transform(tau))
        converged = abs(new - tau) <= _FIXED_POINT_TOL * tau
        tau = new
        if converged:
            break
    return tau, w


def _block_diagonal(blocks: list[np.ndarray]) -> np.ndarray:
    out = np.zeros((sum(len(b) for b in blocks),) * 2)
    k = 0
    for block in blocks:
        out[k:k + len(block), k:k + len(block)] = block
        k += len(block)
    return out


def delay_margin(controller: Controller, measurement: str = "nu",
                 options: MarginOptions | None = None) -> dict:
    """The delay margin [s] of the continuous loop on ``measurement`` (see the module
    doc), the smallest over the frozen points.

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    measurement : {"nu", "q", "both"}
        What is delayed.
    options : MarginOptions, optional
        Reference and frozen points (default: the defaults).

    Returns
    -------
    dict
        ``seconds`` (None: no delay destabilizes the frozen loops; 0: unstable
        without delay), ``omega`` [rad/s] (the frequency of the crossing root) and
        ``t`` [s] (the frozen point).
    """
    check_measurement(measurement)
    options = options or MarginOptions()
    nominal = nominal_run(controller, options)
    tau, w, t = min(((*_delay_at(controller, options, nominal, t, measurement), float(t))
                     for t in nominal.points), key=lambda found: found[0])
    return {"seconds": tau if math.isfinite(tau) else None, "omega": w, "t": t}
