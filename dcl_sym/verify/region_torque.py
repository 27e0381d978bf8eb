"""The torque side of a region claim's level: on {W <= c} and over the period of the
reference, both wheels' demand h_i = |tau_i| + |dm_i/dt| / k stays below tau_max,
proven in affine arithmetic by branch-and-bound.

Where h_i < tau_max for both wheels, every term of the anti-windup rule's
Phi(alpha) = sum_i max(a_i + alpha g_i + k m_i, 0) is 0 at alpha = 1 (dm_i/dt <= |dm_i/dt|
< k (tau_max - |tau_i|) = -k m_i), so its largest minimizer is alpha = 1: the integrators
run and the plant gets the demand itself (:mod:`dcl_sym.controllers.anti_windup`; k =
:data:`dcl_sym.controllers.anti_windup.BOUNDARY_RATE`, dm_i/dt = sign(tau_i) dtau_i/dt
along the law's own loop).  With the quadratic side
(:mod:`dcl_sym.verify.region_level`) that gives W_dot <= -lambda |phi|^2 on {W <= c}.

**The coordinates.**  The claim's quadratic form declares its normalized coordinates xi
(``normalized``: the errors as the image of the unit ball |xi| <= 1, W = c |xi|^2), so
h_i(t, xi) is one SX function of the reference's time and xi
(:func:`torque_functions`): the reference's signals and their rates (the jerk of nu_r
included) are functions of t, the loop's rates those of the error dynamics (5) and the
plant's model, the integrators' rates those of the law.

**The branch-and-bound** (:func:`torque_bnb`) covers the period by slices of t and the
ball by cells: a cell is the whole ball (xi in the unit ball: 9 ball symbols) or a
square of (xi_1, xi_2) (y_e and the heading's coordinate, the two that omega_c moves
with) with the other seven in the ball of radius sqrt(1 - d^2), d the square's least
distance from 0 (a superset of the ball's part over the square; squares outside the
disk are dropped).  t is one more noise symbol, in a box.  The open pieces are
evaluated a round at a time, one batch of affine forms per kind of cell.  The map's constants are
doubles, so the demand is evaluated at c (1 + 2^-30): the image of the ball then holds
{W <= c}.  A (slice, cell) closes when
the upper bounds of h_i from the affine forms (:mod:`dcl_sym.verify.affine`) are both <
tau_max; otherwise it is split: in t while the slice is wider than span / 256 or when
the same cell at the slice's middle time closes, else the cell (the ball into the four
quadrants' squares of [-1, 1]^2, a square into four).  A piece with an undecided
if_else (none in the paper's law) does not close.

:func:`torque_level` tries the levels of :class:`dcl_sym.verify.region_level.LevelOptions`
from the largest down (those above Q's certified level left out), and the first proven
is the claim's level (:mod:`dcl_sym.verify.region_claims`).  :func:`torque_certificate`
writes what :func:`recheck_torque` (the verify cache, before it uses a stored result) and
an independent checker (the tests' ``check_torque``, with an affine evaluator of its
own) re-evaluate.
"""

from __future__ import annotations

import bisect
import math
from typing import Any

import casadi as ca
import numpy as np

from ..controllers import Controller
from ..controllers.anti_windup import BOUNDARY_RATE
from ..controllers.closed_loop import applied_torque, plant_vector
from ..controllers.layout import PLANT_PARAMS, SIGNALS
from ..core import symbols as sym
from ..core.checks import RegionClaim
from ..core.model import BODY_FRAME, plant_acceleration
from ..core.reference import REFERENCES, reference_signals
from ..core.tracking import error_dynamics
from ..errors import ParameterError
from .affine import Affine, AffineFunction
from .region_level import LevelOptions

__all__ = ["FORMAT", "recheck_torque", "torque_bnb", "torque_certificate", "torque_functions",
           "torque_level"]

#: The depth to which CasADi merges identical subexpressions while the demand is built
#: (the law's identically zero A - A terms of two separate nodes become x - x = 0); the
#: rest are merged by common-subexpression elimination (``casadi.cse``).
_DEPTH = 20
#: Noise symbols: 9 coordinates and t.
_SYMBOLS = 10
#: A slice wider than span / _WIDE is split in t without trying the cells.
_WIDE = 256
#: The relative margin on c that covers the rounding of the map's constants.
_MARGIN = 2.0 ** -30


def torque_functions(controller: Controller, claim: RegionClaim) -> ca.Function:
    """(t, xi, c) -> (tau (2,), dtau/dt (2,)) [N m, N m/s] at the controller's default
    gains, the claim's disturbance and the plant of its limits.

    Parameters
    ----------
    controller : Controller
        The controller that declares the claim.
    claim : RegionClaim
        The claim, with a quadratic form that declares ``normalized`` coordinates.

    Returns
    -------
    casadi.Function
        ``torque_demand``: t [s] (the reference's time), xi (9,) in the unit ball, c
        [m^2] the level -> the demand tau and its rate along the law's own loop (the
        integrators running).
    """
    if claim.quadratic is None:
        raise ParameterError(f"region claim `{claim.id}`: the torque side needs the "
                             "claim's quadratic form (`quadratic`), got None")
    xi, level, errors = claim.quadratic(ca.SX.sym("g"))["normalized"]
    p = ca.DM(controller.param_vector())
    p_plant = plant_vector(np.asarray(p).ravel()[:5], 0.0, (claim.tau_max,) * 2)
    tau_d = ca.DM(np.asarray(claim.tau_d, dtype=float))
    laws = controller.built
    tau, xc_dot, nu_c = (ca.substitute(e, controller.p, p)
                         for e in (laws.tau, laws.xc_dot, laws.nu_c))
    robot = ca.vertcat(*(sym.ROBOT_SYMBOLS[k] for k in PLANT_PARAMS.block("robot").components))
    nu_dot = ca.substitute(
        plant_acceleration(BODY_FRAME, sym.nu, applied_torque(tau, ca.DM(p_plant)), tau_d),
        robot, ca.DM(p_plant[PLANT_PARAMS["robot"]]))
    # the rate of tau along the loop, the reference's signals moving at their own rates
    jerk = ca.SX.sym("nu_r_dddot", 2)
    xc = controller.state_symbols
    others = ca.vertcat(sym.nu_r, sym.nu_r_dot, sym.nu_r_ddot, sym.q_e, sym.nu)
    rates = ca.vertcat(sym.nu_r_dot, sym.nu_r_ddot, jerk,
                       error_dynamics(sym.q_e, sym.nu, sym.nu_r), nu_dot)
    rate = ca.jtimes(tau, ca.vertcat(xc, others), ca.vertcat(xc_dot, rates))
    # the errors in xi: nu = nu_c - e_nu, xc = origin + (int e_nu, tau_tilde_d)
    t, signals = reference_signals(REFERENCES[claim.reference])
    reference = ca.vertcat(signals[SIGNALS.through("nu_r", "nu_r_ddot")],
                           ca.jacobian(signals[SIGNALS["nu_r_ddot"]], t))
    errors = ca.substitute(ca.substitute(errors, controller.p, p), sym.nu_r,
                           signals[SIGNALS["nu_r"]])
    origin = ca.substitute(claim.origin(), sym.tau_d, tau_d)
    known = ca.vertcat(sym.nu_r, sym.nu_r_dot, sym.nu_r_ddot, jerk, sym.q_e, xc)
    point = ca.vertcat(reference, errors[0:3], errors[5:] + origin)
    nu = ca.substitute(nu_c, known, point) - errors[3:5]
    tau, rate = ca.substitute([tau, rate], [known, sym.nu], [point, nu])
    built = ca.Function("torque_demand_built", [t, xi, level], [tau, rate])
    depth = ca.SX.get_max_depth()
    ca.SX.set_max_depth(_DEPTH)
    try:
        t_, xi_, c_ = ca.SX.sym("t"), ca.SX.sym("xi", 9), ca.SX.sym("c")
        # the identical subexpressions of the law's separate substitutions made one node
        # each (1,405 instructions -> 772; the same values, bit for bit)
        return ca.Function("torque_demand", [t_, xi_, c_], ca.cse(built(t_, xi_, c_)),
                           ["t", "xi", "c"], ["tau", "tau_dot"])
    finally:
        ca.SX.set_max_depth(depth)


def _cell_forms(cells: list[tuple | None], ball: int) -> list[Affine]:
    """xi's forms on cells of one kind (see the module doc), a row each: the whole ball
    (``ball`` 9, the cells None) or squares inside the disk (``ball`` 7)."""
    if ball == 9:
        return [Affine.symbol(j, _SYMBOLS, ball) for j in range(9)]
    boxes = np.array(cells, dtype=float)  # (B, 2, 2)
    # rho^2 >= 1 - d^2: from a lower bound of d^2, the subtraction's rounding (<= 2^-53,
    # the result <= 1) and the root's covered
    rho = np.nextafter(np.sqrt(np.minimum(1.0 - _nearest(boxes) + 2.0 ** -52, 1.0)), np.inf)
    rest = [Affine.symbol(j, _SYMBOLS, ball, 0.0, rho) for j in range(7)]
    squares = [Affine.interval(boxes[:, j, 0], boxes[:, j, 1], 7 + j, _SYMBOLS, ball)
               for j in range(2)]
    return [rest[0], *squares, *rest[1:]]


def _nearest(boxes: np.ndarray) -> np.ndarray:
    """Lower bounds of d^2, d a square's least distance from 0 (boxes (B, 2, 2)): the
    squares' and the sum's roundings (each within 2^-53 relative of a sum of nonnegative
    terms) taken off."""
    low, high = boxes[..., 0], boxes[..., 1]
    squares = np.where((low <= 0) & (high >= 0), 0.0, np.minimum(low * low, high * high))
    return squares.sum(axis=-1) * (1 - 2.0 ** -50)


def _inside(cell: tuple) -> bool:
    """Whether a square may meet the unit disk (d^2 < 1 by :func:`_nearest`: a square
    left out lies outside the disk but for a point of its boundary, which a neighbour
    nearer 0 holds)."""
    return bool(_nearest(np.array([cell], dtype=float))[0] < 1.0)


def _quarters(cell: tuple | None) -> list[tuple]:
    if cell is None:
        cell = ((-1.0, 1.0), (-1.0, 1.0))
    (a1, b1), (a2, b2) = cell
    m1, m2 = 0.5 * (a1 + b1), 0.5 * (a2 + b2)
    quarters = [((u, v), (p, q)) for u, v in ((a1, m1), (m1, b1))
                for p, q in ((a2, m2), (m2, b2))]
    return [q for q in quarters if _inside(q)]


def _demand(forms: list[Affine], failed: np.ndarray, rate: float) -> np.ndarray:
    """The larger wheel's upper bound of |tau_i| + |tau_dot_i| / k, per row (rounded
    up; inf on a failed row)."""
    tau, tau_dot = forms[0:2], forms[2:4]
    h = np.full(failed.shape, -np.inf)
    for x, y in zip(tau, tau_dot, strict=True):
        (a, b), (p, q) = x.range(), y.range()
        turn = np.nextafter(np.maximum(-p, q) / rate, np.inf)
        h = np.maximum(h, np.nextafter(np.maximum(-a, b) + turn, np.inf))
    return np.where(failed, np.inf, h)


class _Demand:
    """The demand's upper bounds on pieces (slice, cell), a batch per kind of cell."""

    def __init__(self, function: ca.Function, level: float, rate: float) -> None:
        self.evaluators = {9: AffineFunction(function, _SYMBOLS, 9),
                           7: AffineFunction(function, _SYMBOLS, 7)}
        self.level, self.rate = level, rate

    def __call__(self, pieces: list[tuple], at_middle: bool = False) -> np.ndarray:
        """h per piece (low, high, cell): over its slice of t, or at its middle time."""
        h = np.empty(len(pieces))
        for ball in (9, 7):
            rows = [k for k, piece in enumerate(pieces) if (piece[2] is None) == (ball == 9)]
            if not rows:
                continue
            low = np.array([pieces[k][0] for k in rows])
            high = np.array([pieces[k][1] for k in rows])
            time = (Affine.constant(0.5 * (low + high), _SYMBOLS, ball) if at_middle else
                    Affine.interval(low, high, _SYMBOLS - 1, _SYMBOLS, ball))
            xi = _cell_forms([pieces[k][2] for k in rows], ball)
            outputs, failed = self.evaluators[ball].evaluate([time], xi, [self.level])
            h[rows] = _demand([f for out in outputs for f in out],
                              np.broadcast_to(failed, low.shape), self.rate)
        return h


def torque_bnb(function: ca.Function, claim: RegionClaim, c: float, slices: int,
               max_evaluations: int, rate: float = BOUNDARY_RATE) -> dict[str, Any]:
    """Decide h_i < tau_max on {W <= c} x [0, span] by branch-and-bound (module doc),
    the open pieces evaluated a round at a time, in batches.

    Parameters
    ----------
    function : casadi.Function
        :func:`torque_functions`' ``torque_demand``.
    claim : RegionClaim
        The claim (its ``span`` [s] and ``tau_max`` [N m]).
    c : float
        The level [m^2], > 0.
    slices : int
        The slices of the period it starts with, >= 1.
    max_evaluations : int
        The affine evaluations (pieces) it may spend, >= 1.
    rate : float, optional
        k [1/s] (default the anti-windup rule's).

    Returns
    -------
    dict
        ``status`` ("proven" or "undecided"), ``leaves`` (each closed (slice, cell):
        ``[t_low, t_high, cell or None, bound]``, bound [N m] the larger wheel's upper
        bound of h_i), ``bound`` (the largest leaf bound), ``evaluations``, ``open``
        (the pieces left when the effort ran out) and ``slices``.
    """
    if not (isinstance(c, (int, float)) and math.isfinite(c) and c > 0):
        raise ParameterError(f"`c` must be a finite number > 0, got {c!r}")
    for name, value in (("slices", slices), ("max_evaluations", max_evaluations)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ParameterError(f"`{name}` must be an integer >= 1, got {value!r}")
    span, limit = float(claim.span), float(claim.tau_max)
    # the map's constants are doubles: evaluated a little above c, the image of the ball
    # holds {W <= c} whatever their rounding
    demand = _Demand(function, c * (1 + _MARGIN), rate)
    frontier = [(span * k / slices, span * (k + 1) / slices if k + 1 < slices else span,
                 None) for k in range(slices)]
    leaves, evaluations = [], 0
    while frontier and evaluations < max_evaluations:
        batch, frontier = (frontier[:max_evaluations - evaluations],
                           frontier[max_evaluations - evaluations:])
        evaluations += len(batch)
        h = demand(batch)
        failing = []
        for (low, high, cell), bound in zip(batch, h.tolist(), strict=True):
            if bound < limit:
                leaves.append([low, high, None if cell is None else [list(r) for r in cell],
                               bound])
            else:
                failing.append((low, high, cell))
        # t or the cell: t while the slice is wide, then the cell when the same cell at
        # the slice's middle time does not close either
        narrow = [piece for piece in failing if piece[1] - piece[0] <= span / _WIDE]
        evaluations += len(narrow)
        closes = dict(zip(narrow, (demand(narrow, at_middle=True) < limit).tolist()
                          if narrow else [], strict=True))
        for low, high, cell in failing:
            if closes.get((low, high, cell), True):
                middle = 0.5 * (low + high)
                frontier += [(low, middle, cell), (middle, high, cell)]
            else:
                frontier += [(low, high, q) for q in _quarters(cell)]
    status = "proven" if not frontier else "undecided"
    return {"status": status, "leaves": leaves, "evaluations": evaluations,
            "bound": max((leaf[3] for leaf in leaves), default=None), "open": len(frontier),
            "slices": slices}


#: The torque certificate's format.
FORMAT = "dcl_sym region torque certificate 1"


def torque_certificate(function: ca.Function, claim: RegionClaim, c: float,
                       found: dict, rate: float = BOUNDARY_RATE) -> dict[str, Any]:
    """The torque side's certificate: the level, the limit, k, the period, every closed
    (slice, cell) with its bound, and the serialized demand, for an independent
    re-check.

    Parameters
    ----------
    function : casadi.Function
        :func:`torque_functions`' ``torque_demand``.
    claim : RegionClaim
        The claim.
    c : float
        The level [m^2] ``found`` was decided at.
    found : dict
        :func:`torque_bnb`'s result, proven.
    rate : float, optional
        k [1/s], as given to :func:`torque_bnb`.

    Returns
    -------
    dict
        JSON-ready: ``format``, ``claim``, ``level``, ``evaluated_at`` (c (1 + 2^-30)),
        ``tau_max``, ``rate``, ``span``, ``slices`` (the period's starting slices),
        ``leaves`` and ``function`` (serialized).
    """
    if found.get("status") != "proven":
        raise ParameterError(f"a torque certificate needs a proven result, got "
                             f"{found.get('status')!r}")
    return {"format": FORMAT, "claim": claim.id, "level": c,
            "evaluated_at": c * (1 + _MARGIN), "tau_max": float(claim.tau_max),
            "rate": rate, "span": float(claim.span), "slices": found["slices"],
            "leaves": found["leaves"], "function": function.serialize()}


def torque_level(controller: Controller, claim: RegionClaim, highest: float,
                 options: LevelOptions | None = None) -> dict[str, Any]:
    """The largest of ``options.torque_levels`` not above ``highest`` (Q's certified
    level) at which :func:`torque_bnb` proves the demand below the limit, tried from the
    largest down, with its certificate.

    Parameters
    ----------
    controller : Controller
        The controller that declares the claim.
    claim : RegionClaim
        The claim, with a quadratic form that declares ``normalized`` coordinates.
    highest : float
        The largest level that may be certified [m^2] (> 0).
    options : LevelOptions, optional
        The effort (``torque_levels``, ``torque_slices``, ``torque_evaluations``).

    Returns
    -------
    dict
        ``level`` (c [m^2], None when no level was proven), ``bound`` (the largest
        leaf's bound of h_i [N m]), ``leaves``, ``evaluations`` (at that level),
        ``tried`` (each level tried: ``[c, status, evaluations]``) and ``certificate``
        (:func:`torque_certificate`, None without a level).
    """
    options = options or LevelOptions()
    if not (isinstance(highest, (int, float)) and math.isfinite(highest) and highest > 0):
        raise ParameterError(f"`highest` must be a finite number > 0, got {highest!r}")
    function = torque_functions(controller, claim)
    tried = []
    for c in sorted((c for c in options.torque_levels if c <= highest), reverse=True):
        found = torque_bnb(function, claim, float(c), options.torque_slices,
                           options.torque_evaluations)
        tried.append([float(c), found["status"], found["evaluations"]])
        if found["status"] == "proven":
            return {"level": float(c), "bound": found["bound"],
                    "leaves": len(found["leaves"]), "evaluations": found["evaluations"],
                    "tried": tried,
                    "certificate": torque_certificate(function, claim, float(c), found)}
    return {"level": None, "bound": None, "leaves": None, "evaluations": None,
            "tried": tried, "certificate": None}


def _covers(leaves: list, span: float, slices: int) -> bool:
    """Whether the leaves (slice, cell) cover [0, span] x the ball as :func:`torque_bnb`
    splits it: each of the ``slices`` equal slices (whole ball) is a leaf, or both its
    halves in t, or all its quarters inside the disk, are covered in turn (the same
    doubles: the pieces are rebuilt from the top, never inferred from the leaves).  Only
    pieces that hold a leaf are split."""
    def key(cell: Any) -> tuple | None:  # as recorded: a piece of other numbers is no leaf
        return None if cell is None else tuple(map(tuple, cell))

    closed = {(low, high, key(cell)) for low, high, cell, *_ in leaves}
    items = sorted(closed, key=lambda piece: piece[0])
    lows = [piece[0] for piece in items]

    def within(cell: tuple | None, outer: tuple | None) -> bool:
        return outer is None or (cell is not None and all(
            o[0] <= c[0] and c[1] <= o[1] for c, o in zip(cell, outer, strict=True)))

    def holds_leaf(low: float, high: float, cell: tuple | None) -> bool:
        for k in range(bisect.bisect_left(lows, low), len(items)):
            lo, hi, inner = items[k]
            if lo >= high:
                return False
            if hi <= high and within(inner, cell):
                return True
        return False

    known: dict[tuple, bool] = {}

    def covered(piece: tuple) -> bool:
        if piece in closed:
            return True
        if piece not in known:
            low, high, cell = piece
            middle, holds = 0.5 * (low + high), holds_leaf(low, high, cell)
            known[piece] = holds and (
                (low < middle < high and covered((low, middle, cell))
                 and covered((middle, high, cell)))
                or all(covered((low, high, q)) for q in _quarters(cell)))
        return known[piece]
    return all(covered((span * k / slices, span * (k + 1) / slices if k + 1 < slices
                        else span, None)) for k in range(slices))


def recheck_torque(cert: dict, controller: Controller, claim: RegionClaim) -> bool:
    """Re-check a torque certificate (:func:`torque_certificate`) for ``claim``: its
    limit, period and k the claim's, its function the claim's demand, its leaves a cover
    of the period and the ball (:func:`_covers`), and on every leaf the demand's bound,
    re-evaluated (a batch), below the limit.  False at the first that does not hold."""
    function = torque_functions(controller, claim)
    try:
        c, slices, leaves = float(cert["level"]), int(cert["slices"]), list(cert["leaves"])
        agree = (cert.get("format") == FORMAT and cert["tau_max"] == float(claim.tau_max)
                 and cert["span"] == float(claim.span) and cert["rate"] == BOUNDARY_RATE
                 and cert["evaluated_at"] == c * (1 + _MARGIN) and c > 0 and slices >= 1
                 and cert["function"] == function.serialize())
        if not (agree and leaves and _covers(leaves, float(claim.span), slices)):
            return False
    except (KeyError, TypeError, ValueError):
        return False
    # the leaves cover, so each is (low, high, cell) of doubles
    h = _Demand(function, cert["evaluated_at"], BOUNDARY_RATE)(
        [(low, high, cell) for low, high, cell, _ in leaves])
    return bool(np.all(h < float(claim.tau_max)))
