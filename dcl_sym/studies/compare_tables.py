"""The comparison's outcome (:class:`Comparison`) and its table: ``compare.csv`` (SI
units, one row per run) and ``compare.md`` (the caption, the notes, the tuned gains)."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..fileio import atomic_write_files
from ..sim.metrics import SLIP_THRESHOLD
from .compare_rows import COLUMNS, TRANSIENT
from .tuning import TuningSpec

__all__ = ["Comparison", "markdown", "write_table"]


@dataclass
class Comparison:
    """The outcome of :func:`dcl_sym.studies.compare.run_comparison`: the ``rows`` of the
    table, the position error of each run against time (``curves``: (scenario,
    controller, gains) -> (t [s], error [m])), the ``tuned`` gains by controller (empty
    without tuning), the files written (``paths``), each controller's
    region-of-attraction study (``regions``: name -> RegionOfAttraction; empty without
    ``roa``)."""

    rows: list[dict]
    curves: dict = field(default_factory=dict)
    tuned: dict = field(default_factory=dict)
    transient: float = TRANSIENT
    spec: TuningSpec | None = None
    paths: list[Path] = field(default_factory=list)
    regions: dict = field(default_factory=dict)


def _csv_value(value) -> str:
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _csv(rows: list[dict]) -> str:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow([f"{name} [{unit}]" if unit else name for name, unit in COLUMNS])
    for row in rows:
        writer.writerow([_csv_value(row[name]) for name, _ in COLUMNS])
    return text.getvalue()


def _fmt(value: float, scale: float = 1.0, nan: str = "—", inf: str = "never") -> str:
    """Three significant digits (all the integer digits below 10^4; e-notation from
    there, and below 10^-3)."""
    if math.isnan(value):
        return nan
    if math.isinf(value):
        return inf
    value *= scale
    if value == 0:
        return "0"
    exponent = math.floor(math.log10(abs(value)))
    if -3 <= exponent < 4:
        return f"{value:.{max(0, 2 - exponent)}f}"
    mantissa = value / 10.0 ** exponent
    if abs(round(mantissa, 2)) >= 10:
        mantissa, exponent = mantissa / 10, exponent + 1
    return f"{mantissa:.2f}e{exponent}"


#: Markdown columns: (header, key, scale to the shown unit).
_MD = (
    ("RMS pos. err. [mm]", "rms_position_error", 1e3),
    ("peak pos. err. [mm]", "peak_position_error", 1e3),
    ("RMS heading err. [mrad]", "rms_heading_error", 1e3),
    ("peak heading err. [mrad]", "peak_heading_error", 1e3),
    ("settling [s]", "settling_time", 1.0),
    ("peak τ [N m]", "peak_torque", 1.0),
    ("effort ∫‖τ‖² dt [N² m² s]", "control_effort", 1.0),
    ("TV(τ)/T [N m/s]", "torque_variation", 1.0),
    ("at limit [%]", "limit_fraction", 100.0),
    ("held [%]", "held_fraction", 100.0),
    ("observer conv. [s]", "observer_convergence_time", 1.0),
)
#: Shown when a row has them (a run on MuJoCo): the slip.
_MD_SLIP = (
    ("peak wheel slip [m/s]", "peak_wheel_slip", 1.0),
    ("slipping [s]", "slip_time", 1.0),
)


def markdown(comparison: Comparison) -> str:
    """The table in Markdown, with its caption (the definitions) and the notes."""
    t = comparison.transient
    slipped = any(math.isfinite(row.get("peak_wheel_slip", math.nan)) for row in comparison.rows)
    columns = _MD + (_MD_SLIP if slipped else ())
    lines = [
        f"Posture errors after the transient, on [{t:g} s, T] (time-weighted RMS and "
        "peak of sqrt(x_e² + y_e²) and of |θ_e| wrapped to (−π, π]); settling: the first "
        "time after which |x_e|, |y_e| [m] and |θ_e| [rad] stay within 0.01 (never: not "
        "within T); peak τ: max |τ_l|, |τ_r| the wheels get; effort: ∫ (τ_l² + τ_r²) dt "
        "over the run; TV(τ)/T: total variation of the torque per second; at limit: the "
        "share of the run a wheel's torque is at its limit; held: the share of samples the "
        "anti-windup rule holds the integrators; observer conv.: "
        "worst convergence time of the disturbance estimate over the steps (to 5 % of the "
        "step; — without an observer). All from the solution (every accepted step). "
        "† the scenario's v_r is outside the range the controller's claims cover (run "
        "anyway)." + (" Slip (MuJoCo): the largest |rim speed − hub speed| of a wheel, and "
                      "the time a wheel or the axle slips by more than "
                      f"{SLIP_THRESHOLD:g} m/s." if slipped else ""),
        "",
        "| scenario | controller | gains | " + " | ".join(h for h, _, _ in columns) + " |",
        "|" + "---|" * (3 + len(columns)),
    ]
    notes = []
    for row in comparison.rows:
        name = row["controller"] + (" †" if row["covered"] == "no" else "")
        if row["status"] != "ok":  # diverged, or a tuning by requirements found no gains
            notes.append(f"{row['scenario']} / {row['controller']} ({row['gains']}): "
                         f"{row['note']}")
            cells = [f"**{row['status']}** [{len(notes)}]"] + [""] * (len(columns) - 1)
        else:
            cells = [_fmt(row[key], scale, nan="never" if key == "settling_time" else "—",
                          inf="not converged") for _, key, scale in columns]
        lines.append(f"| {row['scenario']} | {name} | {row['gains']} | "
                     + " | ".join(cells) + " |")
    if notes:
        lines += [""] + [f"[{k}] {note}" for k, note in enumerate(notes, 1)]
    uncovered = sorted({(r["controller"], r["scenario"], r["note"].split("; ")[-1])
                        for r in comparison.rows if r["covered"] == "no"})
    if uncovered:
        lines += [""] + [f"† {c} on {s}: {why}" for c, s, why in uncovered]
    if comparison.tuned:
        lines += ["", f"Tuned gains ({comparison.spec.describe()}):", ""]
        for name, entry in comparison.tuned.items():
            values = ", ".join(f"{k} = {v:.4g}" for k, v in entry["gains"].items())
            lines.append(f"- {name}: J {entry['cost_default']:.4g} m (default) -> "
                         f"{entry['cost_tuned']:.4g} m (tuned); {values}")
    return "\n".join(lines) + "\n"


def write_table(out: str | Path, comparison: Comparison) -> list[Path]:
    """Write ``compare.csv`` (SI units, one row per run) and ``compare.md`` together
    (both or neither, :func:`dcl_sym.fileio.atomic_write_files`)."""
    out = Path(out)
    return atomic_write_files({out / "compare.md": markdown(comparison).encode(),
                               out / "compare.csv": _csv(comparison.rows).encode()})[::-1]
