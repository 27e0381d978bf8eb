"""Certified inner estimates of the region of attraction under torque limits: the
search that decides the controllers' region claims
(:class:`dcl_sym.core.checks.RegionClaim`; as results of the claims report in
:mod:`dcl_sym.verify.region_claims`).

For a composite Lyapunov function W of a controller's closed loop, the claim's level c
is the lowest value of W at which the search finds W_dot > 0 along the *limited* closed
loop (:func:`dcl_sym.controllers.closed_loop.closed_loop_rhs` with ``limited=True``: the
plant gets the saturated torque, the integrators follow the anti-windup rule, exactly
the right-hand side that ``dcl-sym simulate`` integrates), outside the neighbourhood
{W < floor} of the origin, and no higher than the least W on the faces of the searched
box (so that {W <= c} lies inside it).  On the shell {floor <= W <= c} no point with
W_dot > 0 was found: the set {W <= c} is positively invariant (numerically).

The search runs in the coordinates z = (t, x_e, y_e, theta_e, e_v, e_omega, xc - origin)
(t over a period of the reference; the robot's posture and velocity follow from the
reference, the errors and nu = nu_c - e_nu):

1. IPOPT, the least W on each face of the box (``face_min``); per coordinate, the
   distance along its axis at which W reaches it (the shape of {W <= face_min});
2. W and W_dot at ``samples`` uniform points of the box so shaped and along ``rays``
   rays from the origin to its faces (``radii`` log-spaced points each), each
   coordinate left at zero with probability 1/2;
3. IPOPT, from the ``starts`` lowest points with W_dot > 0 and from ``starts`` points near
   the origin: the least W subject to W_dot >= 0 and W >= floor;
4. a random local search from the three lowest points found (W_dot jumps where a wheel
   saturates and the anti-windup holds the integrators, where IPOPT stalls): rounds of
   perturbed points, each moved along its ray to the first radius where W_dot > 0.

The level is an estimate from above of the largest level the composite certifies: a
longer search can only lower it (``dcl-sym``'s README gives it at several efforts).

"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..controllers import Controller
from ..controllers.closed_loop import (
    closed_loop_rhs,
    controller_function,
    plant_vector,
    reference_input,
    state_names,
)
from ..core import symbols as sym
from ..core.checks import RegionClaim
from ..core.reference import REFERENCES, reference_signals
from ..core.tracking import error_transform, inverse_error_transform
from ..errors import ParameterError

__all__ = ["RegionOptions", "certify_region", "composite_function", "search_coordinates"]

_REF = ca.vertcat(sym.q_r, sym.nu_r, sym.nu_r_dot, sym.nu_r_ddot)
_ERRORS = ("x_e", "y_e", "theta_e", "e_v", "e_omega")
#: The local stage (:func:`_local`): rounds per IPOPT start, perturbed points per
#: round, points along each one's ray.
_ROUNDS, _LOCAL, _RAY_POINTS = 6, 32, 24
#: The local stage starts from this many of the lowest rising points found.
_BASINS = 3


@dataclass(frozen=True)
class RegionOptions:
    """How hard the search looks (see the module doc).

    Parameters
    ----------
    samples : int
        Uniform points of the box, >= 1.
    rays : int
        Rays from the origin, >= 1.
    radii : int
        Points per ray, log-spaced from 1/100 of the box to its face, >= 2.
    starts : int
        IPOPT starts from the lowest points found with W_dot > 0, and as many near the
        origin, >= 0.
    seed : int
        Seed of the points, >= 0.
    """

    samples: int = 20000
    rays: int = 2000
    radii: int = 24
    starts: int = 12
    seed: int = 0

    def __post_init__(self) -> None:
        for name, least in (("samples", 1), ("rays", 1), ("radii", 2), ("starts", 0),
                            ("seed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ParameterError(f"`{name}` must be an integer >= {least}, got {value!r}")

    @property
    def evaluations(self) -> int:
        """Points evaluated before IPOPT (uniform and along the rays)."""
        return self.samples + self.rays * self.radii

    @property
    def local_rounds(self) -> int:
        """Rounds of the local stage from each of its starts."""
        return _ROUNDS * self.starts // _BASINS


def search_coordinates(controller: Controller) -> tuple[str, ...]:
    """The names of z: t, the errors, then each state entry less its origin."""
    return ("t", *_ERRORS, *(f"{name}~" for name in controller.state_names))


def composite_function(controller: Controller, claim: RegionClaim) -> ca.Function:
    """W on the closed-loop state: (t, X, tau_d, p) -> W, for the claim's reference (X
    in the layout of :func:`dcl_sym.controllers.closed_loop.state_names`, p the
    controller's parameters)."""
    t, signals = reference_signals(REFERENCES[claim.reference])
    X = ca.SX.sym("X", len(state_names(controller)))
    p = ca.SX.sym("p", len(controller.param_names))
    n = len(controller.state)
    W = ca.substitute(claim.function(), sym.q_e, error_transform(sym.q, sym.q_r))
    at = ca.Function("W", [sym.q, sym.nu, _REF, controller.state_symbols, controller.p,
                           sym.tau_d], [W])
    value = at(X[0:3], X[3:5], reference_input(signals, X[5 + n]), X[5:5 + n], p,
               sym.tau_d)
    return ca.Function(f"W_{claim.id}", [t, X, sym.tau_d, p], [value],
                       ["t", "X", "tau_d", "p"], ["W"])


def _search_function(controller: Controller, claim: RegionClaim, p: np.ndarray,
                     p_plant: np.ndarray) -> ca.Function:
    """z -> (W, W_dot, the larger wheel's |tau| / tau_max) at the claim's settings."""
    reference = REFERENCES[claim.reference]
    n = len(controller.state)
    tau_d = np.asarray(claim.tau_d, dtype=float)
    t_X, X = ca.SX.sym("t"), ca.SX.sym("X", len(state_names(controller)))
    W = composite_function(controller, claim)(t_X, X, tau_d, p)
    X_dot = closed_loop_rhs(reference, controller, limited=True)(t_X, X, tau_d, p, p_plant)
    W_dot = ca.jacobian(W, X) @ X_dot + ca.jacobian(W, t_X)
    # z -> X: the posture from the reference and the errors, nu = nu_c - e_nu
    t, signals = reference_signals(reference)
    z = ca.SX.sym("z", 6 + n)
    heading = signals[-1]
    q = inverse_error_transform(ca.vertcat(signals[0], signals[1], heading), z[1:4])
    origin = ca.substitute(claim.origin(), sym.tau_d, ca.DM(tau_d))
    xc = z[6:] + origin
    ref = reference_input(signals, heading)
    law = controller_function(controller)
    nu_free = ca.SX.sym("nu", 2)
    tau, _, _, nu_c, *_ = law(q, nu_free, ref, xc, p)
    if ca.depends_on(nu_c, nu_free):
        raise ParameterError(f"region claim `{claim.id}`: the velocity command of "
                             f"`{controller.name}` depends on the measured velocity; the "
                             "search needs nu = nu_c - e_nu explicit")
    nu = nu_c - z[4:6]
    tau = ca.substitute(tau, nu_free, nu)
    point = ca.vertcat(q, nu, xc, heading)
    W, W_dot = ca.substitute([W, W_dot], [X, t_X], [point, z[0]])
    W, W_dot = (ca.substitute(e, t, z[0]) for e in (W, W_dot))
    load = ca.mmax(ca.fabs(ca.substitute(tau, t, z[0]))) / claim.tau_max
    return ca.Function(f"search_{claim.id}", [z], [W, W_dot, load], ["z"],
                       ["W", "W_dot", "load"])


def _solver(search: ca.Function, size: int, constrained: bool) -> ca.Function:
    z = ca.SX.sym("z", size)
    W, W_dot, _ = search(z)
    nlp = {"x": z, "f": W}
    if constrained:
        nlp["g"] = ca.vertcat(W_dot, W)
    return ca.nlpsol("region", "ipopt", nlp, {
        "print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 200}})


def _shape(search: ca.Function, bounds: np.ndarray, target: float) -> np.ndarray:
    """Per coordinate, the distance from the origin along its axis (at t = 0) at which W
    reaches ``target`` (the box's half width if it does not): the points are drawn in
    the box these span, where W <= target about evenly in every direction."""
    grid = np.linspace(0.0, 1.0, 65)[1:]
    scales = bounds[1:, 1].copy()
    for k in range(len(scales)):
        z = np.zeros((len(bounds), len(grid)))
        z[k + 1] = grid * bounds[k + 1, 1]
        W = np.array(search.map(len(grid))(z)[0]).ravel()
        reached = np.nonzero(W >= target)[0]
        if reached.size:
            scales[k] = z[k + 1, reached[0]]
    return scales


def _points(bounds: np.ndarray, scales: np.ndarray, options: RegionOptions,
            rng: np.random.Generator) -> np.ndarray:
    """Uniform points of the box spanned by ``scales`` (:func:`_shape`), then the points
    of each ray from the origin to its faces (column-wise), t uniform over the span."""
    size = len(scales)
    times = bounds[0, 1] * rng.random(options.samples + options.rays)
    # each coordinate is left at zero with probability 1/2: the points fill the faces
    # and edges of the errors' space too, where one loop's errors are small
    active = rng.random((size, options.samples + options.rays)) < 0.5
    uniform = scales[:, None] * (2 * rng.random((size, options.samples)) - 1) * active[
        :, :options.samples]
    directions = rng.standard_normal((size, options.rays)) * active[:, options.samples:]
    directions[:, ~directions.any(axis=0)] = 1.0
    directions /= np.max(np.abs(directions), axis=0)  # on the faces
    radii = np.geomspace(0.01, 1.0, options.radii)
    rays = (directions[:, :, None] * radii[None, None, :] * scales[:, None, None]).reshape(
        size, -1)
    return np.vstack([np.concatenate([times[:options.samples],
                                      np.repeat(times[options.samples:], options.radii)]),
                      np.hstack([uniform, rays])])


def _descend(solver: ca.Function, search: ca.Function, x0: np.ndarray, bounds: np.ndarray,
             floor: float, tol: float) -> tuple[float, np.ndarray] | None:
    """IPOPT from x0: the least W with W_dot >= 0 and W >= floor; None unless it ends
    at a point where W_dot > tol."""
    sol = solver(x0=x0, lbx=bounds[:, 0], ubx=bounds[:, 1], lbg=[10 * tol, floor],
                 ubg=[math.inf, math.inf])
    x = np.clip(np.array(sol["x"]).ravel(), bounds[:, 0], bounds[:, 1])
    value, rate, _ = (float(o) for o in search(x))
    return (value, x) if rate > tol and value >= floor else None


def _local(search: ca.Function, z0: np.ndarray, value: float, bounds: np.ndarray,
           floor: float, tol: float, rounds: int, rng: np.random.Generator
           ) -> tuple[float, np.ndarray]:
    """A random local search from the rising point z0: each round perturbs the best
    point :data:`_LOCAL` times and moves each along its ray from the origin to the
    first radius where W_dot > tol; the spread doubles after a lower point, halves
    after a round without one."""
    scale = np.linspace(0.02, 1.5, _RAY_POINTS)
    best, best_z, spread = value, z0, 0.2
    for _ in range(rounds):
        width = spread * np.abs(best_z) + 0.1 * spread * bounds[:, 1]
        centres = best_z[:, None] + width[:, None] * rng.standard_normal(
            (len(bounds), _LOCAL))
        z = np.repeat(centres, _RAY_POINTS, axis=1)
        z[1:] *= np.tile(scale, _LOCAL)
        z = np.clip(z, bounds[:, 0:1], bounds[:, 1:2])
        W, rate, _ = (np.array(o).ravel() for o in search.map(z.shape[1])(z))
        ok = ~(rate <= tol) & (W >= floor) & np.isfinite(W)
        if ok.any() and W[ok].min() < best:
            k = int(np.argmin(np.where(ok, W, np.inf)))
            best, best_z, spread = float(W[k]), z[:, k], min(2 * spread, 0.4)
        else:
            spread = max(spread / 2, 1e-3)
    return best, best_z


def _least_on_faces(search: ca.Function, bounds: np.ndarray) -> tuple[float, np.ndarray]:
    """The least W found on the faces of the box (IPOPT, one start per face)."""
    solver = _solver(search, len(bounds), constrained=False)
    best, best_z = math.inf, None
    for k in range(1, len(bounds)):
        for side in (0, 1):
            low, high = bounds[:, 0].copy(), bounds[:, 1].copy()
            low[k] = high[k] = bounds[k, side]
            x0 = np.where(np.arange(len(bounds)) == k, bounds[k, side], 0.0)
            x = np.clip(np.array(solver(x0=x0, lbx=low, ubx=high)["x"]).ravel(), low, high)
            value = float(search(x)[0])
            if value < best:
                best, best_z = value, x
    return best, best_z


def certify_region(controller: Controller, claim: RegionClaim,
                   options: RegionOptions | None = None, p: np.ndarray | None = None
                   ) -> dict:
    """The level of the claim's certified set and the evidence (see the module doc).

    Parameters
    ----------
    controller : Controller
        The controller that declares the claim.
    claim : RegionClaim
        The claim.
    options : RegionOptions, optional
        The search's effort (default: the defaults).
    p : array, optional
        The controller's parameters (robot, gains); default its defaults on the
        paper's robot.  The plant is the model itself (no wheel inertia) under the
        claim's limits.

    Returns
    -------
    dict
        ``level`` c [m^2]; ``bound``: ``"search"`` (a point with W_dot > 0 just above c,
        ``worst``) or ``"box"`` (the box's faces: ``face_min``); ``worst`` (coordinate ->
        value), ``worst_W``, ``worst_W_dot`` [m^2/s]; ``face_min``; ``peak_load`` (the
        largest demand |tau_i| / tau_max at the points evaluated inside the set); the
        effort (``evaluations``, ``starts`` of IPOPT, ``local_points``) and the
        ``floor``.
    """
    options = options or RegionOptions()
    p = controller.param_vector() if p is None else np.asarray(p, dtype=float)
    p_plant = plant_vector(p[:5], 0.0, (claim.tau_max, claim.tau_max))
    search = _search_function(controller, claim, p, p_plant)
    names = search_coordinates(controller)
    if len(claim.half_widths) != len(names) - 1:
        raise ParameterError(f"region claim `{claim.id}`: `half_widths` must give "
                             f"{len(names) - 1} values ({', '.join(names[1:])}), got "
                             f"{len(claim.half_widths)}")
    half = np.asarray(claim.half_widths, dtype=float)
    bounds = np.column_stack([np.concatenate([[0.0], -half]),
                              np.concatenate([[claim.span], half])])
    rng = np.random.default_rng(options.seed)
    face_min, face_z = _least_on_faces(search, bounds)
    points = _points(bounds, _shape(search, bounds, face_min), options, rng)
    W, W_dot, load = (np.array(o).ravel() for o in search.map(points.shape[1])(points))
    tol = 1e-9 * (1.0 + float(np.nanmedian(np.abs(W_dot))))
    rising = np.isfinite(W) & ~(W_dot <= tol) & (W >= claim.floor)
    order = np.argsort(np.where(rising, W, np.inf))[:options.starts if rising.any() else 0]
    near = [np.concatenate([[claim.span * rng.random()], 0.02 * half * rng.standard_normal(
        len(half))]) for _ in range(options.starts)]
    solver = _solver(search, len(bounds), constrained=True)
    found = [(float(W[k]), points[:, k]) for k in order[:1]]
    found += [r for r in (_descend(solver, search, x0, bounds, claim.floor, tol)
                          for x0 in [*points[:, order].T, *near]) if r is not None]
    found.sort(key=lambda r: r[0])
    # then around the lowest few: W_dot jumps where a wheel saturates and the anti-windup
    # holds the integrators, where IPOPT stalls
    found = [_local(search, z, value, bounds, claim.floor, tol, options.local_rounds, rng)
             for value, z in found[:_BASINS]]
    local = len(found) * options.local_rounds * _LOCAL * _RAY_POINTS
    best, best_z = min(found, key=lambda r: r[0]) if found else (math.inf, None)
    level = min(best, face_min)
    inside = W < level
    return {
        "level": level, "bound": "search" if best <= face_min else "box",
        "floor": claim.floor, "face_min": face_min,
        "worst": None if best_z is None else dict(zip(names, map(float, best_z),
                                                      strict=True)),
        "worst_W": best, "worst_W_dot": None if best_z is None else float(search(best_z)[1]),
        "face_point": dict(zip(names, map(float, face_z), strict=True)),
        "peak_load": float(np.max(load[inside])) if inside.any() else None,
        "inside": int(inside.sum()), "evaluations": options.evaluations,
        "starts": 2 * options.starts, "local_points": local, "faces": 2 * (len(bounds) - 1),
        "tolerance": tol,
    }
