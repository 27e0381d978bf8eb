"""The comparison's figures, drawn from the full-resolution runs: a bar chart per metric
and the position error against time on each scenario."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from ..fileio import atomic_write_bytes
from .compare_tables import Comparison

__all__ = ["draw_comparison", "error_figure", "metrics_figure"]


#: Bar-chart panels: (key, axis label, log scale).
_PANELS = (
    ("rms_position_error", "RMS position error after the transient [m]", True),
    ("peak_position_error", "peak position error after the transient [m]", True),
    ("settling_time", "settling time [s]", False),
    ("peak_torque", "peak torque [N m]", True),
    ("control_effort", r"control effort $\int \|\tau\|^2 dt$ [N$^2$ m$^2$ s]", True),
    ("torque_variation", "torque total variation per second [N m/s]", True),
)


def _save(fig, path: Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    return atomic_write_bytes(path, buffer.getvalue())


def metrics_figure(comparison: Comparison, gains: str = "default"):
    """Bar charts of the metrics (one panel each): groups = scenarios, a bar per
    controller; hatched: outside the controller's claims; x: no value (diverged, or
    never settled)."""
    from matplotlib.figure import Figure

    shown = ("tuned",) if gains == "tuned" else ("default", "scenario")
    rows = [r for r in comparison.rows if r["gains"] in shown]
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    fig = Figure(figsize=(12, 10), layout="constrained")
    axes = fig.subplots(3, 2).ravel()
    width = 0.8 / max(len(controllers), 1)
    for ax, (key, label, log) in zip(axes, _PANELS, strict=True):
        values = [r[key] for r in rows if math.isfinite(r[key]) and r[key] > 0]
        floor = min(values) / 3 if (log and values) else 0.0
        for j, name in enumerate(controllers):
            for i, scenario in enumerate(scenarios):
                row = next((r for r in rows if r["scenario"] == scenario
                            and r["controller"] == name), None)
                if row is None:
                    continue
                x = i + (j - (len(controllers) - 1) / 2) * width
                value = row[key]
                if math.isfinite(value) and (value > 0 or not log):
                    ax.bar(x, value, width * 0.9, color=f"C{j}",
                           hatch="//" if row["covered"] == "no" else None,
                           edgecolor="k" if row["covered"] == "no" else f"C{j}",
                           linewidth=0.5, label=name if i == 0 else None)
                else:
                    ax.plot(x, floor if log else 0.0, "x", color=f"C{j}", ms=7, mew=2,
                            clip_on=False, label=name if i == 0 else None)
        if log and values:
            ax.set_yscale("log")
            ax.set_ylim(bottom=floor)
        ax.set_xticks(range(len(scenarios)), scenarios, rotation=30, ha="right")
        ax.set_ylabel(label, fontsize="small")
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(controllers))
    fig.suptitle(f"Controllers compared ({gains} gains); hatched: outside the range of v_r "
                 "its claims cover; x: no value (diverged, or never settled)",
                 fontsize="medium")
    return fig


def error_figure(comparison: Comparison, scenario: str):
    """Position error sqrt(x_e^2 + y_e^2) [m] against time of every controller on
    ``scenario`` (log scale; dashed: tuned gains, by ``--tuned`` or by requirements),
    from the full-resolution runs."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    controllers = list(dict.fromkeys(r["controller"] for r in comparison.rows))
    for (label, name, gains), (t, error) in comparison.curves.items():
        if label != scenario:
            continue
        j = controllers.index(name)
        varied = gains in ("tuned", "tuned-by")
        ax.plot(t, np.maximum(error, 1e-7), color=f"C{j}", lw=1.0,
                ls="--" if varied else "-", label=name + (f" ({gains})" if varied else ""))
    ax.axvline(comparison.transient, color="k", lw=0.8, ls=":",
               label=f"end of the transient ({comparison.transient:g} s)")
    ax.set(yscale="log", xlabel="t [s]", ylabel="position error $\\sqrt{x_e^2 + y_e^2}$ [m]",
           title=f"Position error on `{scenario}`")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1))
    return fig


def draw_comparison(comparison: Comparison, out: str | Path) -> list[Path]:
    """Write ``metrics_default.png`` (``metrics_tuned.png`` with tuning) and
    ``error_<scenario>.png`` for each scenario into ``out``."""
    out = Path(out)
    paths = [_save(metrics_figure(comparison, "default"), out / "metrics_default.png")]
    if any(r["gains"] == "tuned" for r in comparison.rows):
        paths.append(_save(metrics_figure(comparison, "tuned"), out / "metrics_tuned.png"))
    for scenario in dict.fromkeys(r["scenario"] for r in comparison.rows):
        paths.append(_save(error_figure(comparison, scenario), out / f"error_{scenario}.png"))
    return paths
