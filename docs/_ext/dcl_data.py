"""Tables of measured figures, generated from the project's own outputs at build time.

Every number these directives put on a page is read from a file that a command of the
project wrote (``make verify``, ``make bench``, ``dcl-sym compare``), so the docs cannot
drift from the code.  The data folder is the config value ``dcl_data_dir`` (default: the
repository's ``build/``; ``DCL_SYM_DOCS_DATA`` overrides it).  A file that is absent is
no error: the page says which command writes it (``make docs`` writes them first).

Directives (MyST: ```` ```{dcl-verify} ````):

``dcl-verify``
    the claims of ``verify.json``: id, equations, status and the finding, and the count
    of each status (``:ids: thm1, thm2``: those claims alone);
``dcl-bench``
    the rows of ``bench.json``: each method's setting, median wall time and accuracy,
    the speed-ups and the targets (``:part: sweep``: the sweep's time alone);
``dcl-compare``
    ``compare/compare.csv`` as the comparison table (formatted by
    :func:`dcl_sym.studies.compare_tables.markdown`, the one that writes ``compare.md``);
    the option ``:gains: default`` or ``tuned`` keeps those rows; ``tuned`` adds the tuned
    gains and their cost from ``compare.md``, written with the CSV.
"""

from __future__ import annotations

import csv
import json
import os
import re
from collections import Counter
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective

#: Where each data file comes from: (path under the data folder, the command that writes it).
SOURCES = {
    "verify": ("verify.json", "make verify"),
    "bench": ("bench.json", "make bench"),
    "compare": ("compare/compare.csv",
                "dcl-sym compare --controllers all --scenarios all --tuned --out build/compare"),
}

#: Rows of the benchmark table: (label, key prefix in bench.json, setting).
BENCH_ROWS = (
    ("compiled adaptive (DOPRI5 loop in C, the default)", "adaptive",
     lambda b: f"tol {b['adaptive_tol']:g}, {b['adaptive_steps']:,} steps"),
    ("compiled RK4 (same loop)", "rk4", lambda b: f"h = {b['rk4_h'] * 1e3:g} ms"),
    ("CasADi `integrator(\"cvodes\")`, SX virtual machine", "cvodes",
     lambda b: f"tol {b['cvodes_tol']:g}"),
    ("CasADi `integrator(\"cvodes\")`, `jit` (gcc -O2)", "cvodes_jit",
     lambda b: f"tol {b['cvodes_jit_tol']:g}"),
    ("`solve_ivp` RK45, NumPy right-hand side", "scipy", lambda b: f"tol {b['scipy_tol']:g}"),
    ("plain NumPy RK4", "numpy", lambda b: f"h = {b['rk4_h'] * 1e3:g} ms"),
)
#: The speed-ups of bench.json, in the order shown.
SPEEDUPS = (("speedup_vs_cvodes_jit", "CVODES with jit"),
            ("speedup_vs_cvodes", "CVODES on the SX virtual machine"),
            ("speedup_vs_scipy", "`solve_ivp`"), ("speedup_adaptive_vs_rk4", "compiled RK4"),
            ("speedup_vs_numpy", "plain NumPy"))


def _cell(text: object) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


#: Markdown's (and MyST's maths) marks, which a finding's text holds as plain characters.
_MARKS = re.compile(r"([\\`*_\[\]<>$~])")


def _plain(text: str) -> str:
    """``text`` shown as it is: every Markdown mark in it escaped."""
    return _MARKS.sub(r"\\\1", text)


def _table(header: list[str], rows: list[list[object]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]


def verify_markdown(claims: list[dict], ids: list[str] | None = None) -> list[str]:
    """The claims of ``verify.json`` as a Markdown table, then the count of each status;
    with ``ids``, those claims alone, in that order (one it lacks is named)."""
    by_id = {c["id"]: c for c in claims}
    chosen = claims if ids is None else [by_id[i] for i in ids if i in by_id]
    rows = [[f"`{c['id']}`", _plain(c["equations"]), c["status"], _plain(c["detail"])]
            for c in chosen]
    lines = _table(["id", "equations", "status", "what the machine found"], rows)
    if ids is None:
        counts = Counter(c["status"] for c in claims)
        summary = ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))
        return lines + ["", f"{len(claims)} claims: {summary}."]
    missing = [f"`{i}`" for i in ids if i not in by_id]
    return lines + (["", f"Not in this `verify.json`: {', '.join(missing)}."] if missing else [])


def bench_sweep(bench: dict) -> str:
    """The sentence on the 1,000-run sweep of ``bench.json``."""
    return (f"The 1,000-run paper sweep: {bench['sweep_1000_s']:.3g} s, "
            f"{bench['sweep_1000_steps']:,} adaptive steps.")


def bench_markdown(bench: dict) -> list[str]:
    """The rows, speed-ups and targets of ``bench.json`` as Markdown."""
    rows = [[label, setting(bench), f"{bench[key + '_s']:.3g}", bench[key + "_runs"],
             f"{bench[key + '_max_posture_error']:.2g}"] for label, key, setting in BENCH_ROWS]
    lines = _table(["paper scenario", "setting", "median s", "runs",
                    "max \\|q_e − q_e,ref\\|"], rows)
    lines += ["", "Speed-ups of the compiled adaptive run: "
              + "; ".join(f"{bench[key]:.3g}× against {what}" for key, what in SPEEDUPS) + "."]
    lines += ["", f"{bench_sweep(bench)} Per evaluation of the "
              f"closed-loop system {bench['ns_per_rhs_eval']:.0f} ns over the whole run, "
              f"{bench['ns_per_rhs_eval_c']:.0f} ns for the system function alone in C; "
              f"{bench['ns_per_controller_call']:.0f} ns per call of the discrete "
              "controller step.", ""]
    targets = [[key, f"{t['target']:g}", f"{t['measured']:.3g}", "met" if t["met"] else
                "**missed**"] for key, t in bench["targets"].items()]
    return lines + _table(["target", "wanted", "measured", ""], targets)


def compare_markdown(rows: list[dict[str, str]], gains: str | None) -> list[str]:
    """Rows of ``compare.csv`` as the comparison table of ``dcl-sym compare``."""
    from dcl_sym.studies.compare_rows import COLUMNS
    from dcl_sym.studies.compare_tables import Comparison, markdown

    parsed = []
    for raw in rows:
        row = {}
        for name, unit in COLUMNS:
            value = raw.get(f"{name} [{unit}]" if unit else name, "nan" if unit else "")
            row[name] = float(value) if unit else value  # a column an older table lacks: nan
        if gains is None or row["gains"] == gains:
            parsed.append(row)
    return markdown(Comparison(rows=parsed)).splitlines()


class _DataTable(SphinxDirective):
    """A table generated from one data file; a note naming the command when it is absent."""

    source = ""
    has_content = False
    option_spec: dict = {}

    def markdown(self, path: Path) -> list[str]:
        raise NotImplementedError

    def run(self) -> list[nodes.Node]:
        name, command = SOURCES[self.source]
        path = Path(self.config.dcl_data_dir) / name
        self.env.note_dependency(str(path))
        if not path.is_file():
            lines = [":::{note}", f"This table is generated from `build/{name}`, which this "
                     f"build did not have: run `{command}`, then build the docs again "
                     "(`make docs` does both).", ":::"]
        else:
            lines = [f"*Generated from `build/{name}`, written by `{command}`.*", "",
                     *self.markdown(path)]
        container = nodes.container(classes=["dcl-data", f"dcl-data-{self.source}"])
        self.state.nested_parse(StringList(lines, source=str(path)), self.content_offset,
                                container)
        return [container]


class VerifyTable(_DataTable):
    source = "verify"
    option_spec = {"ids": lambda text: [i.strip() for i in text.split(",") if i.strip()]}

    def markdown(self, path: Path) -> list[str]:
        return verify_markdown(json.loads(path.read_text()), self.options.get("ids"))


class BenchTable(_DataTable):
    source = "bench"
    option_spec = {"part": lambda text: directives.choice(text, ("all", "sweep"))}

    def markdown(self, path: Path) -> list[str]:
        bench = json.loads(path.read_text())
        if self.options.get("part") == "sweep":
            return [bench_sweep(bench)]
        return bench_markdown(bench)


class CompareTable(_DataTable):
    source = "compare"
    option_spec = {"gains": lambda text: directives.choice(text, ("default", "tuned"))}

    def markdown(self, path: Path) -> list[str]:
        gains = self.options.get("gains")
        with path.open(newline="") as handle:
            lines = compare_markdown(list(csv.DictReader(handle)), gains)
        report = path.with_suffix(".md")
        if gains == "tuned" and report.is_file():
            self.env.note_dependency(str(report))
            text = report.read_text().splitlines()
            start = next((k for k, line in enumerate(text) if line.startswith("Tuned gains (")),
                         len(text))
            lines += [""] + text[start:]
        return lines


def setup(app):
    root = Path(__file__).resolve().parents[2]
    app.add_config_value("dcl_data_dir", os.environ.get("DCL_SYM_DOCS_DATA",
                                                         str(root / "build")), "env")
    app.add_directive("dcl-verify", VerifyTable)
    app.add_directive("dcl-bench", BenchTable)
    app.add_directive("dcl-compare", CompareTable)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
