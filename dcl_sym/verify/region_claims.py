"""The controllers' region claims (:class:`dcl_sym.core.checks.RegionClaim`, declared in
each descriptor's ``region_claims``) decided by the search of
:mod:`dcl_sym.verify.region`, as results of the claims report: a status, the finding
with the level, the details and the figures for ``verify.json``.

Status: ``holds-numerically`` with the level c when c > 10 floor (the neighbourhood
left out is small beside the set) and the search converged (each chain's last ``quiet``
rounds found no rising point below its c (1 - tolerance), and the chains' levels agree
within it); ``undecided`` when c > 10 floor but the search did not converge: c is then
the lowest level found, an estimate from above that a longer search may lower, and
certifies nothing; ``falsified`` otherwise: W bounds no set in the searched box, or
W_dot > 0 at levels just above the floor already (the algebra gives no set, or the
disturbance keeps the loop off the origin), with that point.
"""

from __future__ import annotations

from ..controllers import Controller
from ..core.checks import RegionClaim
from .engine import CheckResult, ClaimResult
from .margins import jsonable
from .region import SET, RegionOptions, certify_region

__all__ = ["verify_region_claim"]


def _fmt(point: dict | None) -> str:
    return ", ".join(f"{k}={v:.3g}" for k, v in (point or {}).items())


def verify_region_claim(controller: Controller, claim: RegionClaim,
                        options: RegionOptions | None = None) -> ClaimResult:
    """Decide one region claim of ``controller`` (see the module doc for the statuses).

    Returns
    -------
    ClaimResult
        Its status, the finding with the level (``summary``), the details and the
        figures (``numbers``: those of :func:`certify_region`).
    """
    options = options or RegionOptions()
    found = certify_region(controller, claim, options)
    level, is_set = found["level"], found["level"] > SET * claim.floor
    holds = is_set and found["converged"]
    status = "holds-numerically" if holds else "undecided" if is_set else "falsified"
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
    summary = _summary(found, status)
    detail = (f"W and W_dot along the limited closed loop (saturated torque, anti-windup) "
              f"at the default gains, tau_max = {claim.tau_max:g} N m, tau_d = "
              f"({claim.tau_d[0]:g}, {claim.tau_d[1]:g}) N m, the {claim.reference} over "
              f"t in [0, {claim.span:.4g}] s; search: {effort}; W_dot > "
              f"{found['rate_tolerance']:.2g} counts as rising; "
              + {"holds-numerically": f"certified: no rising point on {{{claim.floor:g} <= W "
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
              f"at {_fmt(found['face_point'])}; {found['inside']} evaluated points inside")
    check = CheckResult(summary, holds, False, level)
    counterexample = None if is_set else (found["worst"] if found["bound"] == "search"
                                          else found["face_point"])
    return ClaimResult(claim, status, detail, [check], counterexample,
                       numbers=jsonable(found), summary=summary)


def _summary(found: dict, status: str) -> str:
    """The finding in a few words, with the level."""
    level = found["level"]
    if status == "falsified":
        if found["bound"] == "box":
            return (f"fails: W does not bound a set in the box (least W on its faces "
                    f"{found['face_min']:.3g})")
        return f"fails: W_dot = {found['worst_W_dot']:.3g} > 0 at W = {level:.3g}"
    binding = ("a point with W_dot > 0 just above it" if found["bound"] == "search" else
               "the least W on the box's faces")
    demand = (f"{found['peak_load']:.3g} tau_max inside" if found["peak_load"] is not None
              else "- (no point inside)")
    if status == "undecided":
        return (f"c <= {level:.4g}, not converged in {found['rounds']} rounds (an estimate "
                f"from above, bound by {binding}); demand up to {demand}")
    return (f"c = {level:.4g}, converged in {found['rounds']} rounds (bound by {binding}); "
            f"demand up to {demand}")
