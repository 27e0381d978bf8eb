"""The verifier of symbolic claims: checks every :class:`dcl_sym.Claim` by randomized
evaluation, numerical search for the maximum of each Lyapunov derivative (IPOPT,
multistart) and exact proofs in SymPy.  Its verdicts are :class:`dcl_sym.core.checks.Status`
members; the search box, the positive symbols and the values a counterexample is first
sought at come from the claim's controller (:attr:`dcl_sym.Claim.controller`), never
from a controller named here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np
import sympy

from ..controllers.base import ROBOT_POSITIVE
from ..core.checks import Check, CheckKind, Claim, MarginClaim, RegionClaim, Status
from ..core.params import ROBOT_NAMES, RobotParams
from ..errors import ParameterError
from ..machine import check_fits
from .bridge import sx_to_sympy
from .prover import prove_nonpositive, prove_zero, simplify_residual

__all__ = [
    "BOX", "CheckResult", "ClaimResult", "VerifyOptions", "claim_box", "claim_positive",
    "evaluate", "to_sympy", "verify_claim",
]

#: Default search box of the toolkit's shared symbols (:mod:`dcl_sym.core.symbols`), by
#: name: (low, high).  Robot parameters range over positive values (d over both signs);
#: states and reference signals over a neighbourhood of the paper's scenario.  A
#: controller's own symbols are boxed by its descriptor
#: (:attr:`dcl_sym.controllers.Controller.search_box`), a claim's by the claim.
BOX: dict[str, tuple[float, float]] = {
    "m": (0.5, 20.0),
    "I": (0.01, 2.0),
    "R": (0.05, 1.0),
    "r": (0.02, 0.5),
    "d": (-0.3, 0.3),
    "t": (0.0, 20.0),
    **{n: (-3.0, 3.0) for n in ("x", "y", "x_r", "y_r", "x_e", "y_e")},
    **{n: (-math.pi, math.pi) for n in ("theta", "theta_r", "theta_e")},
    **{n: (-2.0, 2.0) for n in ("v", "omega", "v_c", "omega_c", "v_r", "omega_r")},
    **{n: (-3.0, 3.0) for n in ("v_r_dot", "omega_r_dot", "v_r_ddot", "omega_r_ddot",
                                "nu_c_dot_0", "nu_c_dot_1")},
    **{n: (-60.0, 60.0) for n in ("tau_l", "tau_r", "tau_dl", "tau_dr")},
    **{n: (-20.0, 20.0) for n in ("tau_dl_dot", "tau_dr_dot")},
}


#: Bytes a check holds per random sample: up to 64 symbols and outputs (the claims have
#: at most 51), float64, each held about four times (the draws, the points, the values,
#: their errors).
SAMPLE_BYTES = 8 * 64 * 4



def claim_box(claim: Claim) -> dict[str, tuple[float, float]]:
    """The search box of a claim's symbols: :data:`BOX`, its controller's
    (:attr:`dcl_sym.controllers.Controller.search_box`), then the claim's own."""
    own = claim.controller.search_box if claim.controller is not None else {}
    return {**BOX, **own, **claim.box}


def claim_positive(claim: Claim) -> frozenset[str]:
    """The symbols a claim's exact proofs take as positive: the robot's, its
    controller's positive gains (:attr:`dcl_sym.controllers.Controller.positive`) and
    the claim's own."""
    own = claim.controller.positive if claim.controller is not None else ROBOT_POSITIVE
    return own | claim.positive


def _pinned(claim: Claim) -> dict[str, tuple[float, float]]:
    """The paper's robot and the claim's controller's default gains, as a degenerate
    box: counterexamples are first sought there, since a claim that fails at the
    controller's own values says the most."""
    values = (claim.controller.defaults if claim.controller is not None else
              {n: float(getattr(RobotParams(), n)) for n in ROBOT_NAMES})
    return {n: (v, v) for n, v in values.items()}


def check_levels(name: str, levels: object) -> None:
    """Refuse ``levels`` (the parameter ``name``) unless it is a non-empty tuple of finite
    numbers > 0 [m^2] (a region claim's levels: :class:`VerifyOptions`,
    :class:`dcl_sym.verify.region_level.LevelOptions`)."""
    if not (isinstance(levels, tuple) and levels and all(
            isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
            and c > 0 for c in levels)):
        raise ParameterError(f"`{name}` must be a non-empty tuple of finite numbers > 0, "
                             f"got {levels!r}")


@dataclass(frozen=True)
class VerifyOptions:
    """How hard the verifier looks.

    Parameters
    ----------
    samples : int
        Random points per check (>= 1000 for the report); as many as fit in half of the
        machine's memory (:data:`SAMPLE_BYTES` each).
    starts : int
        IPOPT starts per sign check.
    exact : bool
        Attempt exact SymPy proofs.
    seed : int
        Seed of the random points, >= 0 (results are reproducible).
    region_levels : tuple of float
        The levels [m^2] at which a region claim's torque side is tried, the largest
        first (:attr:`dcl_sym.verify.region_level.LevelOptions.torque_levels`).
    region_evaluations : int
        The affine evaluations the torque side may spend at one level, >= 1.

    Raises
    ------
    ParameterError
        A count or seed that is not a whole number in range, samples that would not fit
        in memory (refused before any is drawn), or levels that are not numbers > 0.

    Examples
    --------
    >>> from dcl_sym import VerifyOptions
    >>> VerifyOptions(samples=200, starts=2, exact=False)  # doctest: +NORMALIZE_WHITESPACE
    VerifyOptions(samples=200, starts=2, exact=False, seed=0, region_levels=(0.003,),
                  region_evaluations=2000)
    """

    samples: int = 2000
    starts: int = 8
    exact: bool = True
    seed: int = 0
    region_levels: tuple[float, ...] = (0.003,)
    region_evaluations: int = 2000

    def __post_init__(self) -> None:
        check_levels("region_levels", self.region_levels)
        for name, least in (("samples", 1), ("starts", 0), ("seed", 0),
                            ("region_evaluations", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ParameterError(f"`{name}` must be an integer >= {least}, got {value!r}")
        check_fits(self.samples * SAMPLE_BYTES, f"{self.samples:,} samples per check "
                   f"(about {SAMPLE_BYTES} B each)", "", "give fewer --samples (2000 is the "
                   "default)", ParameterError)


@dataclass
class CheckResult:
    """Outcome of one check: ``ok`` (no counterexample), ``proven`` (exactly),
    ``counterexample`` (symbol name -> value) with the ``value`` found there, and for
    sign checks the ``definiteness``."""

    what: str
    ok: bool
    proven: bool
    value: float
    counterexample: dict[str, float] | None = None
    definiteness: str | None = None
    witness: dict[str, float] | None = None
    residual: sympy.Expr | None = None
    at_defaults: bool = False


@dataclass
class ClaimResult:
    """Outcome of a claim, as reported in ``build/verify.json``.

    Parameters
    ----------
    claim : Claim or MarginClaim
        The claim checked.
    status : Status or str
        The verdict (:class:`dcl_sym.core.checks.Status`; a string is taken as the
        status of that value, any other refused).
    detail : str
        What each check found, in words (the report's details).
    checks : list of CheckResult
        The outcome of each of the claim's checks, as stated.
    counterexample : dict of str to float or None
        Symbol name -> value (in the symbol's SI unit) at which the claim as stated
        fails; None when no check fails.
    condition_checks : list of CheckResult
        For a ``conditional`` claim: the outcome of each check under the condition;
        empty otherwise.
    display : dict of str to sympy.Expr
        The claim's ``display`` expressions, simplified, by label (empty without exact
        proofs).
    numbers : dict or None
        For a numeric claim (:class:`dcl_sym.core.checks.MarginClaim`): the figures it
        was decided on (spectral radius, eigenvalues, ...), JSON-ready; None otherwise.
    summary : str or None
        For a numeric claim: the finding in a few words, with its number (the report's
        table shows it); None: the report words the finding from the checks.

    Examples
    --------
    >>> from dcl_sym import VerifyOptions, all_claims, verify_claim
    >>> eq15 = next(c for c in all_claims() if c.id == "eq15")
    >>> result = verify_claim(eq15, VerifyOptions(samples=100, starts=1))
    >>> result.as_json()["status"], result.as_json()["equations"]
    ('proven', '(15), Theorem 3')
    """

    claim: Claim | MarginClaim | RegionClaim
    status: Status
    detail: str
    checks: list[CheckResult] = field(default_factory=list)
    counterexample: dict[str, float] | None = None
    condition_checks: list[CheckResult] = field(default_factory=list)
    display: dict[str, sympy.Expr] = field(default_factory=dict)
    numbers: dict | None = None
    summary: str | None = None

    def __post_init__(self) -> None:
        self.status = Status(self.status)

    def as_json(self) -> dict:
        return {
            "id": self.claim.id,
            "equations": self.claim.equations,
            "statement": self.claim.statement,
            "status": self.status.value,
            "detail": self.detail,
            "condition": self.claim.condition_text if self.status == "conditional" else None,
            "counterexample": self.counterexample,
            "numbers": self.numbers,
        }


def _symbols(exprs: list[ca.SX]) -> list[ca.SX]:
    found: dict[str, ca.SX] = {}
    for e in exprs:
        for s in ca.symvar(e):
            found[s.name()] = s
    return [found[n] for n in sorted(found)]


def _bounds(names: list[str], box: Mapping[str, tuple[float, float]]) -> np.ndarray:
    missing = [n for n in names if n not in box]
    if missing:
        raise KeyError(f"no search box for symbol(s) {missing}: box them in the claim, in "
                       "its controller's descriptor (and set the claim's `controller`), or "
                       "in BOX for a symbol shared by all")
    return np.array([box[n] for n in names], dtype=float)


def evaluate(expr: ca.SX, values: Mapping[str, float]) -> np.ndarray:
    """Evaluate an SX expression at named values (every free symbol must be given)."""
    syms = _symbols([expr])
    missing = [s.name() for s in syms if s.name() not in values]
    if missing:
        raise KeyError(f"values missing for {missing}")
    f = ca.Function("f", syms, [expr])
    return np.array(f(*[values[s.name()] for s in syms])).reshape(-1)


def _sample(f: ca.Function, bounds: np.ndarray, n: int, rng: np.random.Generator) -> tuple:
    points = bounds[:, 0:1] + (bounds[:, 1:2] - bounds[:, 0:1]) * rng.random((len(bounds), n))
    out = f.map(n)(points)
    outs = out if isinstance(out, (list, tuple)) else [out]
    return points, [np.array(o) for o in outs]


def to_sympy(expr: ca.SX, positive: frozenset[str] = ROBOT_POSITIVE) -> sympy.Matrix:
    """An SX expression as SymPy, over its own free symbols (those named in
    ``positive`` positive, the others real)."""
    return sx_to_sympy(expr, _symbols([expr]), positive=positive)


def _exact_zero(expr: ca.SX, positive: frozenset[str]) -> tuple[bool, sympy.Expr | None]:
    """Exact proof that every element vanishes; else the simplified residual (the
    first nonzero element, or the vector of them)."""
    matrix = to_sympy(expr, positive)
    if all(prove_zero(e, positive=positive) for e in matrix):
        return True, None
    residual = sympy.Matrix([simplify_residual(e, positive=positive) for e in matrix])
    return False, residual[0] if residual.shape == (1, 1) else residual


def _check_zero(check: Check, box, opts: VerifyOptions, rng,
                positive: frozenset[str]) -> CheckResult:
    expr = ca.vec(check.expr)
    scale = ca.vec(check.scale) if check.scale is not None else ca.SX.zeros(expr.shape)
    syms = _symbols([expr, scale])
    if not syms:  # a constant
        value = float(np.max(np.abs(np.array(ca.evalf(expr)))))
        ok = value == 0.0
        return CheckResult(check.what, ok, ok, value, counterexample=None if ok else {})
    names = [s.name() for s in syms]
    f = ca.Function("f", [ca.vertcat(*syms)], [ca.fabs(expr) / (1 + ca.fabs(scale))])
    points, (err,) = _sample(f, _bounds(names, box), opts.samples, rng)
    worst = np.nanmax(err, axis=0)
    k = int(np.nanargmax(worst))
    value = float(worst[k])
    if not np.isfinite(value) or value > 1e-9:
        point = dict(zip(names, map(float, points[:, k]), strict=True))
        residual = None
        if opts.exact:
            _, residual = _exact_zero(check.exact if check.exact is not None else check.expr,
                                      positive)
        return CheckResult(check.what, False, False, value, counterexample=point, residual=residual)
    proven = False
    if opts.exact:
        proven, _ = _exact_zero(check.exact if check.exact is not None else check.expr,
                                positive)
    return CheckResult(check.what, True, proven, value)


def _maximize(expr: ca.SX, syms: list[ca.SX], bounds: np.ndarray, definite: list[int],
              starts: np.ndarray, radius: float) -> tuple[float, np.ndarray | None]:
    """Largest value of ``expr`` found by IPOPT from each start, subject to
    |z_definite| >= radius."""
    z = ca.vertcat(*syms)
    nlp = {"x": z, "f": -expr}
    lbg, ubg = [], []
    if definite:
        nlp["g"] = ca.sumsqr(z[definite])
        lbg, ubg = [radius**2], [ca.inf]
    solver = ca.nlpsol("search", "ipopt", nlp, {
        "print_time": False,
        "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 300, "tol": 1e-12},
    })
    g = ca.Function("g", [z], [expr])
    best, best_x = -np.inf, None
    # every start, then the best point once more (polishes a maximum that is ~0)
    for x0 in [*starts.T, None]:
        if x0 is None:
            if best_x is None:
                break
            x0 = best_x
        sol = solver(x0=x0, lbx=bounds[:, 0], ubx=bounds[:, 1], lbg=lbg, ubg=ubg)
        x = np.clip(np.array(sol["x"]).reshape(-1), bounds[:, 0], bounds[:, 1])
        if definite and np.sum(x[definite] ** 2) < radius**2 * (1 - 1e-6):
            continue
        value = float(g(x))
        if np.isfinite(value) and value > best:
            best, best_x = value, x
    return best, best_x


def _check_nonpositive(check: Check, box, opts: VerifyOptions, rng, identity_proven: bool,
                       positive: frozenset[str]) -> CheckResult:
    syms = _symbols([check.expr])
    names = [s.name() for s in syms]
    for n in check.definite_in:  # a Lyapunov variable the derivative does not depend on
        if n not in names:
            syms.append(ca.SX.sym(n))
            names.append(n)
    bounds = _bounds(names, box)
    definite = [names.index(n) for n in check.definite_in]
    f = ca.Function("f", [ca.vertcat(*syms)], [check.expr])
    points, (values,) = _sample(f, bounds, opts.samples, rng)
    values = values.reshape(-1)
    scale = 1.0 + float(np.nanmedian(np.abs(values)))
    radius = 0.05 * float(np.min(bounds[definite, 1] - bounds[definite, 0])) if definite else 0.0
    if definite:
        outside = np.sum(points[definite] ** 2, axis=0) >= radius**2
    else:
        outside = np.ones(values.shape, dtype=bool)
    candidates = np.where(np.isfinite(values), values, np.inf)
    best_sample = int(np.argmax(np.where(outside, candidates, -np.inf)))
    best, best_x = float(candidates[best_sample]), points[:, best_sample]
    if opts.starts:
        order = np.argsort(-np.where(outside, candidates, -np.inf))
        n_top = max(1, opts.starts // 2)
        starts = np.hstack([
            points[:, order[:n_top]],
            points[:, rng.integers(0, points.shape[1], opts.starts - n_top)],
        ])
        found, found_x = _maximize(check.expr, syms, bounds, definite, starts, radius)
        if found > best:
            best, best_x = found, found_x
    point = dict(zip(names, map(float, best_x), strict=True))
    positive_tol = 1e-9 * scale
    zero_tol = 1e-6 * scale
    if not np.isfinite(best) or best > positive_tol:
        return CheckResult(check.what, False, False, best, counterexample=point,
                           definiteness="indefinite")
    definiteness = "negative semidefinite" if best > -zero_tol else "negative definite"
    if check.strict and definiteness == "negative semidefinite":
        return CheckResult(check.what, False, False, best, counterexample=point,
                           definiteness=definiteness)
    proven = False
    if opts.exact and identity_proven:
        target = check.exact if check.exact is not None else check.expr
        (expr_sympy,) = to_sympy(target, positive)
        proven = prove_nonpositive(expr_sympy, positive=positive)
    witness = point if definiteness == "negative semidefinite" else None
    return CheckResult(check.what, True, proven, best, definiteness=definiteness,
                       witness=witness)


def _apply_condition(claim: Claim, parts: tuple) -> Claim:
    """The claim with the substitutions of the given condition parts made."""
    subs = {n: value for _, part in parts for n, value in part.items()}
    names = {s.name(): s for c in claim.checks for s in ca.symvar(c.expr)}
    olds = [names[n] for n in subs if n in names]
    news = [ca.SX(subs[n]) for n in subs if n in names]

    def sub(e: ca.SX | None) -> ca.SX | None:
        return None if e is None else ca.substitute([e], olds, news)[0]

    checks = tuple(
        replace(c, expr=sub(c.expr), scale=sub(c.scale), exact=sub(c.exact))
        for c in claim.checks
    )
    return replace(claim, checks=checks, condition=())


def _run_check(check: Check, box, opts, rng, identity_proven: bool,
               positive: frozenset[str]) -> CheckResult:
    if check.kind is CheckKind.ZERO:
        return _check_zero(check, box, opts, rng, positive)
    if check.kind is CheckKind.NONPOSITIVE:
        return _check_nonpositive(check, box, opts, rng, identity_proven, positive)
    raise ParameterError(f"check `{check.what}`: no decision procedure for kind "
                         f"{check.kind!r}")


def _run_checks(claim: Claim, opts: VerifyOptions, first_failure: bool = False
                ) -> list[CheckResult]:
    """Every check over the box; a failing check is searched again with the robot and
    gains pinned to the paper's values, whose counterexample is preferred.  With
    ``first_failure`` the checks stop at the first that fails, unsearched again (all
    that is asked is whether every check holds)."""
    rng = np.random.default_rng(opts.seed)
    box = claim_box(claim)
    pinned = {**box, **_pinned(claim)}
    quick = replace(opts, exact=False)
    positive = claim_positive(claim)
    results: list[CheckResult] = []
    for check in claim.checks:
        identity = all(r.proven for r, c in zip(results, claim.checks, strict=False)
                       if c.kind is CheckKind.ZERO)
        result = _run_check(check, box, opts, rng, identity, positive)
        if not result.ok and first_failure:
            return [*results, result]
        if not result.ok:
            at_paper = _run_check(check, pinned, quick, rng, identity, positive)
            if not at_paper.ok:
                result.counterexample, result.value = at_paper.counterexample, at_paper.value
                result.definiteness = at_paper.definiteness
                result.at_defaults = True
        results.append(result)
    return results


def _fmt(point: Mapping[str, float] | None) -> str:
    if not point:
        return ""
    return ", ".join(f"{k}={v:.4g}" for k, v in point.items())


_RESIDUAL_CHARS = 200


def _describe(results: list[CheckResult]) -> str:
    parts = []
    for r in results:
        if not r.ok:
            text = f"{r.what}: FAILS"
            where = " at the default parameter values" if r.at_defaults else ""
            if r.definiteness:
                text += f" ({r.definiteness}: value {r.value:.4g}{where})"
            else:
                text += f" (relative residual {r.value:.3g}{where})"
            if r.residual is not None:
                residual = str(r.residual)
                if len(residual) > _RESIDUAL_CHARS:
                    residual = residual[:_RESIDUAL_CHARS] + "... (in full in verify.md)"
                text += f"; residual = {residual}"
        else:
            text = f"{r.what}: {'proven' if r.proven else 'holds numerically'}"
            if r.definiteness:
                text += f", {r.definiteness}"
                if r.witness:
                    text += f" (= {r.value:.2g} at {_fmt(r.witness)})"
        parts.append(text)
    return "; ".join(parts)


def _necessity(claim: Claim, opts: VerifyOptions) -> str:
    """For a condition of several parts: which part, dropped, makes the claim fail."""
    if len(claim.condition) < 2:
        return ""
    quick = replace(opts, exact=False)
    needed = []
    for k, (text, _) in enumerate(claim.condition):
        rest = claim.condition[:k] + claim.condition[k + 1:]
        dropped = _run_checks(_apply_condition(claim, rest), quick, first_failure=True)
        verdict = "not needed" if all(r.ok for r in dropped) else "needed"
        needed.append(f"{text.split(' (')[0]}: {verdict}")
    return "; each part of the condition dropped in turn: " + ", ".join(needed)


def verify_claim(claim: Claim, opts: VerifyOptions | None = None) -> ClaimResult:
    """Check one claim; see the module docstring for the statuses.

    Parameters
    ----------
    claim : Claim
        The claim to check.
    opts : VerifyOptions or None
        Sample counts, IPOPT starts, exact proofs and seed; None: the defaults.

    Returns
    -------
    ClaimResult
        The status, the outcome of every check and a counterexample where one fails.

    Examples
    --------
    >>> from dcl_sym import VerifyOptions, all_claims, verify_claim
    >>> thm1 = next(c for c in all_claims() if c.id == "thm1")
    >>> result = verify_claim(thm1, VerifyOptions(samples=200, starts=2, exact=False))
    >>> result.status.value, result.counterexample is not None
    ('falsified', True)
    """
    opts = opts or VerifyOptions()
    results = _run_checks(claim, opts)
    display = {}
    if opts.exact:
        positive = claim_positive(claim)
        for label, expr in claim.display.items():
            (e,) = to_sympy(expr, positive)
            display[label] = simplify_residual(e, positive=positive)
    # the counterexample of a failed sign claim first: the theorem's conclusion fails there
    failed = next((r for r in results if not r.ok and r.definiteness),
                  next((r for r in results if not r.ok), None))
    detail = _describe(results)
    if display:
        detail += "; " + "; ".join(f"{k} = {v}" for k, v in display.items())
    if failed is None:
        status = Status.PROVEN if all(r.proven for r in results) else Status.HOLDS_NUMERICALLY
        return ClaimResult(claim, status, detail, results, None, display=display)
    if claim.condition:
        conditioned = _run_checks(_apply_condition(claim, claim.condition), opts)
        if all(r.ok for r in conditioned):
            how = "proven" if all(r.proven for r in conditioned) else "holds numerically"
            detail += f"; under the condition: {how} ({_describe(conditioned)})"
            detail += _necessity(claim, opts)
            return ClaimResult(claim, Status.CONDITIONAL, detail, results, failed.counterexample,
                               conditioned, display)
        detail += f"; still fails under the condition ({_describe(conditioned)})"
    return ClaimResult(claim, Status.FALSIFIED, detail, results, failed.counterexample,
                       display=display)
