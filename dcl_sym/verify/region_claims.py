"""The controllers' region claims (:class:`dcl_sym.core.checks.RegionClaim`, declared in
each descriptor's ``region_claims``) decided by the search of
:mod:`dcl_sym.verify.region`, as results of the claims report: a status, the finding
with the level, the details and the figures for ``verify.json``.

Then the findings are made rigorous (:func:`rigorous_region`): the lowest rising point
is re-checked in ball arithmetic (W_dot > 0 there proven: c is at most its W), a point
of the shell with W_dot = 0 exactly is looked for on the axes of z (where W_dot is only
semidefinite no strict enclosure can close a box: the branch-and-bound is then not
run), and otherwise the branch-and-bound of
:mod:`dcl_sym.verify.region_bnb` tries, within :data:`BOXES` boxes, to prove W_dot < 0 on
the shell {floor <= W <= c}; its split tree is the claim's certificate
(``certificate_<id>.json`` beside ``verify.json``).  The rising point's torque demand and
the anti-windup's fraction alpha are re-checked in balls too (a wheel beyond its limit
with the integrators held: the level is the torque limit's), and a claim that declares
a quadratic form (:attr:`RegionClaim.quadratic`) has its identity W_dot = phi^T Q phi +
R proven exactly (:func:`quadratic_identity`) and Q certified negative definite on the
hull of {W <= c_Q} at the largest level c_Q a bisection reaches
(:mod:`dcl_sym.verify.region_level`; its certificate is then the claim's when no
branch-and-bound ran), and the wheels kept within their limits with the integrators
running on {W <= c} at the largest c <= c_Q the torque side proves
(:mod:`dcl_sym.verify.region_torque`; its certificate under the key ``torque``).

Status: ``proven`` with the level c when c > 10 floor and the branch-and-bound closed
every box (c is then the search's estimate from above and a certified level at once),
or when both certificates hold: {W <= c} (c the torque side's level) is then positively
invariant along the limited loop and W_dot <= -lambda |phi|^2 on it, the search's level
its estimate from above;
``holds-numerically`` with the level c when c > 10 floor (the neighbourhood left out is
small beside the set) and the search converged (each chain's last ``quiet`` rounds
found no rising point below its c (1 - tolerance), and the chains' levels agree within
it); ``undecided`` when c > 10 floor but neither: c is then the lowest level found, an
estimate from above (proven one when its rising point is re-checked), and certifies
nothing; ``falsified`` otherwise: W bounds no set in the searched box, or W_dot > 0 at
levels just above the floor already (the algebra gives no set, or the disturbance
keeps the loop off the origin), with that point.
"""

from __future__ import annotations

import math
from dataclasses import replace

import casadi as ca
import numpy as np

from ..controllers import Controller
from ..controllers.closed_loop import plant_vector
from ..core.checks import RegionClaim
from .ball import BallFunction, lower, upper
from .engine import CheckResult, ClaimResult, to_sympy
from .margins import jsonable
from .prover import prove_zero
from .region import (
    SET,
    RegionOptions,
    certify_region,
    claim_search,
    search_coordinates,
    search_expressions,
)
from .region_bnb import BoxOptions, branch_and_bound, certificate, rate_function
from .region_level import FORMAT as LEVEL_FORMAT
from .region_level import LevelOptions, certified_level, recheck_level
from .region_torque import recheck_torque, torque_level

#: The branch-and-bound's default effort in ``make verify`` (boxes evaluated).
BOXES = 300
#: |W_dot| [m^2/s] below which a ball that holds 0 counts as W_dot = 0 (rounding only).
_ZERO = 1e-12

__all__ = ["BOXES", "quadratic_identity", "recheck_region_claim", "rigorous_region",
           "verify_region_claim"]


def _fmt(point: dict | None) -> str:
    return ", ".join(f"{k}={v:.3g}" for k, v in (point or {}).items())


def verify_region_claim(controller: Controller, claim: RegionClaim,
                        options: RegionOptions | None = None,
                        effort: BoxOptions | None = None,
                        levels: LevelOptions | None = None) -> ClaimResult:
    """Decide one region claim of ``controller`` (see the module doc for the statuses).

    Parameters
    ----------
    controller : Controller
        The controller that declares the claim.
    claim : RegionClaim
        The claim.
    options : RegionOptions, optional
        The search's effort (default: its defaults); one chain of its rounds for a
        claim with a quadratic form, whose search gives only the estimate from above.
    effort : BoxOptions, optional
        The branch-and-bound's effort (default :data:`BOXES` boxes).
    levels : LevelOptions, optional
        The certified level's effort, for a claim with a quadratic form (default: its
        defaults).

    Returns
    -------
    ClaimResult
        Its status, the finding with the level (``summary``), the details and the
        figures (``numbers``: those of :func:`certify_region`).
    """
    options = options or RegionOptions()
    if claim.quadratic is not None:
        # the level is certified on the form (rigorous_region); the search gives its
        # estimate from above, for which one chain of rounds suffices (at the defaults
        # one finds the two chains' 0.1443 in 9 s of CPU instead of 17)
        options = replace(options, chains=1)
    found = certify_region(controller, claim, options)
    rigorous = rigorous_region(controller, claim, found, effort, levels)
    level, is_set = found["level"], found["level"] > SET * claim.floor
    bnb = rigorous["bnb"]
    torque = rigorous["torque"]
    # proven by the shell's branch-and-bound, or by the level's two certificates (Q < 0
    # on {W <= c_Q}, the wheels within their limits on {W <= c} for a c <= c_Q)
    certified = torque is not None and torque["level"] is not None
    proven = is_set and ((bnb is not None and bnb["status"] == "proven") or certified)
    holds = is_set and found["converged"]
    status = ("proven" if proven else "holds-numerically" if holds else
              "undecided" if is_set else "falsified")
    history = "; ".join(f"chain {k + 1}: " + ", ".join(f"{c:.4g}" for c in chain["history"])
                        for k, chain in enumerate(found["chains"]))
    effort = (f"{options.chains} chains of at most {options.max_rounds} rounds (a chain "
              f"stops after {options.quiet} in a row find no rising point below its c (1 - "
              f"{options.tolerance:g})), c after each round: {history}; in all "
              f"{found['rounds']} rounds, "
              f"{found['evaluations']:,} points ({options.samples:,} uniform, "
              f"{options.rays:,} rays x {options.radii} a round, the rest about the "
              f"lowest rising points), {found['starts']} IPOPT starts, "
              f"{found['local_points']:,} points of the local stage, {found['faces']} faces")
    summary = _summary(found, status, rigorous)
    detail = (f"W and W_dot along the limited closed loop (saturated torque, anti-windup) "
              f"at the default gains, tau_max = {claim.tau_max:g} N m, tau_d = "
              f"({claim.tau_d[0]:g}, {claim.tau_d[1]:g}) N m, the {claim.reference} over "
              f"t in [0, {claim.span:.4g}] s; search: {effort}; W_dot > "
              f"{found['rate_tolerance']:.2g} counts as rising; "
              + {"proven": (f"proven: {{W <= {rigorous['torque']['level']:.4g}}} is "
                            "positively invariant and W_dot <= -lambda |phi|^2 on it, by "
                            "the certificates of Q and of the torque demand below; the "
                            f"search's {level:.4g} is an estimate from above" if certified
                            else f"proven: W_dot < 0 on {{{claim.floor:g} <= W <= "
                            f"{level:.4g}}} by branch-and-bound in ball arithmetic"),
                 "holds-numerically": f"certified: no rising point on {{{claim.floor:g} <= W "
                                      f"<= {level:.4g}}}",
                 "undecided": f"not converged (a chain's last rounds still lowered its c, "
                              f"or the chains disagree): {level:.4g} is the lowest level "
                              "found, an estimate from above",
                 "falsified": f"no set: the level {level:.4g} is not above {SET:g} x the "
                              f"floor {claim.floor:g}"}[status]
              + "; lowest rising point "
              + (f"W = {found['worst_W']:.4g}, W_dot = {found['worst_W_dot']:.3g} at "
                 f"{_fmt(found['worst'])}" if found["worst"] else "none found")
              + f"; least W on the box's faces {found['face_min']:.4g} "
              f"at {_fmt(found['face_point'])}; {found['inside']} evaluated points inside"
              + _rigorous_detail(rigorous, claim))
    check = CheckResult(summary, holds or proven, proven,
                        rigorous["torque"]["level"] if certified else level)
    counterexample = None if is_set else (found["worst"] if found["bound"] == "search"
                                          else found["face_point"])
    numbers = jsonable(found)
    numbers["rigorous"] = jsonable({k: v for k, v in rigorous.items() if k != "certificate"})
    numbers["certificate"] = rigorous["certificate"]
    return ClaimResult(claim, status, detail, [check], counterexample,
                       numbers=numbers, summary=summary)


def recheck_region_claim(controller: Controller, claim: RegionClaim, result: ClaimResult
                         ) -> bool:
    """A stored decision of a region claim, re-checked from its certificate before it is
    used (:class:`dcl_sym.verify.decide.Procedure`'s ``recheck``): a level certificate
    (:func:`dcl_sym.verify.region_level.recheck_level`) and the lowest rising point,
    W_dot > 0 there in balls, where the result says so (a branch-and-bound's split tree
    is taken by its key); a ``proven`` status only with a proof (a closed
    branch-and-bound or a certified level).  False at the first that does not hold."""
    numbers = result.numbers or {}
    rigorous = numbers.get("rigorous") or {}
    certified = (rigorous.get("torque") or {}).get("level")
    if result.status == "proven" and certified is None and (
            rigorous.get("bnb") or {}).get("status") != "proven":
        return False
    cert = numbers.get("certificate")
    if isinstance(cert, dict) and cert.get("format") == LEVEL_FORMAT:
        if not recheck_level(cert, claim.span):
            return False
        torque = cert.get("torque")
        if (torque is None) != (certified is None):  # a level claimed without its proof
            return False
        if torque is not None and not (torque.get("level") == certified <= cert["level"]
                                       and recheck_torque(torque, controller, claim)):
            return False
    rising = rigorous.get("rising")
    if rising and rising.get("proven"):
        p = controller.param_vector()
        z, W, W_dot, *_ = search_expressions(
            controller, claim, p, plant_vector(p[:5], 0.0, (claim.tau_max, claim.tau_max)))
        try:
            W_b, W_dot_b = BallFunction(ca.Function("rising", [z], [W, W_dot]))(
                [numbers["worst"][n] for n in search_coordinates(controller)])
        except (KeyError, TypeError):
            return False
        return lower(W_dot_b[0]) > 0 and lower(W_b[0]) >= claim.floor
    return True


def _rigorous_detail(rigorous: dict, claim: RegionClaim) -> str:
    """The rigorous findings in words: the rising point re-checked, the point of the
    shell where W_dot = 0, the branch-and-bound and where its boxes went."""
    text = ""
    rising = rigorous["rising"]
    if rising is not None:
        text += ("; in ball arithmetic the lowest rising point " + (
            f"is re-checked: W_dot >= {rising['W_dot_lower']:.3g} > 0 there, W <= "
            f"{rising['W_upper']:.5g} (so c <= {rising['W_upper']:.5g}, proven)"
            if rising["proven"] else "is not confirmed (its enclosure holds 0)"))
        if rising["load_lower"] > 1 or rising["alpha_upper"] < 1:
            load = math.floor(rising["load_lower"] * 1000) / 1000  # rounded down
            text += (f"; there a wheel is beyond its limit (|tau| >= {load:g}"
                     f" tau_max) and the integrators run at alpha <= "
                     f"{rising['alpha_upper']:.3g} of their rates (both in balls): the level "
                     "is bound by the torque limit")
    quadratic = rigorous["quadratic"]
    if quadratic is not None:
        text += ("; " + ("proven exactly" if quadratic["proven"] else "NOT proven") +
                 ": where the wheels are within their limits and the integrators run "
                 "(alpha = 1), W_dot = phi^T Q phi + R with phi = "
                 f"{quadratic['phi']}, Q free of tau_tilde_d and of e_nu, int e_nu, and R <= "
                 "0 on {W <= c} (the observer cancels the estimate error, so W_dot = 0 "
                 "wherever phi = 0)" + _level_detail(rigorous["level"], rigorous["torque"],
                                                       claim))
    stationary = rigorous["stationary"]
    if stationary is not None:
        text += (f"; W_dot = 0 at {_fmt(stationary['z'])} (its ball within "
                 f"{stationary['W_dot_bound']:.1g} of 0), W = {stationary['W']:.3g}, in the "
                 "shell: W_dot is only semidefinite there, so no enclosure proves W_dot < 0 "
                 "on a box that holds such a point and the branch-and-bound cannot close "
                 "the shell (a proof needs the structure of W_dot: the quadratic form)")
    bnb = rigorous["bnb"]
    if bnb is not None:
        closed = ", ".join(f"{n} {k}" for k, n in sorted(bnb["closed"].items())) or "none"
        text += (f"; branch-and-bound over the box for {{{claim.floor:g} <= W <= "
                 f"{bnb['level']:.4g}}}: {bnb['boxes']} boxes evaluated, leaves closed: "
                 f"{closed}; {bnb['open']} open")
        if bnb["open_spread"]:
            text += " spanning " + ", ".join(
                f"{k} in [{lo:.3g}, {hi:.3g}]" for k, (lo, hi) in bnb["open_spread"].items())
        text += f" ({bnb['status']}; certificate certificate_{claim.id}.json)"
    return text


def _level_detail(level: dict | None, torque: dict | None, claim: RegionClaim) -> str:
    """The certified level in words: where Q was proven negative definite, on how many
    boxes, where the torque demand was proven below the limit, and what is left open."""
    open_torque = ("that {W <= c} keeps the wheels within their limits with alpha = 1 ("
                   "affine bounds of the demand over t and the ball not below tau_max "
                   "within the verify budget at the levels tried: " + ", ".join(
                       f"{c:.4g} {status} ({n} evaluations)" for c, status, n in
                       (torque or {}).get("tried", [])) + ")")
    if level is None or level["level"] is None:
        tried = ", ".join(f"{c:.4g}: {status}" for c, status, _ in (level or {}).get(
            "tried", []))
        return (f"; left open: that Q is negative definite on {{V1 <= c}} (branch-and-bound "
                f"at {tried or 'no level'}) and {open_torque}")
    box = ", ".join(f"{n} in [{lo:.3g}, {hi:.3g}]" for n, (lo, hi) in
                    zip(level["names"], level["box"], strict=True))
    tried = ", ".join(f"{c:.4g} {status} ({boxes} boxes)" for c, status, boxes in
                      level["tried"])
    text = (f"; certified in ball arithmetic: Q(f) negative definite, lambda_max(Q) <= "
            f"-{level['bound']:.2g}, on F_c = {{{box}}} (omega_c and v_r over the period "
            f"as independent variables), the hull of {{W <= c}} for c = "
            f"{level['level']:.4g}, with g = {level['g']:.4g} (R <= 0 there, and on every "
            f"smaller level): branch-and-bound, {level['leaves']} leaves of "
            f"{level['boxes']} boxes (levels tried: {tried}; certificate "
            f"certificate_{claim.id}.json); so W_dot <= -{level['bound']:.2g} |phi|^2 on "
            f"{{W <= {level['level']:.4g}}} wherever the wheels are within their limits "
            "and alpha = 1")
    if torque is None or torque["level"] is None:
        return text + f"; left open: {open_torque}"
    c = torque["level"]
    tried = ", ".join(f"{t:.4g} {status} ({n} evaluations)" for t, status, n in
                      torque["tried"])
    return text + (
        f"; certified in affine arithmetic (first-order forms over the unit ball of the "
        f"normalized coordinates, W = c |xi|^2, and the slices of t): on {{W <= {c:.4g}}} "
        f"and over the period both wheels' |tau_i| + |dtau_i/dt| / k <= "
        f"{torque['bound']:.5g} < {claim.tau_max:g} N m, so the torque is not saturated "
        f"and the integrators run (alpha = 1): branch-and-bound, {torque['leaves']} "
        f"leaves of {torque['evaluations']} evaluations (levels tried: {tried}; "
        f"certificate certificate_{claim.id}.json, its `torque`); together: W_dot <= "
        f"-{level['bound']:.2g} |phi|^2 on {{W <= {c:.4g}}} along the limited closed "
        "loop, so the set is positively invariant, and phi -> 0 from every start in it "
        "(W is bounded below and phi_dot bounded on the set: Barbalat's lemma)")


def _stationary_point(balls: BallFunction, bounds: np.ndarray, names: tuple[str, ...],
                      floor: float, level: float) -> dict | None:
    """A point of the shell {floor <= W <= level} on an axis of z (t = 0) where W_dot
    evaluates to exactly 0 in floating point and its ball holds 0 (within
    :data:`_ZERO`): where W_dot is only semidefinite, no enclosure proves W_dot < 0 on a
    box that holds such a point, however small the box."""
    for k in range(1, len(bounds)):
        for scale in np.geomspace(1e-3, 1.0, 13):
            z = np.zeros(len(bounds))
            z[k] = scale * bounds[k, 1]
            W, W_dot, _ = balls([float(v) for v in z])
            if lower(W[0]) > level:
                break
            if lower(W[0]) >= floor and W_dot[0].contains(0) and upper(abs(W_dot[0])) < _ZERO \
                    and float(W_dot[0].mid()) == 0:
                return {"z": dict(zip(names, map(float, z), strict=True)),
                        "W": float(W[0].mid()), "W_dot_bound": upper(abs(W_dot[0]))}
    return None


def quadratic_identity(controller: Controller, claim: RegionClaim) -> dict | None:
    """The claim's quadratic form (:attr:`RegionClaim.quadratic`), proven exactly: rate
    - phi^T Q phi - R = 0 for all values (:func:`dcl_sym.verify.prover.prove_zero`),
    with Q's free variables bound; None when the claim declares none.

    Returns
    -------
    dict or None
        ``proven`` (bool) and ``phi``, the form's variables in words.
    """
    if claim.quadratic is None:
        return None
    form = claim.quadratic(ca.SX.sym("g"))
    positive = frozenset(controller.positive) | {"g"}
    Q = ca.substitute(form["Q"], form["free"], form["bind"])
    residual = form["rate"] - ca.bilin(Q, form["phi"], form["phi"]) - form["R"]
    return {"proven": prove_zero(to_sympy(residual, positive)[0], positive),
            "phi": form["words"]}


def rigorous_region(controller: Controller, claim: RegionClaim, found: dict,
                    effort: BoxOptions | None = None, levels: LevelOptions | None = None
                    ) -> dict:
    """The search's findings made rigorous, and the branch-and-bound at its level.

    Parameters
    ----------
    controller : Controller
        The controller that declares the claim.
    claim : RegionClaim
        The claim.
    found : dict
        The search's result (:func:`dcl_sym.verify.region.certify_region`).
    effort : BoxOptions, optional
        The branch-and-bound's effort (default :data:`BOXES` boxes).
    levels : LevelOptions, optional
        The certified level's effort (default: its defaults).

    Returns
    -------
    dict
        ``rising`` (the search's lowest rising point re-checked in balls: ``proven``
        W_dot > 0 there with W in [floor, ``W_upper``]; ``load_lower`` of the larger
        wheel's |tau| / tau_max and ``alpha_upper`` of the integrators' fraction there;
        None without one), ``quadratic`` (:func:`quadratic_identity`),
        ``stationary`` (a point of the shell with W_dot = 0 exactly, or None),
        ``bnb`` (the branch-and-bound's ``status``, ``level``, ``boxes``, ``closed``
        per reason, ``open`` and ``open_spread`` (coordinate -> [lo, hi] of the open
        boxes); None when the level is no set, not above 10 floors, or when a
        stationary point shows no box holding it can close), ``level`` (where the
        claim declares a proven quadratic form: the certified level of
        :func:`dcl_sym.verify.region_level.certified_level`, less its certificate; else
        None) and ``certificate`` (the branch-and-bound's split tree and function,
        :func:`dcl_sym.verify.region_bnb.certificate`, or the level's,
        :func:`dcl_sym.verify.region_level.level_certificate`).
    """
    effort = effort or BoxOptions(max_boxes=BOXES)
    _, bounds = claim_search(controller, claim)
    names = search_coordinates(controller)
    p = controller.param_vector()
    z, W, W_dot, load, alpha = search_expressions(
        controller, claim, p, plant_vector(p[:5], 0.0, (claim.tau_max, claim.tau_max)))
    function = rate_function(W, W_dot, z)
    balls = BallFunction(function)
    rising = None
    if found["worst"] is not None:
        at = BallFunction(ca.Function("rising", [z], [W, W_dot, load, alpha]))
        W_b, W_dot_b, load_b, alpha_b = at([found["worst"][n] for n in names])
        rising = {"proven": lower(W_dot_b[0]) > 0 and lower(W_b[0]) >= claim.floor,
                  "W_upper": upper(W_b[0]), "W_dot_lower": lower(W_dot_b[0]),
                  "load_lower": lower(load_b[0]), "alpha_upper": upper(alpha_b[0])}
    level = found["level"]
    is_set = level > SET * claim.floor
    result = {"rising": rising, "bnb": None, "certificate": None,
              "quadratic": quadratic_identity(controller, claim), "level": None,
              "torque": None,
              "stationary": _stationary_point(balls, bounds, names, claim.floor, level)
              if is_set else None}
    if is_set and result["stationary"] is None:  # else no box holding it can be closed
        bnb = branch_and_bound(function, bounds, claim.floor, level, effort)
        spread = bnb["open_spread"]
        result["bnb"] = {
            "status": bnb["status"], "level": level, "boxes": bnb["boxes"],
            "closed": bnb["closed"], "open": bnb["open"], "rising": bnb["rising"],
            "open_spread": None if spread is None else dict(zip(names, spread, strict=True))}
        result["certificate"] = certificate(function, bnb, claim.id)
    if result["quadratic"] is not None and result["quadratic"]["proven"]:
        certified = certified_level(controller, claim, levels)
        cert = certified.pop("certificate")
        result["level"] = certified
        if certified["level"] is not None:
            torque = torque_level(controller, claim, certified["level"], levels)
            if torque["certificate"] is not None:
                cert["torque"] = torque["certificate"]
            result["torque"] = {k: v for k, v in torque.items() if k != "certificate"}
        if result["certificate"] is None:
            result["certificate"] = cert
    return result


def _summary(found: dict, status: str, rigorous: dict) -> str:
    """The finding in a few words, with the level."""
    level = found["level"]
    rising = rigorous["rising"]
    checked = rising is not None and rising["proven"]
    if status == "falsified":
        if found["bound"] == "box":
            return (f"fails: W does not bound a set in the box (least W on its faces "
                    f"{found['face_min']:.3g})")
        return (f"fails: W_dot = {found['worst_W_dot']:.3g} > 0 at W = {level:.3g}"
                + (" (re-checked in balls)" if checked else ""))
    torque = rigorous["torque"]
    if status == "proven" and torque is not None and torque["level"] is not None:
        return (f"c = {torque['level']:.4g} proven: W_dot <= "
                f"-{rigorous['level']['bound']:.2g} |phi|^2 on {{W <= "
                f"{torque['level']:.4g}}}, the wheels within their limits (Q < 0 certified "
                f"to {rigorous['level']['level']:.4g}, the demand below tau_max to "
                f"{torque['level']:.4g}); the search's estimate from above c <= {level:.4g}"
                + (" (proven)" if checked else ""))
    if status == "proven":
        return (f"c = {level:.4g} proven by branch-and-bound in balls "
                f"({rigorous['bnb']['boxes']} boxes)")
    binding = ("a point with W_dot > 0 just above it" if found["bound"] == "search" else
               "the least W on the box's faces")
    demand = (f"{found['peak_load']:.3g} tau_max inside" if found["peak_load"] is not None
              else "- (no point inside)")
    if status == "undecided":
        saturated = rising is not None and (rising["load_lower"] > 1
                                            or rising["alpha_upper"] < 1)
        why = ("W_dot = 0 on a part of every shell, no strict proof" if
               rigorous["stationary"] else "not proven below it")
        why += "; bound by the torque limit" if saturated else ""
        certified = rigorous["level"]
        if certified is not None and certified["level"] is not None:
            why += (f"; Q < 0 certified on {{W <= {certified['level']:.4g}}} "
                    f"({certified['leaves']} boxes), the torque limits not")
        return (f"c <= {level:.4g}" + (" (proven)" if checked else "")
                + f", not converged in {found['rounds']} rounds; {why}")
    return (f"c = {level:.4g}, converged in {found['rounds']} rounds (bound by {binding}); "
            f"demand up to {demand}")
