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
disk are dropped).  t is one more noise symbol, in a box.  The map's constants are
doubles, so the demand is evaluated at c (1 + 2^-30): the image of the ball then holds
{W <= c}.  A (slice, cell) closes when
the upper bounds of h_i from the affine forms (:mod:`dcl_sym.verify.affine`) are both <
tau_max; otherwise it is split: in t while the slice is wider than span / 256 or when
the same cell at the slice's middle time closes, else the cell (the ball into the four
quadrants' squares of [-1, 1]^2, a square into four).  A piece with an undecided
if_else (none in the paper's law) does not close.  :func:`torque_certificate` writes
what an independent checker re-evaluates (the tests' ``check_torque``, with an affine
evaluator of its own).  Not yet part of the claim's decision (see the verification
guide: its cost, about half a minute of CPU at c = 0.003).
"""

from __future__ import annotations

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
from .affine import Affine, AffineFunction, UndecidedError

__all__ = ["FORMAT", "torque_bnb", "torque_certificate", "torque_functions"]

#: The depth to which CasADi merges identical subexpressions while the demand is built
#: (the law's identically zero A - A terms of two separate nodes become x - x = 0).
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
        return ca.Function("torque_demand", [t_, xi_, c_], built(t_, xi_, c_),
                           ["t", "xi", "c"], ["tau", "tau_dot"])
    finally:
        ca.SX.set_max_depth(depth)


def _cell_forms(cell: tuple | None, ball: int) -> list[Affine] | None:
    """xi's forms on a cell (see the module doc), None for a square outside the disk."""
    if cell is None:
        return [Affine.symbol(j, _SYMBOLS, ball) for j in range(9)]
    d2 = sum(0.0 if lo <= 0 <= hi else min(lo * lo, hi * hi) for lo, hi in cell)
    if d2 >= 1.0:
        return None
    rho = math.nextafter(math.sqrt(1.0 - d2), math.inf) * (1 + 2.0 ** -40)
    rest = [Affine.symbol(j, _SYMBOLS, ball, 0.0, rho) for j in range(7)]
    squares = [Affine.interval(lo, hi, 7 + j, _SYMBOLS, ball) for j, (lo, hi) in enumerate(cell)]
    return [rest[0], *squares, *rest[1:]]


def _quarters(cell: tuple | None) -> list[tuple]:
    if cell is None:
        cell = ((-1.0, 1.0), (-1.0, 1.0))
    (a1, b1), (a2, b2) = cell
    m1, m2 = 0.5 * (a1 + b1), 0.5 * (a2 + b2)
    return [((u, v), (p, q)) for u, v in ((a1, m1), (m1, b1)) for p, q in ((a2, m2), (m2, b2))]


def _demand(forms: list[Affine], rate: float) -> float:
    """The larger wheel's upper bound of |tau_i| + |tau_dot_i| / k."""
    tau, tau_dot = forms[0:2], forms[2:4]
    return max(max(-x.range()[0], x.range()[1]) + max(-y.range()[0], y.range()[1]) / rate
               for x, y in zip(tau, tau_dot, strict=True))


def torque_bnb(function: ca.Function, claim: RegionClaim, c: float, slices: int,
               max_evaluations: int, rate: float = BOUNDARY_RATE) -> dict[str, Any]:
    """Decide h_i < tau_max on {W <= c} x [0, span] by branch-and-bound (module doc).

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
        The affine evaluations it may spend, >= 1.
    rate : float, optional
        k [1/s] (default the anti-windup rule's).

    Returns
    -------
    dict
        ``status`` ("proven" or "undecided"), ``leaves`` (each closed (slice, cell):
        ``[t_low, t_high, cell or None, bound]``, bound [N m] the larger wheel's upper
        bound of h_i), ``bound`` (the largest leaf bound), ``evaluations``, ``open``
        (the pieces left when the effort ran out).
    """
    if not (isinstance(c, (int, float)) and math.isfinite(c) and c > 0):
        raise ParameterError(f"`c` must be a finite number > 0, got {c!r}")
    for name, value in (("slices", slices), ("max_evaluations", max_evaluations)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ParameterError(f"`{name}` must be an integer >= 1, got {value!r}")
    evaluators = {9: AffineFunction(function, _SYMBOLS, 9),
                  7: AffineFunction(function, _SYMBOLS, 7)}
    span, limit = float(claim.span), float(claim.tau_max)
    stack = [(span * k / slices, span * (k + 1) / slices if k + 1 < slices else span, None)
             for k in reversed(range(slices))]
    leaves, evaluations = [], 0

    # the map's constants are doubles: evaluated a little above c, the image of the ball
    # holds {W <= c} whatever their rounding
    level = c * (1 + _MARGIN)

    def demand(evaluator: AffineFunction, time: Affine, xi: list[Affine]) -> float:
        try:
            return _demand([f for out in evaluator([time], xi, [level]) for f in out], rate)
        except UndecidedError:
            return math.inf
    while stack and evaluations < max_evaluations:
        low, high, cell = stack.pop()
        ball = 9 if cell is None else 7
        xi = _cell_forms(cell, ball)
        if xi is None:
            continue
        evaluations += 1
        time = Affine.interval(low, high, _SYMBOLS - 1, _SYMBOLS, ball)
        h = demand(evaluators[ball], time, xi)
        if h < limit:
            leaves.append([low, high, None if cell is None else [list(r) for r in cell], h])
            continue
        # t or the cell: t while the slice is wide, then the cell when the same cell at
        # the slice's middle time does not close either
        middle = 0.5 * (low + high)
        split_t = high - low > span / _WIDE
        if not split_t:
            evaluations += 1
            split_t = demand(evaluators[ball], Affine.constant(middle, _SYMBOLS, ball),
                             xi) < limit
        if split_t:
            stack += [(middle, high, cell), (low, middle, cell)]
        else:
            stack += [(low, high, q) for q in _quarters(cell)]
    status = "proven" if not stack else "undecided"
    return {"status": status, "leaves": leaves, "evaluations": evaluations,
            "bound": max((leaf[3] for leaf in leaves), default=None), "open": len(stack)}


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
        ``tau_max``, ``rate``, ``span``, ``leaves`` and ``function`` (serialized).
    """
    if found.get("status") != "proven":
        raise ParameterError(f"a torque certificate needs a proven result, got "
                             f"{found.get('status')!r}")
    return {"format": FORMAT, "claim": claim.id, "level": c,
            "evaluated_at": c * (1 + _MARGIN), "tau_max": float(claim.tau_max),
            "rate": rate, "span": float(claim.span), "leaves": found["leaves"],
            "function": function.serialize()}
