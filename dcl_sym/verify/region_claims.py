"""The controllers' region claims (:class:`dcl_sym.core.checks.RegionClaim`, declared in
each descriptor's ``region_claims``) decided by the search of
:mod:`dcl_sym.verify.region`, as results of the claims report: a status, the finding
with the level, the details and the figures for ``verify.json``.

Status: ``holds-numerically`` with the level c when c > 10 floor (the neighbourhood
left out is small beside the set); ``falsified`` otherwise: W bounds no set in the
searched box, or W_dot > 0 at levels just above the floor already (the algebra gives no
set, or the disturbance keeps the loop off the origin), with that point.
"""

from __future__ import annotations

from ..controllers import Controller
from ..core.checks import RegionClaim
from .engine import CheckResult, ClaimResult
from .margins import jsonable
from .region import RegionOptions, certify_region

__all__ = ["verify_region_claim"]

#: A level counts as a set when it exceeds the floor this many times.
_SET = 10.0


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
    level, holds = found["level"], found["level"] > _SET * claim.floor
    effort = (f"{found['evaluations']:,} points ({options.samples:,} uniform, "
              f"{options.rays:,} rays x {options.radii}), {found['starts']} IPOPT starts, "
              f"{found['local_points']:,} points of the local stage, "
              f"{found['faces']} faces")
    if holds:
        binding = ("a point with W_dot > 0 just above it" if found["bound"] == "search" else
                   "the least W on the box's faces")
        summary = f"c = {level:.4g} (bound by {binding}); demand up to " + (
            f"{found['peak_load']:.3g} tau_max inside" if found["peak_load"] is not None
            else "- (no point inside)")
    elif found["bound"] == "box":
        summary = (f"fails: W does not bound a set in the box (least W on its faces "
                   f"{found['face_min']:.3g})")
    else:
        summary = f"fails: W_dot = {found['worst_W_dot']:.3g} > 0 at W = {level:.3g}"
    detail = (f"W and W_dot along the limited closed loop (saturated torque, anti-windup) "
              f"at the default gains, tau_max = {claim.tau_max:g} N m, tau_d = "
              f"({claim.tau_d[0]:g}, {claim.tau_d[1]:g}) N m, the {claim.reference} over "
              f"t in [0, {claim.span:.4g}] s; search: {effort}; W_dot > "
              f"{found['tolerance']:.2g} counts as rising; "
              + (f"certified: no rising point on {{{claim.floor:g} <= W <= {level:.4g}}}"
                 if holds else f"no set: the level {level:.4g} is not above {_SET:g} x the floor "
                 f"{claim.floor:g}")
              + "; lowest rising point "
              + (f"W = {found['worst_W']:.4g}, W_dot = {found['worst_W_dot']:.3g} at "
                 f"{_fmt(found['worst'])}" if found["worst"] else "none found")
              + f"; least W on the box's faces {found['face_min']:.4g} "
              f"at {_fmt(found['face_point'])}; {found['inside']} evaluated points inside")
    check = CheckResult(summary, holds, False, level)
    counterexample = None if holds else (found["worst"] if found["bound"] == "search"
                                         else found["face_point"])
    return ClaimResult(claim, "holds-numerically" if holds else "falsified", detail, [check],
                       counterexample, numbers=jsonable(found), summary=summary)
