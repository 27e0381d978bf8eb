"""Rigorous margins: the frozen Jacobians of :mod:`dcl_sym.verify.margins` enclosed in
ball arithmetic (:mod:`dcl_sym.verify.ball`) and their eigenvalues enclosed by Arb
(``acb_mat.eig``, Rump's method for clusters: every eigenvalue, with its multiplicity,
lies in the union of the balls returned, and each ball holds one; where Arb cannot
isolate a near-double eigenvalue, Gershgorin's discs of T^-1 J T, T the numerical
eigenvectors and T^-1 enclosed: :func:`eigenvalue_discs`; and where those fail too (a
defective eigenvalue, as the zeros of the lag buffers' shift), a Lyapunov certificate
checked in balls: :func:`lyapunov_certifies`, which bounds the radius by the midpoint
between the numeric radius and 1).

- :func:`enclosed_sampled_loop`: at every frozen point of the nominal run, the Jacobian
  of the sampled step map (:func:`dcl_sym.verify.loop_models.step_map`: the controller
  step, the torque held, the plant by RK4 in the given substeps) at that state, every
  operation of the step and of its AD Jacobian enclosed; the spectral radius bounded
  from above (and from below) by the eigenvalue balls.  Every upper bound below 1: the
  step map, linearized at each of those points, is a contraction of its spectrum there,
  proven (the states of the nominal run are the points; the RK4 flow is the model of
  the sample, as in :func:`dcl_sym.verify.margins.sampled_loop`).
- :func:`enclosed_inner_loop`: the same for the continuous velocity-error loop frozen
  along the nominal run (:func:`dcl_sym.verify.margins.inner_loop` when it depends on
  the outer loop): the largest real part bounded; every bound below 0 is Hurwitz at
  every frozen point, proven.

A frozen point whose balls cannot decide (an eigenvalue ball across the unit circle or
the imaginary axis, or Arb's eigenvalue search not converging) is reported as such:
nothing is claimed there.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np

from ..controllers import Controller
from .ball import BallFunction, arb_module, lower, upper
from .loop_models import inner_loop_model, step_map
from .margins import frozen_inner_points, frozen_state
from .operating_point import MarginOptions, check_request, measurement_lags, nominal_run

__all__ = ["eigenvalue_discs", "enclosed_inner_loop", "enclosed_sampled_loop",
           "lyapunov_certifies"]


def eigenvalue_discs(entries: list[Any], n: int) -> tuple[list[tuple[Any, float]], str] | None:
    """Discs (centre ball, radius) whose union holds every eigenvalue of the n x n
    matrix of arb balls ``entries`` (column-major), and how they were found: Arb's
    eigenvalue balls (radius 0; each ball holds an eigenvalue), or, when Arb cannot
    isolate them (a near-double eigenvalue), Gershgorin's discs of T^-1 J T for T the
    numerical eigenvectors (T^-1 enclosed, so the product encloses a matrix similar to
    J).  None when a ball is not finite or T is singular."""
    flint = arb_module()
    if not all(x.is_finite() for x in entries):
        return None
    rows = [[entries[r + c * n] for c in range(n)] for r in range(n)]
    matrix = flint.acb_mat(flint.arb_mat(rows))
    try:
        return [(z, 0.0) for z in matrix.eig(multiple=True)], "eigenvalue balls"
    except ValueError:
        pass
    _, vectors = np.linalg.eig(_midpoints(entries, n))
    T = flint.acb_mat([[flint.acb(complex(v)) for v in row] for row in vectors])
    try:
        B = T.inv() * matrix * T
    except ZeroDivisionError:
        return None
    discs = [(B[i, i], upper(sum((abs(B[i, j]) for j in range(n) if j != i), flint.arb(0))))
             for i in range(n)]
    return discs, "Gershgorin discs after a similarity"


@cache
def _balls(function: Any) -> BallFunction:
    """The ball evaluator of a (cached) loop function, compiled once."""
    return BallFunction(function)


#: The method of a bound proven by :func:`lyapunov_certifies`.
_LYAPUNOV = "Lyapunov certificate"


def _midpoints(entries: list[Any], n: int) -> np.ndarray:
    """The n x n matrix of the balls' midpoints (column-major entries)."""
    return np.array([[float(entries[r + c * n].mid()) for c in range(n)] for r in range(n)])


def _positive_definite(S: Any, n: int) -> bool:
    """Whether the Cholesky factorization of the symmetric matrix enclosed by the
    arb_mat ``S`` succeeds in balls, every pivot surely > 0: the matrix is then
    positive definite (the exact factorization's values lie in the balls)."""
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        pivot = S[j, j] - sum((L[j][k] * L[j][k] for k in range(j)), 0 * S[j, j])
        if not pivot > 0:
            return False
        L[j][j] = pivot.sqrt()
        for i in range(j + 1, n):
            L[i][j] = (S[i, j] - sum((L[i][k] * L[j][k] for k in range(j)),
                                     0 * S[i, j])) / L[j][j]
    return True


#: Doublings of :func:`_stein` before it gives up (M^(2^64): any radius < 1 has gone).
_DOUBLINGS = 64


def _stein(M: np.ndarray, Q: np.ndarray) -> np.ndarray | None:
    """P with P - M^T P M = Q (floating point), by Smith's doubling: P = sum_k (M^T)^k Q
    M^k summed 2^j terms at a time, O(n^3) per doubling; None when it does not converge
    (a spectral radius >= 1)."""
    P, A = Q, M
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(_DOUBLINGS):
            P = P + A.T @ P @ A
            A = A @ A
            if not (np.all(np.isfinite(P)) and np.all(np.isfinite(A))):
                return None
            if np.linalg.norm(A) < 1e-9:  # what is left is below 1e-18 of P
                return P + A.T @ P @ A
    return None


def lyapunov_certifies(entries: list[Any], n: int, discrete: bool, bound: float) -> bool:
    """Whether a Lyapunov certificate proves every eigenvalue of the n x n matrix of arb
    balls ``entries`` (column-major) inside |z| < ``bound`` (``discrete``) or Re z <
    ``bound`` (continuous), whatever their multiplicity: P from the Stein (Lyapunov)
    equation of M = J / bound (M = J - bound I) solved in floating point (:func:`_stein`;
    the continuous equation M^T P + P M = -I through the Cayley transform C = (I + M)
    (I - M)^-1, for which it reads P - C^T P C = 2 N^T N, N = (I - M)^-1), then P > 0
    and P - M^T P M > 0 (-(M^T P + P M) > 0) checked in balls
    (:func:`_positive_definite`): how P was found does not enter the proof.
    """
    flint = arb_module()
    rows = [[entries[r + c * n] for c in range(n)] for r in range(n)]
    M = (flint.arb_mat(rows) / bound if discrete else
         flint.arb_mat(rows) - bound * flint.arb_mat(n, n, [float(i == j) for i in range(n)
                                                            for j in range(n)]))
    mid = np.array([[float(M[i, j].mid()) for j in range(n)] for i in range(n)])
    eye = np.eye(n)
    if discrete:
        P = _stein(mid, eye)
    else:
        try:
            N = np.linalg.inv(eye - mid)
        except np.linalg.LinAlgError:
            return False
        P = _stein((eye + mid) @ N, 2 * N.T @ N)
    if P is None:
        return False
    P = flint.arb_mat(((P + P.T) / 2).tolist())
    Q = P - M.transpose() * P * M if discrete else -(M.transpose() * P + P * M)
    return _positive_definite(P, n) and _positive_definite(Q, n)


def _modulus_bounds(discs: tuple | None) -> tuple[float, float]:
    """(a lower, an upper bound) of the spectral radius; (0, inf) without discs (the
    lower bound from Arb's balls only: each holds an eigenvalue)."""
    if discs is None:
        return 0.0, math.inf
    found, method = discs
    high = max(upper(abs(z)) + r for z, r in found)
    low = max(lower(abs(z)) for z, _ in found) if method == "eigenvalue balls" else 0.0
    return low, high


def _real_part_bounds(discs: tuple | None) -> tuple[float, float]:
    """(a lower, an upper bound) of the largest real part; (-inf, inf) without discs."""
    if discs is None:
        return -math.inf, math.inf
    found, method = discs
    high = max(upper(z.real) + r for z, r in found)
    low = max(lower(z.real) for z, _ in found) if method == "eigenvalue balls" else -math.inf
    return low, high


def _verdict(points: list[dict], key: str, limit: float) -> str:
    """"proven" (every upper bound below ``limit``), "refuted" (a lower bound above
    it at some point) or "undecided"."""
    if all(p[f"{key}_upper"] < limit for p in points):
        return "proven"
    if any(p[f"{key}_lower"] > limit for p in points):
        return "refuted"
    return "undecided"


def enclosed_sampled_loop(controller: Controller, rate: float, delay: int = 0,
                          measurement: str = "nu", options: MarginOptions | None = None
                          ) -> dict:
    """The spectral radius of the sampled loop's step map, enclosed at every frozen point.

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    rate : float
        Sample rate [Hz], > 0 (the step h = 1/rate as a double).
    delay : int
        Lag [samples], >= 0.
    measurement : {"nu", "q", "both"}
        What the lag delays.
    options : MarginOptions, optional
        Reference, frozen points, substeps (default: the defaults).

    Returns
    -------
    dict
        ``verdict`` ("proven": every bound below 1; "refuted": the radius above 1 at a
        point, proven; "undecided"), ``worst_upper`` (the largest upper bound of the
        radius over the points), ``t_worst`` [s] (where), ``points`` (each one's ``t``
        [s], ``radius_lower``, ``radius_upper``, the ``method`` of the bound) and
        ``entry_radius`` (the widest ball of a Jacobian entry: how tight the
        enclosure is).
    """
    check_request(rate, delay, measurement)
    options = options or MarginOptions()
    lags = measurement_lags(delay, measurement)
    nominal = nominal_run(controller, options)
    step = _balls(step_map(controller, options.reference, *lags, options.substeps,
                           options.actuator_lag))
    h = 1.0 / rate
    points, widest = [], 0.0
    for t in nominal.points:
        Z = frozen_state(nominal, float(t), h, *lags)
        _, J = step([float(t)], [h], list(Z), list(nominal.p))
        widest = max(widest, *(float(x.rad()) for x in J if x.is_finite()))
        discs = eigenvalue_discs(J, len(Z))
        low, high = _modulus_bounds(discs)
        method = discs[1] if discs else "none (a ball not finite)"
        if high >= 1 and discs is not None:  # a defective eigenvalue: try a certificate
            numeric = max(abs(np.linalg.eigvals(_midpoints(J, len(Z)))))
            if numeric < 1 and lyapunov_certifies(J, len(Z), True, (1 + numeric) / 2):
                high, method = float((1 + numeric) / 2), _LYAPUNOV
        points.append({"t": float(t), "radius_lower": low, "radius_upper": high,
                       "method": method})
    worst = max(points, key=lambda p: p["radius_upper"])
    return {"verdict": _verdict(points, "radius", 1.0), "worst_upper": worst["radius_upper"],
            "t_worst": worst["t"], "points": points, "entry_radius": widest}


def enclosed_inner_loop(controller: Controller, options: MarginOptions | None = None) -> dict:
    """The largest real part of the frozen velocity-error loop, enclosed at every frozen
    point of the nominal run.

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    options : MarginOptions, optional
        Reference, frozen points (default: the defaults).

    Returns
    -------
    dict
        ``verdict`` ("proven": every bound below 0, Hurwitz at every point; "refuted";
        "undecided"), ``worst_upper`` [1/s] (the largest upper bound of the real parts),
        ``t_worst`` [s], ``points`` (each one's ``t`` [s], ``real_lower``,
        ``real_upper`` [1/s], the ``method`` of the bound).
    """
    options = options or MarginOptions()
    jacobians = _balls(inner_loop_model(controller).jacobians)
    nominal = nominal_run(controller, options)
    points = []
    for t, inputs in frozen_inner_points(controller, options, nominal):
        _, A, _ = jacobians(*(list(np.ravel(v)) for v in inputs))
        n = len(inputs[0])
        discs = eigenvalue_discs(A, n)
        low, high = _real_part_bounds(discs)
        method = discs[1] if discs else "none (a ball not finite)"
        if high >= 0 and discs is not None:  # a defective eigenvalue: try a certificate
            numeric = max(np.linalg.eigvals(_midpoints(A, n)).real)
            if numeric < 0 and lyapunov_certifies(A, n, False, numeric / 2):
                high, method = float(numeric / 2), _LYAPUNOV
        points.append({"t": t, "real_lower": low, "real_upper": high, "method": method})
    worst = max(points, key=lambda p: p["real_upper"])
    return {"verdict": _verdict(points, "real", 0.0), "worst_upper": worst["real_upper"],
            "t_worst": worst["t"], "points": points}
