"""The region of attraction of every compared controller (``dcl-sym compare --roa N``):
one study (:func:`dcl_sym.studies.roa.run_roa`) per controller on the same scenario
(:data:`ROA_SETTINGS`: the paper's, under 80 N m per wheel, its base disturbances without
steps, 15 s), in ``DIR/roa/<controller>/``, and

- ``DIR/roa.csv``: a row per controller, the settled share of the box with its 95 %
  interval and the settled runs of each slice;
- ``DIR/roa_controllers.png``: each controller's (y_e, theta_e) slice, side by side.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path

from ..fileio import atomic_write_text
from ..sim.scenario import Scenario
from ..sim.scenario_toml import paper_scenario, with_overrides
from .roa import RegionOfAttraction, draw_slice, run_roa, save_figure

__all__ = ["ROA_SETTINGS", "compare_regions", "roa_base"]

#: The scenario of the comparison's studies, as ``--set`` overrides of the paper's: the
#: study of the anti-windup (80 N m, the base disturbances 20 / 25 N m, 15 s).
ROA_SETTINGS = ("actuators.tau_max=80", "disturbance.left.steps=[]",
                "disturbance.right.steps=[]", "simulation.T=15")


def roa_base(controller: str, settings: Sequence[str] = ROA_SETTINGS) -> Scenario:
    """The paper's scenario with ``settings`` and the controller ``controller`` (its
    default gains)."""
    return with_overrides(paper_scenario(), list(settings)).with_controller(controller)


def compare_regions(controllers: Sequence[str], out: str | Path, samples: int,
                    grid: int = 11, settings: Sequence[str] = ROA_SETTINGS,
                    cache_dir: str | Path = "build/cache", workers: int | None = None
                    ) -> tuple[dict[str, RegionOfAttraction], list[Path]]:
    """A region-of-attraction study of each controller into ``out/roa/<name>/``, the
    table and the figure of them all (see the module doc).

    Parameters
    ----------
    controllers : sequence of str
        Names of :data:`dcl_sym.controllers.CONTROLLERS`.
    out : str or pathlib.Path
        The comparison's folder.
    samples : int
        Latin-hypercube starts in the box per controller, >= 1.
    grid : int
        Points per axis of each slice, >= 2.
    settings : sequence of str
        Overrides of the paper's scenario (default :data:`ROA_SETTINGS`).
    cache_dir, workers
        As for :func:`dcl_sym.studies.roa.run_roa`.

    Returns
    -------
    (dict of str to RegionOfAttraction, list of pathlib.Path)
        The study of each controller, and the files written (``roa.csv``,
        ``roa_controllers.png``).
    """
    out = Path(out)
    bases = {name: roa_base(name, settings) for name in controllers}
    studies = {name: run_roa(base, out / "roa" / name, samples, grid=grid, workers=workers,
                             progress=False, cache_dir=cache_dir)
               for name, base in bases.items()}
    return studies, [_write_table(out / "roa.csv", studies, bases),
                     _figure(out / "roa_controllers.png", studies, bases)]


def _write_table(path: Path, studies: dict[str, RegionOfAttraction],
                 bases: dict[str, Scenario]) -> Path:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(["controller", "tau_max [N m]", "T [s]", "samples", "settled", "fraction",
                     "low_95", "high_95", "slice_y_theta_settled", "slice_x_y_settled",
                     "slice_runs"])
    for name, study in studies.items():
        low, high = study.interval
        writer.writerow([name, repr(bases[name].tau_max[0]), repr(bases[name].T),
                         study.samples, study.settled, repr(study.fraction), repr(low),
                         repr(high), study.slices["y_theta"]["settled"],
                         study.slices["x_y"]["settled"],
                         study.slices["y_theta"]["settling_time"].size])
    return atomic_write_text(path, text.getvalue())


def _figure(path: Path, studies: dict[str, RegionOfAttraction],
            bases: dict[str, Scenario]) -> Path:
    from matplotlib.figure import Figure

    columns = min(3, len(studies))
    rows = -(-len(studies) // columns)
    fig = Figure(figsize=(6.0 * columns, 5.2 * rows), layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    handles = []
    for ax, (name, study) in zip(axes, studies.items(), strict=False):
        handles = draw_slice(fig, ax, study, "y_theta", bases[name])
    for ax in axes[len(studies):]:
        ax.set_axis_off()
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles),
               fontsize="small")
    return save_figure(fig, path)
