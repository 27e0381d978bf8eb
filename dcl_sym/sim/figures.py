"""The paper's Figs 3-6 and the control input (the wheel torques) of a simulation
result, as PNG files.

Every figure is drawn from the run at full resolution: the record merged with the
solution (every accepted step of the integrator), so no fast transient is aliased by
the record spacing.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..fileio import atomic_write_bytes

__all__ = ["FIGURES", "draw_figures", "full_resolution", "make_figures"]

#: File names of the figures: the paper's Figs 3-6, then the torques.
FIGURES = ("fig3_trajectory.png", "fig4_heading.png", "fig5_posture_errors.png",
           "fig6_observer.png", "torques.png")


def full_resolution(result):
    """The arrays of ``result`` and of its solution merged in time order (the record
    alone if the result carries no solution): a dict name -> array."""
    parts = [result] if result.solution is None else [result, result.solution]
    t = np.concatenate([part.t for part in parts])
    order = np.argsort(t, kind="stable")
    _, first = np.unique(t[order], return_index=True)
    keep = order[first]
    merged = {name: np.concatenate([part.arrays()[name] for part in parts])[keep]
              for name in result.arrays()}
    estimate = result.tau_hat
    if estimate is not None:
        merged["tau_hat"] = np.concatenate([part.tau_hat for part in parts])[keep]
    return merged


def _save(fig: Figure, path: Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    return atomic_write_bytes(path, buffer.getvalue())


def _figure(rows: int = 1, figsize=(7, 4), **kwargs):
    """A figure without pyplot: no global backend, usable headless and in notebooks."""
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(rows, 1, **kwargs)


def _trajectory(run, scenario):
    fig, ax = _figure(figsize=(6.5, 5))
    ax.plot(run["q_r"][:, 0], run["q_r"][:, 1], "--", color="k", lw=1.2, label="reference")
    ax.plot(run["q"][:, 0], run["q"][:, 1], color="C0", lw=1.2, label="robot")
    ax.plot(*run["q_r"][0, :2], "s", color="k", mfc="none", ms=8, label="reference at t = 0")
    ax.plot(*run["q"][0, :2], "o", color="C0", ms=7, label="robot at t = 0")
    ax.set(xlabel="x [m]", ylabel="y [m]", title="Fig. 3: tracking the reference path",
           aspect="equal")
    ax.xaxis.set_major_locator(MaxNLocator(6))
    ax.yaxis.set_major_locator(MaxNLocator(6))
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1), fontsize="small")
    return fig


def _heading(run, scenario):
    fig, ax = _figure()
    ax.plot(run["t"], run["q"][:, 2], color="C0", label=r"$\theta$")
    ax.plot(run["t"], run["q_r"][:, 2], "--", color="k", label=r"$\theta_r$")
    ax.set(xlabel="t [s]", ylabel="heading [rad]", title="Fig. 4: orientation angle")
    ax.grid(alpha=0.3)
    ax.legend()
    return fig


def _errors(run, scenario):
    fig, (top, bottom) = _figure(2, figsize=(7, 5.5), sharex=True)
    top.plot(run["t"], run["q_e"][:, 0], label=r"$x_e$")
    top.plot(run["t"], run["q_e"][:, 1], label=r"$y_e$")
    top.set(ylabel="position error [m]", title="Fig. 5: posture errors")
    bottom.plot(run["t"], run["q_e"][:, 2], color="C2", label=r"$\theta_e$")
    bottom.set(xlabel="t [s]", ylabel="heading error [rad]")
    for ax in (top, bottom):
        ax.axhline(0, color="k", lw=0.5)
        ax.grid(alpha=0.3)
        ax.legend()
    return fig


def _observer(run, scenario):
    fig, axes = _figure(2, figsize=(7, 6), sharex=True)
    for k, (ax, side) in enumerate(zip(axes, ("left", "right"), strict=True)):
        if "tau_hat" in run:
            ax.plot(run["t"], run["tau_hat"][:, k], color=f"C{k}", lw=1.0,
                    label=rf"estimate $\hat\tau_{{d{side[0]}}}$")
        # the true disturbance on top, so the estimate never hides it
        ax.plot(run["t"], run["tau_d"][:, k], "--", color="k", lw=1.6, zorder=3,
                label=rf"disturbance $\tau_{{d{side[0]}}}$")
        ax.set(ylabel=f"{side} wheel [N m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize="small")
    axes[0].set_title(f"Fig. 6: disturbance and its estimate ({scenario.controller})"
                      if "tau_hat" in run else
                      f"Fig. 6: disturbance ({scenario.controller} has no observer)")
    axes[1].set(xlabel="t [s]")
    return fig


def _torques(run, scenario):
    fig, axes = _figure(2, figsize=(7, 5.5), sharex=True)
    for k, (ax, side) in enumerate(zip(axes, ("left", "right"), strict=True)):
        ax.plot(run["t"], run["tau"][:, k], color=f"C{k}", lw=1.0,
                label=rf"$\tau_{side[0]}$")
        ax.axhline(0, color="k", lw=0.5)
        ax.set(ylabel=f"{side} wheel torque [N m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right")
    sampled = f", sampled at {scenario.controller_rate:g} Hz" if scenario.controller_rate else ""
    axes[0].set_title(f"Control input: the wheel torques{sampled}")
    axes[1].set(xlabel="t [s]")
    return fig


def make_figures(result) -> list[Figure]:
    """Figs 3-6 and the torques of a run as matplotlib figures (for a notebook)."""
    run = full_resolution(result)
    return [make(run, result.scenario)
            for make in (_trajectory, _heading, _errors, _observer, _torques)]


def draw_figures(result, folder: str | Path) -> list[Path]:
    """Draw the figures of :data:`FIGURES` for a run into ``folder``; returns the files
    written."""
    folder = Path(folder)
    return [_save(fig, folder / name)
            for fig, name in zip(make_figures(result), FIGURES, strict=True)]
