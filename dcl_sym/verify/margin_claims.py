"""The controllers' margin claims (:class:`dcl_sym.core.checks.MarginClaim`, declared in
each descriptor's ``margin_claims``) decided by :mod:`dcl_sym.verify.margins`, as results
of the claims report: a status, the finding with its number, the details, and the
figures for ``verify.json``.

Statuses: a continuous claim (rate 0) is ``proven`` (or ``falsified``) when its loop is
autonomous and its A is computed exactly, the exact Hurwitz test deciding; otherwise A
is frozen along the nominal run and each frozen A is enclosed in ball arithmetic
(:func:`dcl_sym.verify.enclosed_margins.enclosed_inner_loop`): ``proven`` when every
eigenvalue enclosure lies left of the imaginary axis at every frozen point. A sampled
claim is ``proven`` when the enclosed spectral radius of the step map's Jacobian
(:func:`dcl_sym.verify.enclosed_margins.enclosed_sampled_loop`) is below 1 at every
frozen point, ``falsified`` when it is above 1 at one (the enclosure's lower bound);
where the balls decide nothing the verdict is numeric (``holds-numerically`` or
``falsified``), with the eigenvalue or the spectral radius it rests on.  A claim's
actuator lag (:attr:`dcl_sym.core.checks.MarginClaim.lag`) enters the loop
(:attr:`dcl_sym.verify.margins.MarginOptions.actuator_lag`: the step map, its enclosure
and the nominal run alike); its jitter enters as a delay bound that the delay margin
must exceed (:func:`dcl_sym.verify.margins.delay_requirement`), a numeric test: a claim
with jitter is at best ``holds-numerically``, and ``falsified`` when the margin falls
short of the bound.
"""

from __future__ import annotations

import math
from dataclasses import replace

from ..controllers import Controller
from ..core.checks import MarginClaim
from .enclosed_margins import _verdict, enclosed_inner_loop, enclosed_sampled_loop
from .engine import CheckResult, ClaimResult
from .margins import MarginOptions, delay_requirement, inner_loop, jsonable, sampled_loop

__all__ = ["recheck_margin_claim", "verify_margin_claim"]

_MEASURED = {"nu": "nu", "q": "q", "both": "q and nu"}


def _complex(pair: list[float]) -> str:
    re, im = pair
    return f"{re:.4g}" if im == 0 else f"{re:.4g} {'+' if im > 0 else '-'} {abs(im):.4g}j"


def _minus_damping(pair: list[float]) -> float:
    """Minus the damping ratio of an eigenvalue [re, im] (the largest: the least damped)."""
    return pair[0] / math.hypot(*pair) if any(pair) else 0.0


def _rate(value: float | None) -> str:
    return "undefined (the step overflowed)" if value is None else f"{value:.4g}"


def _lag(claim: MarginClaim) -> str:
    actuator = f", a {claim.lag * 1e3:g} ms actuator lag" if claim.lag else ""
    if claim.delay == 0:
        return "no lag" + actuator
    samples = "one sample" if claim.delay == 1 else f"{claim.delay} samples"
    return f"{samples} of {_MEASURED[claim.measurement]} lag{actuator}"


def _jitter(controller: Controller, claim: MarginClaim, options: MarginOptions
            ) -> tuple[dict | None, str]:
    """The delay requirement of the claim's jitter (None without jitter) and its words
    for the detail."""
    if not claim.jitter:
        return None, ""
    found = delay_requirement(controller, claim.rate, claim.delay, claim.measurement,
                              claim.jitter, options)
    margin = ("none (no delay destabilizes)" if found["margin"] is None else
              f"{found['margin'] * 1e3:.4g} ms")
    return found, (f"; the jitter of +-{claim.jitter:g} of the period adds at most "
                   f"{found['jitter_delay'] * 1e3:.4g} ms of delay ((delay + 1) jitter / "
                   f"rate), a delay bound of {found['bound'] * 1e3:.4g} ms on the measured "
                   f"{_MEASURED[claim.measurement]} against the continuous loop's delay "
                   f"margin {margin} (numeric): "
                   + ("the margin exceeds it" if found["holds"] else "the margin FALLS "
                      "SHORT of it"))


def _status(stable: bool, rigorous: bool) -> str:
    """A margin claim's status from what the numbers found and whether the balls decide
    it."""
    return ("proven" if rigorous else "holds-numerically") if stable else "falsified"


def _decided(verdict: str | None, stable: bool) -> bool:
    """Whether the enclosures' verdict decides what the numbers found (proven for a
    stable loop, refuted for an unstable one)."""
    return verdict == ("proven" if stable else "refuted")


def _sampled_verdict(spectral: bool, requirement: dict | None, verdict: str
                     ) -> tuple[bool, bool]:
    """(stable, rigorous) of a sampled claim from the exact Schur-Cohn verdict, the
    jitter's delay requirement (None without jitter) and the enclosures' verdict: a
    requirement is numeric, so a stable loop with jitter is never rigorous."""
    stable = spectral and (requirement is None or requirement["holds"])
    return stable, _decided(verdict, spectral) and (requirement is None or not spectral)


def _continuous(controller: Controller, claim: MarginClaim, options: MarginOptions
                ) -> ClaimResult:
    inner = inner_loop(controller, options)
    stable, exact = inner["hurwitz"], inner["exact"] is not None
    enclosed = None if exact or inner["decoupled"] else enclosed_inner_loop(controller,
                                                                           options)
    rigorous = exact or (enclosed is not None and _decided(enclosed["verdict"], stable))
    slowest = inner["eigenvalues"][0]
    least = max(inner["eigenvalues"], key=lambda pair: (pair[1] >= 0, _minus_damping(pair)))
    figures = (f"damping {inner['damping']:.3g} at {_complex(least).replace(' + ', ' +- ')} "
               "1/s" if stable else f"eigenvalue {_complex(slowest)} 1/s")
    how = ("proven exactly" if exact else f"proven in ball arithmetic at {options.points} "
           "frozen points" if rigorous else "no counterexample found")
    summary = f"{how}: {figures}" if stable else f"fails: {figures}"
    eigenvalues = ", ".join(_complex(pair) for pair in inner["eigenvalues"])
    detail = (f"A = dz_dot/dz by AD for z = [{', '.join(inner['state'])}] at zero error "
              f"(every nonlinearity, e.g. tanh(kappa S), linearized there); eigenvalues "
              f"{eigenvalues} 1/s; damping {inner['damping']:.4g}; ")
    if inner["decoupled"]:
        detail += (f"dz_dot does not depend on q_e or the reference (largest "
                   f"|dz_dot/d(q_e, nu_r, nu_r_dot, nu_r_ddot)| relative to 1 + |A|: "
                   f"{inner['coupling']:.1e} at random points), so the loop is autonomous "
                   "and LTI once linearized; ")
        detail += (f"A in rational arithmetic at q_e = 0, v_r = 1 m/s (parameters as their "
                   f"decimal rationals), its characteristic polynomial tested exactly: "
                   f"{inner['exact']}" if exact else
                   "A is not rational at q_e = 0, v_r = 1 m/s: eigenvalues numerically")
    else:
        detail += (f"dz_dot depends on the outer loop (relative coupling "
                   f"{inner['coupling']:.3g}): A frozen along the nominal run, worst at t = "
                   f"{inner['t']:.4g} s; eigenvalues numerically")
    if enclosed is not None:
        detail += (f"; each frozen A enclosed in ball arithmetic (its AD Jacobian, every "
                   f"operation rounded outward) and its eigenvalues enclosed (Arb): the "
                   f"largest real part is at most {enclosed['worst_upper']:.6g} 1/s (t = "
                   f"{enclosed['t_worst']:.4g} s) over the {options.points} points, "
                   + {"proven": "Hurwitz at every one, proven",
                      "refuted": "an eigenvalue right of the axis, proven",
                      "undecided": "the enclosures do not decide"}[enclosed["verdict"]])
    status = _status(stable, rigorous)
    counterexample = None if stable else {"t": inner["t"] or 0.0,
                                          "max_real_part": slowest[0]}
    check = CheckResult(summary, stable, stable and rigorous, slowest[0])
    numbers = {key: inner[key] for key in ("state", "eigenvalues", "damping", "decoupled",
                                           "coupling", "exact", "A")}
    numbers["enclosed"] = enclosed
    return ClaimResult(claim, status, detail, [check], counterexample,
                       numbers=jsonable(numbers), summary=summary)


def _gershgorin(enclosed: dict) -> int:
    """How many frozen points needed Gershgorin's discs (Arb's balls did not isolate)."""
    return sum(p["method"].startswith("Gershgorin") for p in enclosed["points"])


def _sampled(controller: Controller, claim: MarginClaim, options: MarginOptions
             ) -> ClaimResult:
    options = replace(options, actuator_lag=claim.lag)
    found = sampled_loop(controller, claim.rate, claim.delay, claim.measurement, options)
    enclosed = enclosed_sampled_loop(controller, claim.rate, claim.delay, claim.measurement,
                                     options)
    found["enclosed"] = enclosed
    requirement, timing = _jitter(controller, claim, options)
    found["delay_requirement"] = requirement
    radius, spectral = found["spectral_radius"], found["stable"]
    stable, rigorous = _sampled_verdict(spectral, requirement, enclosed["verdict"])
    where = f"at {claim.rate:g} Hz, {_lag(claim)}"
    bound = (f", proven: at most {enclosed['worst_upper']:.6g} in ball arithmetic"
             if stable and rigorous else "")
    short = spectral and not stable  # the delay margin falls short of the jitter's bound
    summary = (f"spectral radius {radius:.5g} < 1 {where}{bound}" if stable else
               f"fails: the delay margin is below the delay bound of +-{claim.jitter:g} "
               f"jitter {where}" if short else
               f"fails: spectral radius {radius:.5g} >= 1 {where}"
               + (", proven in ball arithmetic" if rigorous else ""))
    lag = (f"{_lag(claim)}, modelled by buffer states holding the nominal past samples"
           if claim.delay else _lag(claim))
    if claim.lag:
        lag += (" (the lagged torque a state, exact over each sample as dcl_actuators.c "
                "applies it: the lag's mean held, its end value carried)")
    largest = ", ".join(_complex(pair) for pair in found["eigenvalues"])
    detail = (f"Jacobian of the sampled step map by AD (the generated controller step: "
              f"state advanced first from the measurement, torque from the advanced state, "
              f"held while the plant is integrated by RK4 in {options.substeps} substeps; "
              f"{lag}), frozen at {options.points} points over {options.span:.4g} s of the "
              f"nominal run on the {options.reference}: worst spectral radius "
              f"{radius:.6g} at t = {found['t']:.4g} s (decay rate "
              f"{_rate(found['decay_rate'])} 1/s; with {2 * options.substeps} substeps "
              f"{found['spectral_radius_2x_substeps']:.6g}); eigenvalues of largest modulus "
              f"there {largest}; the Schur-Cohn recursion on the exact characteristic "
              f"polynomial of the computed Jacobian: {found['schur_cohn']}; rigorous: the "
              f"Jacobian at each frozen point enclosed in ball arithmetic (the step and its "
              f"AD Jacobian, every operation rounded outward; entries within "
              f"{enclosed['entry_radius']:.2g}), its eigenvalues enclosed (Arb; Gershgorin "
              f"after a similarity at {_gershgorin(enclosed)} of the {options.points} "
              f"points): the spectral radius is at most {enclosed['worst_upper']:.7g} (t = "
              f"{enclosed['t_worst']:.4g} s)"
              + {"proven": ", below 1 at every point: proven at the frozen points (the "
                           "sample's flow as the model's RK4; the states of the nominal run)",
                 "refuted": ", above 1 at a point: falsified, proven",
                 "undecided": ", the enclosures do not decide: numeric"}[enclosed["verdict"]])
    detail += timing
    if (radius < 1) != spectral:
        detail += "; the eigenvalues disagree with the exact test: undecided within rounding"
    counterexample = (None if stable else {"t": found["t"], "spectral_radius": radius}
                      if not short else {"delay_margin": requirement["margin"],
                                         "delay_bound": requirement["bound"]})
    check = CheckResult(summary, stable, stable and rigorous, radius)
    return ClaimResult(claim, _status(stable, rigorous), detail, [check],
                       jsonable(counterexample), numbers=jsonable(found), summary=summary)


def verify_margin_claim(controller: Controller, claim: MarginClaim,
                        options: MarginOptions | None = None) -> ClaimResult:
    """Decide one margin claim of ``controller``.

    Parameters
    ----------
    controller : Controller
        The controller that declares it.
    claim : MarginClaim
        The claim.
    options : MarginOptions, optional
        Reference, frozen points, substeps (default: the defaults, with the
        controller's default gains and the paper's robot).

    Returns
    -------
    ClaimResult
        Its status, the finding with its number (``summary``), the details and the
        figures (``numbers``).
    """
    options = options or MarginOptions()
    return (_continuous if claim.rate == 0 else _sampled)(controller, claim, options)


def _bounds_verdict(enclosed: dict, key: str, limit: float) -> str:
    """The verdict the stored bounds of every frozen point give (a bound stored as None,
    JSON's non-finite, as the infinity it was)."""
    points = [{f"{key}_lower": -math.inf if p[f"{key}_lower"] is None else p[f"{key}_lower"],
               f"{key}_upper": math.inf if p[f"{key}_upper"] is None else p[f"{key}_upper"]}
              for p in enclosed["points"]]
    return _verdict(points, key, limit)


def recheck_margin_claim(claim: MarginClaim, result: ClaimResult) -> bool:
    """Whether a stored margin claim's result agrees with its own figures: the
    enclosures' verdict with the bounds at every frozen point, and the status, the
    check and the counterexample with that verdict and the numeric findings (the
    exact Schur-Cohn verdict, the jitter's delay requirement, the exact Hurwitz test),
    by the rules that decided it.  The enclosures themselves are not recomputed (that
    costs what deciding does): the cache key holds every input and the source.

    Parameters
    ----------
    claim : MarginClaim
        The claim.
    result : ClaimResult
        Its stored result.

    Returns
    -------
    bool
        True when it is consistent; False sends the claim to be decided afresh.
    """
    numbers = result.numbers
    try:
        (check,) = result.checks
        enclosed = numbers["enclosed"]
        if claim.rate == 0:
            stable = check.ok
            if enclosed is not None and enclosed["verdict"] != _bounds_verdict(
                    enclosed, "real", 0.0):
                return False
            rigorous = numbers["exact"] is not None or (
                enclosed is not None and _decided(enclosed["verdict"], stable))
        else:
            if enclosed["verdict"] != _bounds_verdict(enclosed, "radius", 1.0):
                return False
            stable, rigorous = _sampled_verdict(numbers["stable"],
                                                numbers["delay_requirement"],
                                                enclosed["verdict"])
    except (KeyError, TypeError, ValueError):
        return False
    return (check.ok == stable and check.proven == (stable and rigorous)
            and result.status.value == _status(stable, rigorous)
            and (result.counterexample is None) == stable)
