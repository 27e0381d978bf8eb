"""A certified level of a region claim with a quadratic form: Q(f) proven negative
definite on the hull of {W <= c} by branch-and-bound in ball arithmetic, not a search.

A claim that declares its rate as a quadratic form (:attr:`RegionClaim.quadratic`:
W_dot = phi^T Q(f) phi + R where the wheels are within their limits and the integrators
run, proven exactly by :func:`dcl_sym.verify.region_claims.quadratic_identity`) has the
quadratic side of a level c certified when, on {W <= c} and over the period of the
reference:

1. **R <= 0.**  W >= w |S|^2 / 2, so |S_i| <= s_c = sqrt(2 c / w), and R <= 0 wherever
   g <= tanh(kappa |S_i|) / (kappa |S_i|) (even and falling in |S_i|): Q is taken at
   g_c = tanh(kappa s_c) / (kappa s_c), rounded down (:func:`least_ratio`).
2. **Q(f) negative definite** on a box F_c of the free variables f = (x_bar_e, y_e,
   theta_e, omega_c, v_r) (:func:`level_box`): the first three over a box on each face
   of which V1 > c is proven in balls (W >= V1, so the component of {W <= c} that holds
   the origin lies inside), omega_c and v_r as *independent* variables over their
   enclosures along the period (the form's ``bind``, in balls over
   :attr:`LevelOptions.times` sub-intervals of t and the box of (y_e, theta_e)).
   Decided by :func:`definite_bnb`: a box closes when -C - (r + lambda) I is proven
   positive definite by a Cholesky in balls (every pivot's lower bound > 0), C the
   centre and r >= ||D||_2 (the lesser of the Frobenius norm and the largest row sum) of
   the radius D of Q's enclosure, entry by entry the narrower of the natural and the
   mean-value enclosure (with the AD Jacobian of Q's entries); else it is split along the
   coordinate with the largest share of the width.  Each leaf records its lambda:
   lambda_max(Q) <= -lambda there.

Then wherever the wheels are within their limits and the integrators run, W_dot = phi^T
Q phi + R <= -lambda |phi|^2 on {W <= c} (lambda the least of the leaves'); W_dot = 0
only where phi = 0 (the observer leaves the estimate error tau_tilde_d free); on every
smaller level too (g_c bounds the ratio for every smaller |S_i|, and F_c holds the
smaller set).  What is not certified here: that {W <= c} keeps the wheels within their
limits with alpha = 1 (natural and mean-value enclosures of the torque law, over t and
the 9 errors, are too wide: on the hull of {W <= 0.003} over 0.05 s of t the torque
samples within [11, 34] N m, its enclosure is [-112, 157] N m, and that of its
derivative in y_e 12,000 against 30 sampled); :mod:`dcl_sym.verify.region_torque`
decides it in affine forms over the ball, at a level not above this one.  The level
is the largest c of a bisection (:func:`certified_level`) at which the
branch-and-bound closes within its effort; the certificate (:func:`level_certificate`)
holds the hulls, every leaf and the CasADi functions, serialized, and
:func:`recheck_level` re-checks it.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..controllers import Controller
from ..controllers.layout import SIGNALS
from ..core import symbols as sym
from ..core.checks import RegionClaim
from ..core.reference import REFERENCES, reference_signals
from ..errors import ParameterError
from .ball import BallFunction, arb_module, box_balls, interval, lower, upper
from .engine import check_levels
from .region_bnb import tree_leaves

__all__ = ["FORMAT", "LevelOptions", "certified_level", "definite_bnb", "least_ratio",
           "level_box", "level_certificate", "quadratic_functions", "recheck_level"]

#: The level certificate's format.
FORMAT = "dcl_sym region level certificate 1"


@dataclass(frozen=True)
class LevelOptions:
    """The certified level's effort.

    Parameters
    ----------
    high : float
        The bisection's upper end [m^2] (> 0), tried first: the level is sought in (0,
        high].
    bisections : int
        Steps of the bisection, >= 1.
    times : int
        Sub-intervals of the period for the hulls of omega_c and v_r, >= 1.
    quadratic_boxes : int
        Boxes the branch-and-bound on Q evaluates at most at one level, >= 1.
    torque_levels : tuple of float
        The levels [m^2] (each > 0) at which the torque side
        (:func:`dcl_sym.verify.region_torque.torque_level`) is tried, from the largest
        down, those above Q's certified level left out: the first proven is the claim's
        level.  The default is what ``make verify`` affords (0.4 s of CPU; 0.004 takes
        3.5 s, 0.005 11 s).
    torque_slices : int
        The slices of the period the torque side starts with, >= 1.
    torque_evaluations : int
        The affine evaluations the torque side may spend at one level, >= 1.
    """

    high: float = 0.04
    bisections: int = 3
    times: int = 64
    quadratic_boxes: int = 1200
    torque_levels: tuple[float, ...] = (0.003,)
    torque_slices: int = 1024
    torque_evaluations: int = 2000

    def __post_init__(self) -> None:
        check_levels("torque_levels", self.torque_levels)
        for name in ("bisections", "times", "quadratic_boxes", "torque_slices",
                     "torque_evaluations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ParameterError(f"`{name}` must be an integer >= 1, got {value!r}")
        if not (isinstance(self.high, (int, float)) and math.isfinite(self.high)
                and self.high > 0):
            raise ParameterError(f"`high` must be a finite number > 0, got {self.high!r}")


def _arb() -> Any:
    return arb_module().arb


#: The lower bound of tanh(kappa S_i) / (kappa S_i) Q is written with (an input of Q).
_G = ca.SX.sym("g")


def quadratic_functions(controller: Controller, claim: RegionClaim) -> dict[str, Any]:
    """The functions the quadratic side of the certificate is decided on, at the
    controller's default gains.

    Parameters
    ----------
    controller : Controller
        The controller that declares the claim.
    claim : RegionClaim
        The claim, with its quadratic form (:attr:`RegionClaim.quadratic`).

    Returns
    -------
    dict
        ``Q``: (f (5,), g) -> (vec Q (49,), d vec Q / df (49, 5)); ``part``: (x_bar_e,
        y_e, theta_e) -> V1; ``hull``: (t, y_e, theta_e) -> (omega_c, v_r) along the
        claim's reference; ``w``, ``kappa`` (floats); ``names`` of f.
    """
    form = claim.quadratic(_G)
    p = ca.DM(controller.param_vector())
    values = [ca.substitute(form[k], controller.p, p) for k in ("Q", "part", "bind", "kappa")]
    Q, part, bind, kappa = values
    free = form["free"]
    q = ca.vec(Q)
    t, signals = reference_signals(REFERENCES[claim.reference])
    bound = ca.substitute(bind[3:5], sym.nu_r, signals[SIGNALS["nu_r"]])
    # bind's free variables: y_e, theta_e (free[1:3]) and t
    return {"Q": ca.Function("Q", [free, _G], [q, ca.jacobian(q, free)], ["f", "g"],
                             ["Q", "dQ_df"]),
            "part": ca.Function("V1", [free[0:3]], [part], ["f"], ["V1"]),
            "hull": ca.Function("hull", [t, free[1:3]], [bound], ["t", "f"], ["omega_v"]),
            "w": float(form["w"]), "kappa": float(kappa),
            "names": tuple(str(v) for v in ca.vertsplit(free))}


def least_ratio(c: float, w: float, kappa: float) -> float:
    """g_c, a double <= tanh(kappa s) / (kappa s) at s = sqrt(2 c / w) (proven in
    balls): R <= 0 on {W <= c} with Q taken at it.

    Parameters
    ----------
    c : float
        The level [m^2], > 0.
    w : float
        The weight of V3 in W (W >= w |S|^2 / 2).
    kappa : float
        The gain of R's tanh [s/m].

    Returns
    -------
    float
    """
    arb = _arb()
    s = (2 * arb(c) / arb(w)).sqrt() * arb(kappa)
    return lower(s.tanh() / s)


def _failing_face(part: BallFunction, box: np.ndarray, c: float) -> tuple[int, int] | None:
    """The first face (coordinate, side: 0 low, 1 high) of the box's first three
    coordinates on which V1 is not proven above c in balls; None when it is on all."""
    for j in range(3):
        for side in (0, 1):
            face = box[:3].copy()
            face[j] = (box[j, side], box[j, side])
            if not lower(part(box_balls(face))[0][0]) > c:
                return j, side
    return None


def _hulls(hull: BallFunction, box: np.ndarray, span: float, times: int) -> list[list[Any]]:
    """The balls of (omega_c, v_r) over (y_e, theta_e) in ``box[1:3]``, one pair per
    sub-interval of ``times`` equal ones of [0, span]."""
    edges = np.linspace(0.0, span, times + 1)
    return [hull([interval(lo, hi)], box_balls(box[1:3]))[0]
            for lo, hi in zip(edges[:-1], edges[1:], strict=True)]


def level_box(functions: dict, claim: RegionClaim, c: float, times: int
              ) -> np.ndarray:
    """F_c, (5, 2): the box of f = (x_bar_e, y_e, theta_e, omega_c, v_r) that holds
    {V1 <= c}'s component of the origin (V1 > c on each face of its first three, proven
    in balls) and omega_c, v_r over the period (in balls, ``times`` sub-intervals of t).

    Parameters
    ----------
    functions : dict
        :func:`quadratic_functions`.
    claim : RegionClaim
        The claim (its half widths bound the search for the faces, its span the period).
    c : float
        The level [m^2].
    times : int
        Sub-intervals of [0, span].

    Returns
    -------
    array (5, 2)
        [lo, hi] per coordinate of f [m, m, rad, rad/s, m/s].

    Raises
    ------
    ParameterError
        When V1 does not exceed c on a face of the claim's own box (no set there).
    """
    part, hull = BallFunction(functions["part"]), BallFunction(functions["hull"])
    half = np.asarray(claim.half_widths[:3], dtype=float)
    box = np.zeros((3, 2))
    for j in range(3):  # the least radius with the term above c, from a float search
        grid = np.linspace(0.0, half[j], 2049)[1:]
        points = np.zeros((3, grid.size))
        points[j] = grid
        above = np.nonzero(np.array(functions["part"](points)).ravel() > c * (1 + 1e-6))[0]
        if not above.size:
            raise ParameterError(f"region claim `{claim.id}`: V1 does not exceed the level "
                                 f"{c:g} along {functions['names'][j]} within its half "
                                 f"width {half[j]:g}")
        box[j] = (-grid[above[0]], grid[above[0]])
    face = _failing_face(part, box, c)
    if face is not None:
        j, side = face
        raise ParameterError(f"region claim `{claim.id}`: V1 is not proven above "
                             f"{c:g} on the face {functions['names'][j]} = "
                             f"{box[j, side]:g}")
    ranges = None
    for omega_v in _hulls(hull, box, claim.span, times):
        ranges = omega_v if ranges is None else [a.union(b) for a, b in
                                                 zip(ranges, omega_v, strict=True)]
    extra = np.array([[lower(b), upper(b)] for b in ranges])
    return np.vstack([box, extra])


def _entries(Q_b: BallFunction, box: np.ndarray, g: float
             ) -> tuple[np.ndarray, Any, np.ndarray, np.ndarray]:
    """(centre matrix C (7, 7) of doubles, r >= ||D||_2 of the radius matrix D (arb: the
    lesser of its Frobenius norm and its largest row sum), the coordinates' shares of the
    width, Q at the box's centre in floating point): Q over the box lies in C +- D entry
    by entry, each entry the narrower of its natural and its mean-value enclosure."""
    arb = _arb()
    centre = [float(v) for v in box.mean(axis=1)]
    natural, J = Q_b(box_balls(box), [g])
    at_centre, _ = Q_b(centre, [g])
    n = int(round(math.sqrt(len(natural))))
    d = len(centre)
    steps = [b - arb(m) for b, m in zip(box_balls(box), centre, strict=True)]
    C = np.zeros((n, n))
    frobenius, rows = arb(0), [arb(0)] * n
    share = np.zeros(d)
    for k in range(n * n):
        form = at_centre[k] + sum((J[k + n * n * j] * steps[j] for j in range(d)), arb(0))
        lo = max(lower(natural[k]), lower(form))
        hi = min(upper(natural[k]), upper(form))
        mid = (lo + hi) / 2
        C[k % n, k // n] = mid
        gap = (arb(hi) - arb(mid)).union(arb(mid) - arb(lo))  # >= both
        frobenius += gap * gap
        rows[k % n] += gap
        share += np.array([upper(abs(J[k + n * n * j])) for j in range(d)]) * (
            box[:, 1] - box[:, 0])
    # ||D||_2 <= ||D||_F, and <= sqrt(||D||_1 ||D||_inf), its largest row sum (D symmetric)
    at = np.array([float(v.mid()) for v in at_centre]).reshape(n, n).T
    return C, min(frobenius.sqrt(), max(rows, key=upper), key=upper), share, at


def _cholesky_positive(A: list[list[Any]]) -> bool:
    """A (symmetric, arb) proven positive definite: every pivot of its Cholesky
    factorization in balls has a lower bound > 0."""
    n = len(A)
    L = [[_arb()(0)] * n for _ in range(n)]
    for j in range(n):
        pivot = A[j][j] - sum((L[j][k] * L[j][k] for k in range(j)), _arb()(0))
        if not pivot > 0:
            return False
        L[j][j] = pivot.sqrt()
        for i in range(j + 1, n):
            L[i][j] = (A[i][j] - sum((L[i][k] * L[j][k] for k in range(j)), _arb()(0))) \
                / L[j][j]
    return True


def _definite_leaf(Q_b: BallFunction, box: np.ndarray, g: float
                   ) -> tuple[float | None, np.ndarray, bool]:
    """(lambda, shares, indefinite): lambda > 0 with lambda_max(Q) <= -lambda on the box,
    proven (a Cholesky of -C - (r + lambda) I in balls), or None; the shares choose the
    split; ``indefinite``: Q at the box's centre has an eigenvalue >= 0 (in floating
    point: no box holding the centre can close)."""
    C, r, share, at = _entries(Q_b, box, g)
    n = len(C)
    if np.linalg.eigvalsh((at + at.T) / 2).max() >= 0:
        return None, share, True
    estimate = -float(np.linalg.eigvalsh((C + C.T) / 2).max()) - upper(r)
    if not estimate > 0:
        return None, share, False
    arb = _arb()
    bound = 0.9 * estimate
    A = [[-arb(C[i, j]) - (r + arb(bound) if i == j else 0) for j in range(n)]
         for i in range(n)]
    return (bound if _cholesky_positive(A) else None), share, False


def definite_bnb(functions: dict, box: np.ndarray, g: float, max_boxes: int) -> dict:
    """Prove Q(f, g) negative definite on the box by branch-and-bound (the module doc,
    2.), the widest open box first.

    Parameters
    ----------
    functions : dict
        :func:`quadratic_functions`.
    box : array (5, 2)
        F_c (:func:`level_box`).
    g : float
        The lower bound of tanh(kappa S_i) / (kappa S_i) Q is taken at
        (:func:`least_ratio`).
    max_boxes : int
        Boxes evaluated at most.

    Returns
    -------
    dict
        ``status`` (proven; open: the effort ran out; indefinite: Q has an eigenvalue
        >= 0 at ``point``, f being a point of F_c, not necessarily one the loop
        reaches), ``tree`` (nodes ``{"box", "split", "children"}``, leaves ``{"box",
        "reason": "definite" or "open", "bound": lambda}``), ``boxes`` evaluated,
        ``leaves`` and ``bound`` (the least lambda of the leaves when proven).
    """
    Q_b = BallFunction(functions["Q"])
    root: dict = {"box": np.asarray(box).tolist()}
    widths = np.maximum(np.asarray(box)[:, 1] - np.asarray(box)[:, 0], 1e-300)
    queue: list = [(0.0, 0, root)]
    boxes, counter, point = 0, 0, None
    while queue and boxes < max_boxes and point is None:
        _, _, node = heapq.heappop(queue)
        part = np.array(node["box"])
        boxes += 1
        bound, share, indefinite = _definite_leaf(Q_b, part, g)
        if bound is not None:
            node.update(reason="definite", bound=bound)
            continue
        if indefinite:
            point = part.mean(axis=1).tolist()
        node.update(reason="open", bound=None)
        if indefinite or not np.any(share > 0):
            continue
        k = int(np.argmax(share))
        at = float(part[k].mean())
        node.pop("reason"), node.pop("bound")
        node.update(split=[k, at], children=[])
        for lo, hi in ((part[k, 0], at), (at, part[k, 1])):
            child = part.copy()
            child[k] = (lo, hi)
            node["children"].append({"box": child.tolist()})
            counter += 1
            heapq.heappush(queue, (-float(np.max((child[:, 1] - child[:, 0]) / widths)),
                                   counter, node["children"][-1]))
    for _, _, node in queue:
        node.update(reason="open", bound=None)
    leaves = list(tree_leaves(root))
    opened = sum(leaf["reason"] == "open" for leaf in leaves)
    status = "indefinite" if point is not None else "open" if opened else "proven"
    return {"status": status, "tree": root, "boxes": boxes, "leaves": len(leaves),
            "point": point,
            "bound": min(leaf["bound"] for leaf in leaves) if status == "proven" else None}


def certified_level(controller: Controller, claim: RegionClaim,
                    options: LevelOptions | None = None) -> dict:
    """The largest level c of a bisection on (0, ``high``] at which Q is proven negative
    definite on F_c (:func:`level_box`, :func:`definite_bnb`), with its certificate.

    Parameters
    ----------
    controller : Controller
        The controller that declares the claim.
    claim : RegionClaim
        The claim; it must declare a quadratic form.
    options : LevelOptions, optional
        The effort (default: the defaults).

    Returns
    -------
    dict
        ``level`` (c [m^2], or None when no level of the bisection closed), ``bound``
        (lambda [1/s]: W_dot <= -lambda |phi|^2 on {W <= c} where the wheels are within
        their limits and the integrators run), ``g``, ``box`` (F_c, rows named by
        ``names``), ``boxes`` (evaluated at c), ``leaves``, ``tried`` (each level tried:
        ``[c, status, boxes]``) and ``certificate`` (:func:`level_certificate`; None
        without a level).
    """
    options = options or LevelOptions()
    if claim.quadratic is None:
        raise ParameterError(f"region claim `{claim.id}`: a certified level needs the "
                             "claim's quadratic form (`quadratic`), got None")
    functions = quadratic_functions(controller, claim)
    low, high, best, tried = 0.0, float(options.high), None, []
    c = high
    for _ in range(options.bisections):  # ``high`` first: a proof there ends it
        box = level_box(functions, claim, c, options.times)
        g = least_ratio(c, functions["w"], functions["kappa"])
        found = definite_bnb(functions, box, g, options.quadratic_boxes)
        tried.append([c, found["status"], found["boxes"]])
        if found["status"] == "proven":
            best, low = (c, g, box, found), c
            if c == options.high:
                break
        else:
            high = c
        c = (low + high) / 2
    if best is None:
        return {"level": None, "bound": None, "g": None, "box": None, "boxes": None,
                "leaves": None, "names": functions["names"], "tried": tried,
                "certificate": None}
    c, g, box, found = best
    return {"level": c, "bound": found["bound"], "g": g, "box": box.tolist(),
            "boxes": found["boxes"], "leaves": found["leaves"], "names": functions["names"],
            "tried": tried,
            "certificate": level_certificate(functions, claim, c, g, options.times, found)}


def level_certificate(functions: dict, claim: RegionClaim, c: float, g: float, times: int,
                      found: dict) -> dict:
    """The certificate of a level (JSON-ready): the level, g and the constants it rests
    on (w, kappa), the period and its ``times`` sub-intervals, the serialized functions
    (``Q``, ``part`` V1, ``hull`` of omega_c and v_r) and the split tree of F_c with each
    leaf's lambda.  Re-checked by :func:`recheck_level` (and in the tests by an
    independent checker).

    Parameters
    ----------
    functions : dict
        :func:`quadratic_functions`.
    claim : RegionClaim
        The claim.
    c, g : float
        The level [m^2] and the g Q was proven at.
    times : int
        The period's sub-intervals of the hull.
    found : dict
        :func:`definite_bnb`'s result at c (proven).

    Returns
    -------
    dict
    """
    return {"format": FORMAT, "claim": claim.id, "level": c, "g": g, "w": functions["w"],
            "kappa": functions["kappa"], "span": claim.span, "times": times,
            "names": list(functions["names"]),
            "functions": {k: functions[k].serialize() for k in ("Q", "part", "hull")},
            "tree": found["tree"]}


def recheck_level(cert: dict, span: float) -> bool:
    """Re-check a level certificate (:func:`level_certificate`): its period the claim's
    ``span`` [s], g <= g_c at its level, V1 > c on each face of F_c's first three
    coordinates, the hull of omega_c and v_r inside F_c over the period, the children of
    every node splitting it exactly and every leaf proven negative definite with its
    lambda.  False at the first that does not hold.

    Parameters
    ----------
    cert : dict
        The certificate (:func:`level_certificate`, or its JSON read back).
    span : float
        The claim's period [s].

    Returns
    -------
    bool
    """
    if cert.get("span") != span:
        return False
    try:
        functions = {k: ca.Function.deserialize(v) for k, v in cert["functions"].items()}
        c, g, tree = float(cert["level"]), float(cert["g"]), cert["tree"]
        box = np.array(tree["box"], dtype=float)
    except (KeyError, TypeError, ValueError, RuntimeError):
        return False
    if cert.get("format") != FORMAT or g > least_ratio(c, cert["w"], cert["kappa"]):
        return False
    part, hull = BallFunction(functions["part"]), BallFunction(functions["hull"])
    if _failing_face(part, box, c) is not None:
        return False
    for omega_v in _hulls(hull, box, float(cert["span"]), int(cert["times"])):
        if not all(box[3 + k, 0] <= lower(b) and upper(b) <= box[3 + k, 1]
                   for k, b in enumerate(omega_v)):
            return False
    Q_b = BallFunction(functions["Q"])
    stack = [tree]
    while stack:
        node = stack.pop()
        if "children" in node:
            k, at = node["split"]
            if len(node["children"]) != 2:
                return False
            whole, (a, b) = node["box"], (child["box"] for child in node["children"])
            rest = all(a[j] == whole[j] == b[j] for j in range(len(whole)) if j != k)
            if not (rest and a[k] == [whole[k][0], at] and b[k] == [at, whole[k][1]]):
                return False
            stack.extend(node["children"])
        elif node.get("reason") != "definite" or not _holds(Q_b, node, g):
            return False
    return True


def _holds(Q_b: BallFunction, leaf: dict, g: float) -> bool:
    """A leaf's lambda re-proven: -C - (r + lambda) I positive definite in balls."""
    C, r, *_ = _entries(Q_b, np.array(leaf["box"], dtype=float), g)
    arb = _arb()
    shift = r + arb(float(leaf["bound"]))
    return float(leaf["bound"]) > 0 and _cholesky_positive(
        [[-arb(C[i, j]) - (shift if i == j else 0) for j in range(len(C))]
         for i in range(len(C))])
