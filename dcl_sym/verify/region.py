"""Certified inner estimates of the region of attraction under torque limits: the
search that decides the controllers' region claims
(:class:`dcl_sym.core.checks.RegionClaim`; as results of the claims report in
:mod:`dcl_sym.verify.region_claims`).

For a composite Lyapunov function W of a controller's closed loop, the claim's level c
is the lowest value of W at which the search finds W_dot > 0 along the *limited* closed
loop (:meth:`dcl_sym.controllers.closed_loop.ClosedLoop.rate` with ``limited=True``: the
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

then rounds, each from a fresh seed:

2. W and W_dot at ``samples`` uniform points of the box so shaped and along ``rays``
   rays from the origin to its faces (``radii`` log-spaced points each), each
   coordinate left at zero with probability 1/2, and as many again about the lowest
   rising points found by the rounds before (:func:`_revisits`: the box their errors
   span, and their errors at other phases t of the reference);
3. IPOPT, from the ``starts`` lowest points with W_dot > 0 and from ``starts`` points near
   the origin: the least W subject to W_dot >= 0 and W >= floor;
4. a random local search from the three lowest points found (W_dot jumps where a wheel
   saturates and the anti-windup holds the integrators, where IPOPT stalls): rounds of
   perturbed points, each moved along its ray to the first radius where W_dot > 0.

Each rising point below c lowers it.  A chain of rounds stops after ``quiet`` rounds in
a row find none below c (1 - ``tolerance``), after ``max_rounds``, or when c falls to
:data:`SET` floors; ``chains`` independent chains run, and the search has converged when
every chain stopped on its quiet rounds and their levels agree within the tolerance.  The
level, the least of theirs, is an estimate from above of the largest level the composite
certifies: a longer search can only lower it; unconverged, it certifies nothing.

"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..controllers import Controller
from ..controllers.anti_windup import state_fraction
from ..controllers.closed_loop import (
    ClosedLoop,
    controller_function,
    plant_vector,
    reference_input,
    state_layout,
    state_names,
)
from ..controllers.layout import PLANT_PARAMS, SIGNALS
from ..core import symbols as sym
from ..core.checks import RegionClaim
from ..core.reference import REFERENCES, reference_signals
from ..core.tracking import error_transform, inverse_error_transform
from ..errors import ParameterError

__all__ = ["SET", "RegionOptions", "certify_region", "claim_search", "composite_function",
           "search_coordinates", "search_expressions", "search_function"]

_REF = ca.vertcat(sym.q_r, sym.nu_r, sym.nu_r_dot, sym.nu_r_ddot)
_ERRORS = ("x_e", "y_e", "theta_e", "e_v", "e_omega")
#: The local stage (:func:`_local`): rounds per IPOPT start, perturbed points per
#: round, points along each one's ray.
_ROUNDS, _LOCAL, _RAY_POINTS = 6, 32, 24
#: A level counts as a set when it exceeds the claim's floor this many times.
SET = 10.0
#: The local stage starts from this many of the lowest rising points found.
_BASINS = 3
#: Each later round revisits the :data:`_KEPT` lowest rising points found so far, at
#: other phases of the reference and these scales of their errors (:func:`_revisits`).
_KEPT = 8
_SCALES = np.linspace(0.8, 1.05, 6)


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
        Seed of the points, >= 0 (round k draws from the seed sequence (seed, k)).
    quiet : int
        The search stops after this many consecutive rounds find no rising point below
        c (1 - ``tolerance``), >= 1: the level has converged.
    max_rounds : int
        The most rounds of a chain, >= ``quiet``; a chain that stops here has not
        converged.
    chains : int
        Independent chains of rounds (seed sequences (seed, k)), >= 1: the level is the
        least of theirs, converged when every chain converged and their levels agree
        within ``tolerance`` (one chain's quiet rounds can sit in a basin another
        undercuts).
    tolerance : float
        Relative, in [0, 1): a rising point lowers the level by more than this to count.
    """

    samples: int = 3000
    rays: int = 300
    radii: int = 24
    starts: int = 4
    seed: int = 0
    quiet: int = 3
    max_rounds: int = 5
    chains: int = 2
    tolerance: float = 0.02

    def __post_init__(self) -> None:
        for name, least in (("samples", 1), ("rays", 1), ("radii", 2), ("starts", 0),
                            ("seed", 0), ("quiet", 1), ("max_rounds", self.quiet),
                            ("chains", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ParameterError(f"`{name}` must be an integer >= {least}, got {value!r}")
        if not (isinstance(self.tolerance, (int, float)) and 0 <= self.tolerance < 1):
            raise ParameterError(f"`tolerance` must be in [0, 1), got {self.tolerance!r}")

    @property
    def evaluations(self) -> int:
        """Points of the box evaluated before IPOPT in each round (uniform and along the
        rays; the round adds half as many again about the points found before)."""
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
    layout = state_layout(controller)
    X = ca.SX.sym("X", layout.width)
    p = ca.SX.sym("p", len(controller.param_names))
    W = ca.substitute(claim.function(), sym.q_e, error_transform(sym.q, sym.q_r))
    at = ca.Function("W", [sym.q, sym.nu, _REF, controller.state_symbols, controller.p,
                           sym.tau_d], [W])
    value = at(X[layout["q"]], X[layout["nu"]], reference_input(signals, X[layout["theta_r"]]),
               X[layout["xc"]], p, sym.tau_d)
    return ca.Function(f"W_{claim.id}", [t, X, sym.tau_d, p], [value],
                       ["t", "X", "tau_d", "p"], ["W"])


def search_function(controller: Controller, claim: RegionClaim, p: np.ndarray,
                    p_plant: np.ndarray) -> ca.Function:
    """z -> (W, W_dot, the larger wheel's |tau| / tau_max) at the claim's settings."""
    z, W, W_dot, load, _ = search_expressions(controller, claim, p, p_plant)
    return ca.Function(f"search_{claim.id}", [z], [W, W_dot, load], ["z"],
                       ["W", "W_dot", "load"])


def search_expressions(controller: Controller, claim: RegionClaim, p: np.ndarray,
                       p_plant: np.ndarray) -> tuple[ca.SX, ...]:
    """(z, W, W_dot, load, alpha) as SX in z: W and its rate along the limited closed
    loop, the larger wheel's |tau| / tau_max, and the fraction alpha of their rates the
    integrators run at (:func:`dcl_sym.controllers.anti_windup.state_fraction`; 1
    where no wheel is near its limit).  Where load < 1 and alpha = 1 the limited loop is
    the law's own: the plant gets tau and the integrators their law's rates."""
    reference = REFERENCES[claim.reference]
    n = len(controller.state)
    tau_d = np.asarray(claim.tau_d, dtype=float)
    t_X, X = ca.SX.sym("t"), ca.SX.sym("X", len(state_names(controller)))
    W = composite_function(controller, claim)(t_X, X, tau_d, p)
    X_dot = ClosedLoop(reference, controller, limited=True).rate()(t_X, X, tau_d, p, p_plant)
    W_dot = ca.jacobian(W, X) @ X_dot + ca.jacobian(W, t_X)
    t, signals = reference_signals(reference)
    law = controller_function(controller)
    # the fraction, in X as the closed loop's own (the posture, velocity and heading
    # move at X_dot, the reference's time at 1)
    layout = state_layout(controller)
    q_X, nu_X, xc_X, heading_X = (X[layout[k]] for k in ("q", "nu", "xc", "theta_r"))
    tau_X, xc_dot_X, *_ = law(q_X, nu_X, reference_input(signals, heading_X), xc_X, p)
    alpha = state_fraction(controller, tau_X, ca.DM(p_plant[PLANT_PARAMS["tau_max"]]), xc_X,
                           xc_dot_X, ca.vertcat(t, q_X, nu_X, heading_X),
                           ca.vertcat(1, X_dot[layout["q"]], X_dot[layout["nu"]],
                                      X_dot[layout["theta_r"]]))
    alpha = ca.substitute(alpha, t, t_X)
    # z -> X: the posture from the reference and the errors, nu = nu_c - e_nu
    z = ca.SX.sym("z", 6 + n)
    heading = signals[SIGNALS["theta_r0"]]
    q = inverse_error_transform(ca.vertcat(signals[SIGNALS["p_r"]], heading), z[1:4])
    origin = ca.substitute(claim.origin(), sym.tau_d, ca.DM(tau_d))
    xc = z[6:] + origin
    ref = reference_input(signals, heading)
    nu_free = ca.SX.sym("nu", 2)
    tau, _, _, nu_c, *_ = law(q, nu_free, ref, xc, p)
    if ca.depends_on(nu_c, nu_free):
        raise ParameterError(f"region claim `{claim.id}`: the velocity command of "
                             f"`{controller.name}` depends on the measured velocity; the "
                             "search needs nu = nu_c - e_nu explicit")
    nu = nu_c - z[4:6]
    tau = ca.substitute(tau, nu_free, nu)
    point = ca.vertcat(q, nu, xc, heading)
    W, W_dot, alpha = ca.substitute([W, W_dot, alpha], [X, t_X], [point, z[0]])
    W, W_dot, alpha = (ca.substitute(e, t, z[0]) for e in (W, W_dot, alpha))
    load = ca.mmax(ca.fabs(ca.substitute(tau, t, z[0]))) / claim.tau_max
    return z, W, W_dot, load, alpha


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


def _revisits(found: list[tuple[float, np.ndarray]], bounds: np.ndarray, count: int,
              rng: np.random.Generator) -> np.ndarray:
    """``count`` points about the lowest rising points found so far (the rising points
    lie along a manifold of the errors swept by the reference's phase t): half uniform in
    the box their errors span (widened by a fifth), t uniform over the span; half each
    one's errors at a random phase t, scaled by one of :data:`_SCALES` and perturbed by a
    few per cent."""
    if not found:
        return np.zeros((len(bounds), 0))
    z = np.column_stack([w for _, w in found])
    low, high = z.min(axis=1), z.max(axis=1)
    low, high = low - 0.2 * (high - low), high + 0.2 * (high - low)
    low[0], high[0] = bounds[0]
    spread = low[:, None] + (high - low)[:, None] * rng.random((len(bounds), count // 2))
    base = z[:, rng.integers(z.shape[1], size=count - count // 2)]
    phased = base.copy()
    phased[0] = bounds[0, 1] * rng.random(base.shape[1])
    phased[1:] *= rng.choice(_SCALES, size=base.shape[1]) * (
        1.0 + 0.05 * rng.standard_normal((len(bounds) - 1, base.shape[1])))
    return np.clip(np.hstack([spread, phased]), bounds[:, 0:1], bounds[:, 1:2])


@dataclass
class _Search:
    """What every round of :func:`certify_region` shares."""

    search: ca.Function
    solver: ca.Function
    bounds: np.ndarray
    scales: np.ndarray
    claim: RegionClaim
    options: RegionOptions
    tol: float = math.nan
    evaluations: int = 0
    starts: int = 0
    local_points: int = 0


def _round(s: _Search, found: list[tuple[float, np.ndarray]], rng: np.random.Generator
           ) -> tuple[list[tuple[float, np.ndarray]], np.ndarray, np.ndarray]:
    """One round: the points of the box and about the points ``found`` so far, IPOPT from
    the lowest rising ones and from points near the origin, the local search from the
    lowest few.  Returns the rising points of the round (lowest first), and W and the
    load at its points."""
    o, half = s.options, s.bounds[1:, 1]
    points = np.hstack([_points(s.bounds, s.scales, o, rng),
                        _revisits(found, s.bounds, o.evaluations // 2, rng)])
    W, W_dot, load = (np.array(v).ravel() for v in s.search.map(points.shape[1])(points))
    s.evaluations += points.shape[1]
    if math.isnan(s.tol):
        s.tol = 1e-9 * (1.0 + float(np.nanmedian(np.abs(W_dot))))
    rising = np.isfinite(W) & ~(W_dot <= s.tol) & (W >= s.claim.floor)
    order = np.argsort(np.where(rising, W, np.inf))[:o.starts if rising.any() else 0]
    near = [np.concatenate([[s.claim.span * rng.random()], 0.02 * half * rng.standard_normal(
        len(half))]) for _ in range(o.starts)]
    new = [(float(W[k]), points[:, k]) for k in order[:1]]
    new += [r for r in (_descend(s.solver, s.search, x0, s.bounds, s.claim.floor, s.tol)
                        for x0 in [*points[:, order].T, *near]) if r is not None]
    new.sort(key=lambda r: r[0])
    s.starts += len(order) + len(near)
    s.local_points += min(len(new), _BASINS) * o.local_rounds * _LOCAL * _RAY_POINTS
    # then around the lowest few: W_dot jumps where a wheel saturates and the anti-windup
    # holds the integrators, where IPOPT stalls
    new = [_local(s.search, z, value, s.bounds, s.claim.floor, s.tol, o.local_rounds, rng)
           for value, z in new[:_BASINS]]
    return sorted(new, key=lambda r: r[0]), W, load


def _chain(s: _Search, face_min: float, seed: list[int]) -> dict:
    """Rounds from the seed sequence ``seed`` (round k from (*seed, k)), each revisiting
    the points found by the ones before, until ``quiet`` in a row find no rising point
    below c (1 - tolerance), the rounds run out, or c falls to SET floors (no set)."""
    o = s.options
    found, history, quiet, values, level = [], [], 0, [], face_min
    while quiet < o.quiet and len(history) < o.max_rounds and level > SET * s.claim.floor:
        new, W, load = _round(s, found, np.random.default_rng([*seed, len(history)]))
        quiet = 0 if new and new[0][0] < level * (1 - o.tolerance) else quiet + 1
        found = sorted(found + new, key=lambda r: r[0])[:_KEPT]
        level = min([level, *(v for v, _ in new)])
        history.append(level)
        values.append((W, load))
    return {"level": level, "converged": quiet >= o.quiet, "history": history,
            "found": found, "values": values}


def claim_search(controller: Controller, claim: RegionClaim, p: np.ndarray | None = None
                 ) -> tuple[ca.Function, np.ndarray]:
    """The claim's search function (:func:`search_function`) and its box.

    Parameters
    ----------
    controller : Controller
        The controller that declares the claim.
    claim : RegionClaim
        The claim.
    p : array, optional
        The controller's parameters; default its defaults on the paper's robot (the
        plant the model itself under the claim's limits).

    Returns
    -------
    (casadi.Function, array (d, 2))
        z -> (W, W_dot, load), and the box [lo, hi] of z: t over [0, span], the rest
        the claim's half widths about zero.
    """
    p = controller.param_vector() if p is None else np.asarray(p, dtype=float)
    p_plant = plant_vector(p[:5], 0.0, (claim.tau_max, claim.tau_max))
    names = search_coordinates(controller)
    if len(claim.half_widths) != len(names) - 1:
        raise ParameterError(f"region claim `{claim.id}`: `half_widths` must give "
                             f"{len(names) - 1} values ({', '.join(names[1:])}), got "
                             f"{len(claim.half_widths)}")
    half = np.asarray(claim.half_widths, dtype=float)
    bounds = np.column_stack([np.concatenate([[0.0], -half]),
                              np.concatenate([[claim.span], half])])
    return search_function(controller, claim, p, p_plant), bounds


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
        ``level`` c [m^2], the least over the chains' rounds; ``converged``: every
        chain's last ``quiet`` rounds found nothing below its c (1 - ``tolerance``) and
        the chains' levels agree within it; ``chains`` (each one's ``level``,
        ``converged`` and ``history``, c after each round), ``rounds`` in all;
        ``bound``: ``"search"`` (a point with W_dot > 0 just above c, ``worst``) or
        ``"box"`` (the box's faces: ``face_min``); ``worst`` (coordinate ->
        value), ``worst_W``, ``worst_W_dot`` [m^2/s]; ``face_min``; ``peak_load`` (the
        largest demand |tau_i| / tau_max at the points evaluated inside the set); the
        effort over all rounds (``evaluations``, ``starts`` of IPOPT, ``local_points``)
        and the ``floor``.
    """
    options = options or RegionOptions()
    search, bounds = claim_search(controller, claim, p)
    names = search_coordinates(controller)
    face_min, face_z = _least_on_faces(search, bounds)
    s = _Search(search, _solver(search, len(bounds), constrained=True), bounds,
                _shape(search, bounds, face_min), claim, options)
    chains = [_chain(s, face_min, [options.seed, k]) for k in range(options.chains)]
    level = min(c["level"] for c in chains)
    found = sorted((r for c in chains for r in c["found"]), key=lambda r: r[0])
    values = [x for c in chains for x in c["values"]]  # none if the faces give no set
    W, load = (np.concatenate([x[k] for x in values] or [np.zeros(0)]) for k in (0, 1))
    inside = W < level
    best, best_z = found[0] if found else (math.inf, None)
    agree = max(c["level"] for c in chains) * (1 - options.tolerance) <= level
    return {
        "level": level, "bound": "search" if best <= face_min else "box",
        "converged": agree and all(c["converged"] for c in chains),
        "chains": [{k: c[k] for k in ("level", "converged", "history")} for c in chains],
        "rounds": sum(len(c["history"]) for c in chains), "quiet": options.quiet,
        "tolerance": options.tolerance,
        "floor": claim.floor, "face_min": face_min,
        "worst": None if best_z is None else dict(zip(names, map(float, best_z),
                                                      strict=True)),
        "worst_W": best, "worst_W_dot": None if best_z is None else float(search(best_z)[1]),
        "face_point": dict(zip(names, map(float, face_z), strict=True)),
        "peak_load": float(np.max(load[inside])) if inside.any() else None,
        "inside": int(inside.sum()), "evaluations": s.evaluations, "starts": s.starts,
        "local_points": s.local_points, "faces": 2 * (len(bounds) - 1),
        "rate_tolerance": s.tol,
    }
