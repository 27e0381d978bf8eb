"""The verification report: the claims table on stdout, ``verify.json``, and a
Markdown/LaTeX export of the derived expressions and of every residual."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca
import sympy

from . import symbols as sym
from .claims import all_claims
from .design import omega_c_dot_design, synthesized_v_c
from .fileio import atomic_write_text
from .force import observer_rate, torque_law
from .model import reduced_coriolis, reduced_inertia
from .tracking import error_dynamics
from .verify import ClaimResult, VerifyOptions, to_sympy, verify_claim

__all__ = [
    "run", "timed_run", "design_ok", "format_row", "format_table", "derived_expressions",
    "write_reports",
]

#: Statuses acceptable for a claim the toolkit relies on.
_DESIGN_OK = ("proven", "holds-numerically", "conditional")


def run(opts: VerifyOptions | None = None,
        progress: Callable[[ClaimResult], None] | None = None) -> list[ClaimResult]:
    """Verify every claim, in report order; ``progress`` is called after each."""
    results = []
    for claim in all_claims():
        result = verify_claim(claim, opts)
        results.append(result)
        if progress:
            progress(result)
    return results


def design_ok(results: Sequence[ClaimResult]) -> bool:
    """True when every claim the toolkit's own design relies on checks out."""
    return all(r.status in _DESIGN_OK for r in results if r.claim.relied_on)


def format_row(result: ClaimResult) -> str:
    """One line of the claims table: id, equations, status, detail."""
    mark = "*" if result.claim.relied_on else " "
    return f"{mark}{result.claim.id:<17} {result.claim.equations:<32} {result.status:<18} " \
        f"{result.detail}"


def format_table(results: Sequence[ClaimResult]) -> str:
    """The whole table, with a header."""
    header = f" {'id':<17} {'equations':<32} {'status':<18} detail"
    return "\n".join([header] + [format_row(r) for r in results])


def derived_expressions() -> dict[str, ca.SX]:
    """The derived expressions of the design, for the export: labels -> SX."""
    body = ca.SX.zeros(3)
    nu_c_dot = ca.SX.sym("nu_c_dot", 2)
    return {
        r"\dot q_e \text{ (5), derived}": error_dynamics(sym.q_e, sym.nu_c, sym.nu_r),
        r"\dot\omega_c \text{ (by AD of (9) along (5))}": omega_c_dot_design(),
        r"v_c \text{ (synthesized from Theorem 1)}": synthesized_v_c(),
        r"\bar M": reduced_inertia(body),
        r"\bar V_m": reduced_coriolis(body, sym.nu),
        r"\tau \text{ (derived, observer form)}": torque_law(
            body, sym.nu, sym.nu_c, nu_c_dot, sym.int_e, sym.tau_hat_d
        ),
        r"\dot{\hat\tau}_d \text{ (derived observer)}": observer_rate(
            body, sym.nu, sym.nu_c, nu_c_dot, sym.int_e
        ),
    }


def _simplified(expr: ca.SX) -> sympy.Matrix:
    """A derived expression for reading: over a common denominator, functions kept."""
    return to_sympy(expr).applyfunc(lambda e: sympy.factor_terms(sympy.cancel(e)))


def _markdown(results: Sequence[ClaimResult], derived: dict[str, sympy.Matrix]) -> str:
    lines = ["# dcl_sym verification report", "", "## Derived expressions", ""]
    for label, value in derived.items():
        lines += [f"$${label} = {sympy.latex(value)}$$", ""]
    lines += ["## Claims", ""]
    for r in results:
        lines += [f"### `{r.claim.id}` — {r.claim.equations}: **{r.status}**", "",
                  r.claim.statement, "", r.detail, ""]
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
    """Write ``verify.json``, ``verify.md`` and ``verify.tex`` into ``out``."""
    out = Path(out)
    derived = {label: _simplified(expr) for label, expr in derived_expressions().items()}
    markdown = _markdown(results, derived)
    payload = [r.as_json() for r in results]
    return [
        atomic_write_text(out / "verify.json", json.dumps(payload, indent=2) + "\n"),
        atomic_write_text(out / "verify.md", markdown + f"\n_Verified in {elapsed:.1f} s._\n"),
        atomic_write_text(out / "verify.tex", _latex(markdown)),
    ]


def timed_run(opts: VerifyOptions | None,
              progress: Callable[[ClaimResult], None] | None) -> tuple[list, float]:
    """:func:`run`, with its wall time in seconds."""
    start = time.perf_counter()
    results = run(opts, progress)
    return results, time.perf_counter() - start
