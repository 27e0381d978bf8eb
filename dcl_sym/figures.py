"""The paper's Figs 3-6 from a simulation result, as PNG files."""

from __future__ import annotations

import io
from pathlib import Path

from matplotlib.figure import Figure

from .fileio import atomic_write_bytes

__all__ = ["FIGURES", "draw_figures", "make_figures"]

#: File names of the figures, in the paper's order.
FIGURES = ("fig3_trajectory.png", "fig4_heading.png", "fig5_posture_errors.png",
           "fig6_observer.png")


def _save(fig: Figure, path: Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    return atomic_write_bytes(path, buffer.getvalue())


def _figure(rows: int = 1, figsize=(7, 4), **kwargs):
    """A figure without pyplot: no global backend, usable headless and in notebooks."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(rows, 1, **kwargs)


def _trajectory(result):
    fig, ax = _figure(figsize=(6, 5))
    ax.plot(result.q_r[:, 0], result.q_r[:, 1], "--", color="k", label="reference")
    ax.plot(result.q[:, 0], result.q[:, 1], color="C0", label="robot")
    ax.plot(result.q[0, 0], result.q[0, 1], "o", color="C0")
    ax.set(xlabel="x [m]", ylabel="y [m]", title="Fig. 3: tracking the reference path",
           aspect="equal")
    ax.legend()
    return fig


def _heading(result):
    fig, ax = _figure()
    ax.plot(result.t, result.q_r[:, 2], "--", color="k", label=r"$\theta_r$")
    ax.plot(result.t, result.q[:, 2], color="C0", label=r"$\theta$")
    ax.set(xlabel="t [s]", ylabel="heading [rad]", title="Fig. 4: orientation angle")
    ax.legend()
    return fig


def _errors(result):
    fig, ax = _figure()
    for k, label in enumerate((r"$x_e$ [m]", r"$y_e$ [m]", r"$\theta_e$ [rad]")):
        ax.plot(result.t, result.q_e[:, k], label=label)
    ax.axhline(0, color="k", lw=0.5)
    ax.set(xlabel="t [s]", ylabel="posture error", title="Fig. 5: posture errors")
    ax.legend()
    return fig


def _observer(result):
    fig, axes = _figure(2, figsize=(7, 6), sharex=True)
    for k, (ax, side) in enumerate(zip(axes, ("left", "right"), strict=True)):
        ax.plot(result.t, result.tau_d[:, k], "--", color="k", label=rf"$\tau_{{d,{side[0]}}}$")
        ax.plot(result.t, result.tau_hat[:, k], color=f"C{k}",
                label=rf"$\hat\tau_{{d,{side[0]}}}$")
        ax.set(ylabel="torque [N m]")
        ax.legend(loc="upper right")
    mu = result.scenario.gains.mu
    axes[0].set_title(rf"Fig. 6: disturbance and its estimate ($\mu$ = {mu:g})")
    axes[1].set(xlabel="t [s]")
    return fig


def make_figures(result) -> list[Figure]:
    """Figs 3-6 of a run as matplotlib figures (for a notebook)."""
    return [make(result) for make in (_trajectory, _heading, _errors, _observer)]


def draw_figures(result, folder: str | Path) -> list[Path]:
    """Draw Figs 3-6 of a run into ``folder``; returns the files written."""
    folder = Path(folder)
    return [_save(fig, folder / name)
            for fig, name in zip(make_figures(result), FIGURES, strict=True)]
