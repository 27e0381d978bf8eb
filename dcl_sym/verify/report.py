"""The verification report: the claims table on stdout (100 columns: id, equations,
status, a short finding), ``verify.json``, and a Markdown/LaTeX export with the details
of every claim, the derived expressions and every residual."""

from __future__ import annotations

import itertools
import json
import textwrap
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca
import sympy

from ..controllers import CONTROLLERS
from ..core.checks import Status
from ..fileio import atomic_write_files
from .claims import all_claims, margin_claims, region_claims
from .decide import decide_all
from .engine import ClaimResult, VerifyOptions, to_sympy
from .region_bnb import certificate_files

__all__ = [
    "TABLE_WIDTH", "run", "timed_run", "design_ok", "design_summary", "finding", "format_row",
    "format_table", "derived_expressions", "status_summary", "write_reports",
]

#: Statuses acceptable for a claim the toolkit relies on.
_DESIGN_OK = (Status.PROVEN, Status.HOLDS_NUMERICALLY, Status.CONDITIONAL)


def run(opts: VerifyOptions | None = None,
        progress: Callable[[ClaimResult], None] | None = None, jobs: int | None = None,
        cache: str | Path | None = None) -> list[ClaimResult]:
    """Verify every claim, in report order, through :func:`dcl_sym.verify.decide.decide_all`
    (in parallel; from the cache where a claim is unchanged).

    Parameters
    ----------
    opts : VerifyOptions, optional
        How hard to look (default: :class:`dcl_sym.verify.engine.VerifyOptions`).
    progress : callable, optional
        Called with each :class:`dcl_sym.verify.engine.ClaimResult` in report order, as
        soon as it is known.
    jobs : int, optional
        Worker processes (default: the machine's cores, at most 2).
    cache : path, optional
        Folder of stored results and certificates; None: every claim decided afresh.

    Returns
    -------
    list of ClaimResult
        One per claim of :func:`dcl_sym.all_claims`, in that order, then one per
        margin claim of :func:`dcl_sym.verify.claims.margin_claims` (decided numerically), then
        one per region claim of :func:`dcl_sym.verify.claims.region_claims` (by a search).

    Examples
    --------
    >>> from dcl_sym import VerifyOptions, design_ok, run
    >>> results = run(VerifyOptions(samples=50, starts=1, exact=False))
    >>> design_ok(results), next(r.status.value for r in results if r.claim.id == "thm1")
    (True, 'falsified')
    """
    claims = [*all_claims(), *(claim for _, claim in margin_claims()),
              *(claim for _, claim in region_claims())]
    return decide_all(claims, opts, jobs, cache, progress)


def design_ok(results: Sequence[ClaimResult]) -> bool:
    """Whether every claim the toolkit's own design relies on checks out.

    Parameters
    ----------
    results : sequence of ClaimResult
        The verified claims (:func:`run`).

    Returns
    -------
    bool
        True when every relied-on claim is proven, holds numerically, or holds under its
        stated condition (none is falsified).

    Examples
    --------
    >>> from dcl_sym import VerifyOptions, all_claims, design_ok, verify_claim
    >>> opts = VerifyOptions(samples=100, starts=1, exact=False)
    >>> results = [verify_claim(c, opts) for c in all_claims() if c.id in ("thm1", "eq15")]
    >>> design_ok(results)  # thm1 is falsified, but the design does not rely on it
    True
    """
    return all(r.status in _DESIGN_OK for r in results if r.claim.relied_on)


#: Widths of the table's first columns (id, equations, status; the id's fits the longest
#: claim id, ``robust_i_1khz_lag1``); the finding takes the rest of :data:`TABLE_WIDTH`;
#: equations and finding wrap onto further lines.
_ID, _EQUATIONS, _STATUS = 18, 23, 17
TABLE_WIDTH = 100


def _condition_words(result: ClaimResult) -> str:
    """The claim's condition in plain words: its parts without their explanations."""
    return " and ".join(text.split(" (")[0] for text, _ in result.claim.condition)


def finding(result: ClaimResult) -> str:
    """What the verifier found, in a few words (the details are in ``verify.md``)."""
    if result.summary:
        return result.summary
    if result.status is Status.PROVEN:
        return "proven exactly"
    if result.status is Status.HOLDS_NUMERICALLY:
        return "no counterexample found"
    if result.status is Status.CONDITIONAL:
        if result.claim.relied_on:
            return (f"holds if {_condition_words(result)}; the toolkit relies on it under "
                    "that condition")
        return f"holds only if {_condition_words(result)}"
    failed = next((c for c in result.checks if not c.ok), None)
    return f"counterexample to {failed.what if failed else result.claim.statement}"


def format_row(result: ClaimResult) -> str:
    """The claims table's line(s) of one claim: id, equations, status and the finding,
    wrapped to fit :data:`TABLE_WIDTH` columns."""
    mark = "*" if result.claim.relied_on else " "
    width = TABLE_WIDTH - (1 + _ID + 1 + _EQUATIONS + 1 + _STATUS + 1)
    equations = textwrap.wrap(result.claim.equations, _EQUATIONS)
    found = textwrap.wrap(finding(result), width)
    lines = []
    for k, (eq, text) in enumerate(itertools.zip_longest(equations, found, fillvalue="")):
        first = (mark + result.claim.id, result.status) if k == 0 else ("", "")
        lines.append(f"{first[0]:<{1 + _ID}} {eq:<{_EQUATIONS}} {first[1]:<{_STATUS}} "
                     f"{text}".rstrip())
    return "\n".join(lines)


def format_table(results: Sequence[ClaimResult]) -> str:
    """The whole table, with a header."""
    header = f" {'id':<{_ID}} {'equations':<{_EQUATIONS}} {'status':<{_STATUS}} finding " \
        "(details in verify.md)"
    return "\n".join([header] + [format_row(r) for r in results])


def status_summary(results: Sequence[ClaimResult]) -> str:
    """The count of each status, with the legend of ``*`` (each line fits
    :data:`TABLE_WIDTH`: the legend on a line of its own when they do not fit on one)."""
    counts: dict[str, int] = {}
    for r in results:
        counts[r.status] = counts.get(r.status, 0) + 1
    text = f"{len(results)} claims: " + ", ".join(f"{n} {status}" for status, n in
                                                  counts.items())
    legend = "* = relied on by the design"
    one = f"{text}; {legend}"
    return one if len(one) <= TABLE_WIDTH else f"{text}\n{legend}"


def design_summary(results: Sequence[ClaimResult]) -> str:
    """The closing line of a run: does the toolkit's own design check out, and under
    which conditions (wrapped to :data:`TABLE_WIDTH` columns)."""
    relied = [r for r in results if r.claim.relied_on]
    failed = [r.claim.id for r in relied if r.status not in _DESIGN_OK]
    if failed:
        return f"the toolkit's own design fails: {', '.join(failed)}"
    by_condition: dict[str, list[str]] = {}  # claims under one condition named once
    for r in relied:
        if r.status is Status.CONDITIONAL:
            by_condition.setdefault(_condition_words(r), []).append(r.claim.id)
    conditional = [f"{', '.join(ids)} if {words}" for words, ids in by_condition.items()]
    line = ("the toolkit's own design checks out: every claim marked * holds"
            + (f" ({'; '.join(conditional)})" if conditional else ""))
    return textwrap.fill(line, TABLE_WIDTH, subsequent_indent="  ", break_on_hyphens=False)


def derived_expressions() -> dict[str, tuple[ca.SX, frozenset[str]]]:
    """The derived expressions of every controller's design, for the export (each
    descriptor's :attr:`dcl_sym.controllers.Controller.derived`, in registry order):
    label -> (SX, the symbols taken positive in reading it)."""
    return {label: (expr, controller.positive) for controller in CONTROLLERS.values()
            for label, expr in controller.derived().items()}


def _simplified(expr: ca.SX, positive: frozenset[str]) -> sympy.Matrix:
    """A derived expression for reading: over a common denominator, functions kept."""
    return to_sympy(expr, positive).applyfunc(lambda e: sympy.factor_terms(sympy.cancel(e)))


def _markdown(results: Sequence[ClaimResult], derived: dict[str, sympy.Matrix]) -> str:
    lines = ["# dcl_sym verification report", "", "## Derived expressions", ""]
    for label, value in derived.items():
        lines += [f"$${label} = {sympy.latex(value)}$$", ""]
    lines += ["## Claims", ""]
    for r in results:
        lines += [f"### `{r.claim.id}` — {r.claim.equations}: **{r.status}**", "",
                  r.claim.statement, "", f"**Finding:** {finding(r)}.", "", r.detail, ""]
        if r.claim.exact_note:
            lines += [f"_{r.claim.exact_note}_", ""]
        for c in r.checks:
            if c.residual is not None:
                lines += [f"Residual of {c.what}:", "", f"$${sympy.latex(c.residual)}$$", ""]
        for label, value in r.display.items():
            lines += [f"$${label} = {sympy.latex(value)}$$", ""]
        if r.counterexample:
            lines += ["Counterexample: " + ", ".join(
                f"`{k}` = {v:.6g}" for k, v in r.counterexample.items()), ""]
    return "\n".join(lines)


def _latex(markdown: str) -> str:
    body = []
    for line in markdown.splitlines():
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            title = line.lstrip("# ").replace("`", "").replace("**", "")
            command = {1: "section*", 2: "subsection*"}.get(level, "subsubsection*")
            body.append(f"\\{command}{{{_escape(title)}}}")
        elif line.startswith("$$"):
            body.append("\\[" + line.strip("$") + "\\]")
        else:
            body.append(_escape(line.replace("`", "").replace("**", "")))
    return "\n".join([
        r"\documentclass{article}", r"\usepackage{amsmath,amssymb}",
        r"\usepackage[margin=2cm]{geometry}", r"\allowdisplaybreaks", r"\begin{document}",
        *body, r"\end{document}", "",
    ])


def _escape(text: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("#", r"\#"),
                 ("{", r"\{"), ("}", r"\}"), ("_", r"\_"), ("^", r"\^{}"), ("~", r"\~{}")):
        text = text.replace(a, b)
    return text


def write_reports(results: Sequence[ClaimResult], out: str | Path, elapsed: float) -> list[Path]:
    """Write ``verify.json``, ``verify.md`` and ``verify.tex`` into ``out``, atomically.

    Parameters
    ----------
    results : sequence of ClaimResult
        The verified claims (:func:`run`).
    out : path
        The report folder (created if missing).
    elapsed : float
        Wall time of the verification [s], stated in ``verify.md``.

    Returns
    -------
    list of pathlib.Path
        The three files written (together: all or none), ``verify.json`` first.

    Examples
    --------
    >>> import tempfile
    >>> from dcl_sym import VerifyOptions, all_claims, verify_claim, write_reports
    >>> eq5 = next(c for c in all_claims() if c.id == "eq5")
    >>> paths = write_reports([verify_claim(eq5, VerifyOptions(samples=50, starts=1))],
    ...                       tempfile.mkdtemp(), elapsed=1.0)
    >>> sorted(p.name for p in paths)
    ['verify.json', 'verify.md', 'verify.tex']
    """
    out = Path(out)
    derived = {label: _simplified(expr, positive)
               for label, (expr, positive) in derived_expressions().items()}
    markdown = _markdown(results, derived)
    payload = [r.as_json() for r in results]
    certificates = certificate_files(payload, out)  # the region claims' split trees
    *_, md, tex, record = atomic_write_files({  # together; the record (verify.json) last
        **certificates,
        out / "verify.md": (markdown + f"\n_Verified in {elapsed:.1f} s._\n").encode(),
        out / "verify.tex": _latex(markdown).encode(),
        out / "verify.json": (json.dumps(payload, indent=2) + "\n").encode(),
    })
    return [record, md, tex]


def timed_run(opts: VerifyOptions | None, progress: Callable[[ClaimResult], None] | None,
              jobs: int | None = None, cache: str | Path | None = None
              ) -> tuple[list, float]:
    """:func:`run`, with its wall time in seconds."""
    start = time.perf_counter()
    results = run(opts, progress, jobs, cache)
    return results, time.perf_counter() - start
