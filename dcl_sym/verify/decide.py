"""One interface decides every kind of claim: :func:`decide` (one claim) and
:func:`decide_all` (many, in parallel, through a cache of certificates).

A kind of claim is decided by its :class:`Procedure`, registered by the claim's class in
:data:`PROCEDURES`: the symbolic checks of :class:`dcl_sym.Claim`
(:func:`dcl_sym.verify.engine.verify_claim`), the margin claims
(:func:`dcl_sym.verify.margin_claims.verify_margin_claim`) and the region claims
(:func:`dcl_sym.verify.region_claims.verify_region_claim`).  A new decision procedure
plugs in with :func:`register`; the parallel decision and the cache are the same for all.

**The cache.**  Each claim is keyed by a content hash of what decides it
(:meth:`Procedure.inputs`: its expressions, serialized, its search box and positive
symbols, the verifier's options, and the source of the code that decides it).  A
decided claim is stored under that key (``<cache>/<key>.pkl``, written atomically); a
later run whose key matches takes the stored result instead of searching again, after
the procedure's :meth:`Procedure.recheck` has re-checked it from its certificate (the
counterexamples re-evaluated, for instance).  A result that fails its re-check, or a
file that cannot be read, is decided afresh; a changed claim has another key.  Runs on
the same cache take turns (:func:`dcl_sym.fileio.locked`): a second run started while
the first decides waits for it, then takes its results instead of deciding them twice.

**In parallel.**  Claims not in the cache are decided by ``jobs`` worker processes
(forked, so the claims built once are shared), the most expensive first (the last run's
times, kept in the cache; else an estimate from the claim's size).
"""

from __future__ import annotations

import functools
import hashlib
import json
import multiprocessing
import os
import pickle
import time
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, fields, replace
from pathlib import Path

import casadi as ca
import numpy as np
import sympy

from ..core.checks import CheckKind, Claim, MarginClaim, RegionClaim, Status
from ..errors import ParameterError
from ..fileio import atomic_write_bytes, locked
from .engine import ClaimResult, VerifyOptions, claim_box, claim_positive, evaluate, verify_claim
from .margin_claims import recheck_margin_claim, verify_margin_claim
from .region import RegionOptions
from .region_claims import recheck_region_claim, verify_region_claim
from .region_level import LevelOptions

__all__ = ["PROCEDURES", "Procedure", "decide", "decide_all", "level_effort", "region_effort",
           "register"]

_PACKAGE = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Procedure:
    """How one kind of claim is decided.

    Parameters
    ----------
    decide : callable
        ``decide(claim, opts) -> ClaimResult``, with ``opts`` the verifier's
        :class:`dcl_sym.VerifyOptions`.
    inputs : callable
        ``inputs(claim, opts) -> bytes``: everything that decides the claim, serialized
        (the cache key is its hash, with the source of ``sources``).
    sources : tuple of str
        The modules (paths under ``dcl_sym/``, ``"*"`` for the whole package) whose
        code decides the claim: a change in them changes the key.
    recheck : callable, optional
        ``recheck(claim, result) -> bool``: re-checks a stored result from its
        certificate before it is used; None: the key alone.
    cost : callable
        ``cost(claim) -> float``: an estimate of the time to decide [s], for the order
        of a run whose times are not known yet.
    """

    decide: Callable[[object, VerifyOptions], ClaimResult]
    inputs: Callable[[object, VerifyOptions], bytes]
    sources: tuple[str, ...]
    recheck: Callable[[object, ClaimResult], bool] | None = None
    cost: Callable[[object], float] = lambda claim: 1.0


#: The decision procedure of each kind of claim, by the claim's class.
PROCEDURES: dict[type, Procedure] = {}


def register(kind: type, procedure: Procedure) -> None:
    """Decide claims of class ``kind`` by ``procedure`` (replacing any before)."""
    PROCEDURES[kind] = procedure


def _procedure(claim: object) -> Procedure:
    procedure = PROCEDURES.get(type(claim))
    if procedure is None:
        known = ", ".join(k.__name__ for k in PROCEDURES)
        raise ParameterError(f"no decision procedure for a claim of type "
                             f"{type(claim).__name__} ({getattr(claim, 'id', claim)!r}); "
                             f"known: {known}")
    return procedure


def decide(claim: Claim | MarginClaim | RegionClaim,
           opts: VerifyOptions | None = None) -> ClaimResult:
    """Decide one claim of any kind by its procedure (:data:`PROCEDURES`).

    Parameters
    ----------
    claim : Claim, MarginClaim or RegionClaim
        The claim; a margin or region claim must carry its ``controller``.
    opts : VerifyOptions, optional
        How hard to look (default: :class:`dcl_sym.VerifyOptions`).

    Returns
    -------
    ClaimResult
        The verdict.

    Raises
    ------
    ParameterError
        A claim of a kind no procedure decides, or one that names no controller where
        its procedure needs it.

    Examples
    --------
    >>> import casadi as ca
    >>> from dcl_sym import Check, Claim
    >>> from dcl_sym import decide
    >>> x = ca.SX.sym("x")
    >>> decide(Claim("sq", "-", "x^2 >= 0", (Check("nonpositive", "-x^2 <= 0", -x**2),)),
    ...        ).status.value
    'proven'
    """
    return _procedure(claim).decide(claim, opts or VerifyOptions())


# ---------------------------------------------------------------- keys and certificates


@functools.cache
def _source_hash(sources: tuple[str, ...]) -> str:
    digest = hashlib.sha256()
    for source in sources:
        paths = sorted(_PACKAGE.rglob("*.py")) if source == "*" else [_PACKAGE / source]
        for path in paths:
            digest.update(str(path.relative_to(_PACKAGE)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _sx(expr: ca.SX | None) -> str:
    return "" if expr is None else ca.SX(expr).serialize()


def _value(value: object) -> str:
    return _sx(value) if isinstance(value, ca.SX) else repr(value)


def _claim_inputs(claim: Claim, opts: VerifyOptions) -> bytes:
    parts = [claim.id, claim.equations, claim.statement, repr(claim.relied_on),
             claim.exact_note, repr(opts),
             repr(sorted(claim_box(claim).items())), repr(sorted(claim_positive(claim)))]
    if claim.controller is not None:
        parts.append(repr(sorted(claim.controller.defaults.items())))
    for check in claim.checks:
        parts += [check.kind.value, check.what, _sx(check.expr), _sx(check.scale),
                  _sx(check.exact), repr(check.definite_in), repr(check.strict)]
    for text, subs in claim.condition:
        parts += [text, *(f"{n}={_value(v)}" for n, v in sorted(subs.items()))]
    parts += [f"{label}={_sx(expr)}" for label, expr in claim.display.items()]
    return "\n".join(parts).encode()


def _controller_of(claim: MarginClaim | RegionClaim):
    """The controller a loop claim is about, or a ParameterError naming the fix."""
    if claim.controller is None:
        raise ParameterError(f"claim `{claim.id}` names no controller (its `controller` is "
                             "None): take it from dcl_sym.verify.claims.margin_claims or "
                             "region_claims, which set it")
    return claim.controller


def _controller_inputs(controller) -> list[str]:
    """What of a controller decides its loop's claims: its laws, layout and defaults."""
    built = controller.built
    return [controller.name, repr(controller.state), repr(sorted(controller.defaults.items())),
            repr(controller.integrators), repr(controller.estimate),
            repr(controller.heading_period),
            *(_sx(e) for e in (built.tau, built.xc_dot, built.nu_c, *built.outputs.values()))]


def _loop_claim_inputs(claim: MarginClaim | RegionClaim, opts: VerifyOptions) -> bytes:
    parts = [type(claim).__name__, repr(opts), *_controller_inputs(_controller_of(claim))]
    for f in fields(claim):
        if f.name == "controller":
            continue
        value = getattr(claim, f.name)
        if f.name == "quadratic" and value is not None:  # g -> its form's expressions
            form = value(ca.SX.sym("g"))
            text = _sx(ca.vertcat(*(ca.vec(form[k]) for k in ("phi", "Q", "bind", "R",
                                                             "rate"))))
        else:
            text = _sx(value()) if callable(value) else repr(value)
        parts.append(f"{f.name}={text}")
    return "\n".join(parts).encode()


def _recheck_claim(claim: Claim, result: ClaimResult) -> bool:
    """A stored verdict on a symbolic claim, re-checked from its certificate: every
    failing check's counterexample still fails when re-evaluated, and a failed claim
    has one (a proof is taken by its key: the hash of the very expressions proven)."""
    if len(result.checks) != len(claim.checks):
        return False
    failing = [(c, r) for c, r in zip(claim.checks, result.checks, strict=True) if not r.ok]
    if (result.status in (Status.FALSIFIED, Status.CONDITIONAL)) != bool(failing):
        return False
    for check, outcome in failing:
        point = outcome.counterexample
        if point is None:
            return False
        if not point:  # a constant check: nothing to evaluate at
            continue
        try:
            value = evaluate(check.expr, point)
            if check.kind is CheckKind.ZERO:
                scale = (evaluate(check.scale, point) if check.scale is not None
                         else np.zeros_like(value))
                fails = not np.all(np.abs(value) / (1 + np.abs(scale)) <= 1e-9)
            elif check.strict:  # < 0 away from the origin of definite_in: a zero fails
                # (within the search's least tolerance of a zero, 1e-6 times a scale >= 1)
                away = sum(point.get(n, 0.0) ** 2 for n in check.definite_in) > 0
                fails = away and not np.all(value < -1e-6)
            else:
                fails = not np.all(value <= 0.0)
        except KeyError:
            return False
        if not fails:
            return False
    return True


def _claim_cost(claim: Claim) -> float:
    """About 5 ms per node of the checks' expressions (the exact proofs dominate)."""
    return 5e-3 * sum(ca.n_nodes(ca.SX(c.expr)) for c in claim.checks)


def region_effort(opts: VerifyOptions | None) -> RegionOptions:
    """The region search's effort in proportion to the verifier's: ``samples`` over the
    default's scales the search's uniform points and rays (at least one each), and the
    search takes the verifier's seed; the defaults give the search's defaults."""
    opts = opts or VerifyOptions()
    base, share = RegionOptions(), opts.samples / VerifyOptions().samples
    return replace(base, samples=max(1, round(base.samples * share)),
                   rays=max(1, round(base.rays * share)), seed=opts.seed)


def level_effort(opts: VerifyOptions | None) -> LevelOptions:
    """The certified level's effort of a region claim: the torque side's levels and
    evaluations are the verifier's (``region_levels``, ``region_evaluations``), the rest
    the defaults."""
    opts = opts or VerifyOptions()
    return LevelOptions(torque_levels=opts.region_levels,
                        torque_evaluations=opts.region_evaluations)


def _decide_margin(claim: MarginClaim, opts: VerifyOptions) -> ClaimResult:
    return verify_margin_claim(_controller_of(claim), claim)


def _decide_region(claim: RegionClaim, opts: VerifyOptions) -> ClaimResult:
    return verify_region_claim(_controller_of(claim), claim, region_effort(opts),
                               levels=level_effort(opts))


_SYMBOLIC_SOURCES = ("verify/engine.py", "verify/prover.py", "verify/ring.py",
                     "verify/bridge.py", "core/checks.py")

register(Claim, Procedure(verify_claim, _claim_inputs, _SYMBOLIC_SOURCES, _recheck_claim,
                          _claim_cost))
register(MarginClaim, Procedure(_decide_margin, _loop_claim_inputs, ("*",),
                                recheck_margin_claim, cost=lambda claim: 2.0))
register(RegionClaim, Procedure(_decide_region, _loop_claim_inputs, ("*",),
                                lambda claim, result: recheck_region_claim(
                                    _controller_of(claim), claim, result),
                                cost=lambda claim: 15.0))


# ---------------------------------------------------------------- the parallel decision


def _key(claim, opts: VerifyOptions) -> str:
    procedure = _procedure(claim)
    digest = hashlib.sha256(procedure.inputs(claim, opts))
    digest.update(_source_hash(procedure.sources).encode())
    digest.update(f"casadi {ca.__version__} sympy {sympy.__version__}".encode())
    return digest.hexdigest()


def _stored(claim, path: Path) -> ClaimResult | None:
    """The stored result at ``path`` if it reads and passes its re-check, else None."""
    try:
        outcome = pickle.loads(path.read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError,
            TypeError, ValueError):
        return None
    if not isinstance(outcome, ClaimResult):
        return None
    result = replace(outcome, claim=claim)
    recheck = _procedure(claim).recheck
    return result if recheck is None or recheck(claim, result) else None


#: The claims a forked worker decides, by index (set before the workers start).
_PENDING: list = []


def _decide_pending(task: tuple[int, VerifyOptions]) -> tuple[int, ClaimResult, float]:
    index, opts = task
    start = time.perf_counter()
    result = decide(_PENDING[index], opts)
    return index, replace(result, claim=None), time.perf_counter() - start


def _times(cache: Path | None) -> dict[str, float]:
    try:
        return json.loads((cache / "times.json").read_text()) if cache else {}
    except (OSError, ValueError):
        return {}


def decide_all(claims: Sequence, opts: VerifyOptions | None = None, jobs: int | None = None,
               cache: str | os.PathLike | None = None,
               progress: Callable[[ClaimResult], None] | None = None) -> list[ClaimResult]:
    """Decide many claims of any kind, in parallel and through the cache.

    Parameters
    ----------
    claims : sequence of Claim, MarginClaim or RegionClaim
        The claims, in report order.
    opts : VerifyOptions, optional
        How hard to look (default: :class:`dcl_sym.VerifyOptions`).
    jobs : int, optional
        Worker processes, >= 1 (1: all in this process); default: the machine's cores,
        at most 2.
    cache : path, optional
        The folder of stored results (created if missing); None: no cache.
    progress : callable, optional
        Called with each result in report order, as soon as it and every earlier one
        are known.

    Returns
    -------
    list of ClaimResult
        One per claim, in the order given; the same verdicts with or without the cache
        and for any ``jobs``.

    Examples
    --------
    >>> import tempfile
    >>> from dcl_sym import VerifyOptions, all_claims, decide_all
    >>> claims = [c for c in all_claims() if c.id in ("eq5", "Mbar_spd")]
    >>> cache = tempfile.mkdtemp()
    >>> first = decide_all(claims, VerifyOptions(samples=100, starts=1), cache=cache)
    >>> again = decide_all(claims, VerifyOptions(samples=100, starts=1), cache=cache)
    >>> [(r.claim.id, r.status.value) for r in again]
    [('Mbar_spd', 'falsified'), ('eq5', 'proven')]
    >>> again[0].counterexample == first[0].counterexample
    True
    """
    opts = opts or VerifyOptions()
    jobs = jobs if jobs is not None else min(2, os.cpu_count() or 1)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ParameterError(f"`jobs` must be an integer >= 1, got {jobs!r}")
    folder = Path(cache) if cache is not None else None
    # a second run on the same cache waits for the first, then takes its results
    with locked(folder / "results") if folder is not None else nullcontext():
        results: list[ClaimResult | None] = [None] * len(claims)
        keys = [_key(claim, opts) for claim in claims] if folder is not None else []
        if folder is not None:
            for k, (claim, key) in enumerate(zip(claims, keys, strict=True)):
                path = folder / f"{key}.pkl"
                results[k] = _stored(claim, path) if path.exists() else None
        todo = [k for k, r in enumerate(results) if r is None]
        times = _times(folder)
        todo.sort(key=lambda k: -times.get(claims[k].id, _procedure(claims[k]).cost(claims[k])))
        shown = 0

        def show() -> None:  # every result known, up to the first one that is not
            nonlocal shown
            while shown < len(results) and results[shown] is not None:
                if progress:
                    progress(results[shown])
                shown += 1

        def finished(k: int, outcome: ClaimResult, seconds: float) -> None:
            results[k] = replace(outcome, claim=claims[k])
            times[claims[k].id] = round(seconds, 3)
            if folder is not None:
                try:
                    data = pickle.dumps(replace(outcome, claim=None))
                except (pickle.PicklingError, TypeError, AttributeError):
                    data = None  # a result that does not pickle is decided again next time
                if data is not None:
                    atomic_write_bytes(folder / f"{keys[k]}.pkl", data)
            show()

        show()
        if jobs == 1 or len(todo) < 2:
            for k in todo:
                start = time.perf_counter()
                finished(k, decide(claims[k], opts), time.perf_counter() - start)
        else:
            _PENDING[:] = claims
            try:
                with multiprocessing.get_context("fork").Pool(min(jobs, len(todo))) as pool:
                    for k, outcome, seconds in pool.imap_unordered(
                            _decide_pending, [(k, opts) for k in todo]):
                        finished(k, outcome, seconds)
            finally:
                _PENDING.clear()
        if folder is not None and todo:
            atomic_write_bytes(folder / "times.json", (json.dumps(times, indent=1) + "\n").encode())
        return results
