"""Region of attraction: from which initial errors a controller, under its torque limits
and disturbance, settles — the fraction of a box of initial errors, and the boundary on
two slices through it — on the sweep machinery (:func:`dcl_sym.studies.sweep.run_sweep`).

A study is three sweeps of the scenario, each in its own folder of ``out`` (written by
batches, resumable):

- ``box/``: ``samples`` Latin-hypercube points of (x_e, y_e, theta_e) in the box; the
  fraction that settles estimates the box's share of the region, with a 95 % Wilson
  interval;
- ``slice_y_theta/``: an n x n grid of (y_e, theta_e) at x_e = the middle of its range;
- ``slice_x_y/``: an n x n grid of (x_e, y_e) at theta_e = the middle of its range.

A run *settles* when it has a settling time (its errors |x_e|, |y_e| [m], |theta_e|
[rad] end within the 0.01 band of :mod:`dcl_sym.sim.metrics` and stay there to T);
a run that diverges or never settles does not.  ``out`` receives ``roa.csv`` (every run:
its part, initial errors, whether it settled, settling time, peak torque, the reason of
a failed run), ``roa.json`` (the summary) and the figures ``roa_y_theta.png`` and
``roa_x_y.png`` (settling time per cell, the cells that do not settle, the boundary).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..controllers.closed_loop import state_layout
from ..core.checks import RegionClaim
from ..core.params import RobotParams
from ..core.tracking import inverse_error_transform
from ..errors import ParameterTypeError, SweepError
from ..fileio import atomic_write_bytes, atomic_write_text
from ..sim.limits import reference_start
from ..sim.physics import PlantPhysics
from ..sim.scenario import Scenario
from ..sim.scenario_toml import with_overrides
from ..sim.simulator import initial_state
from ..verify.region import certify_region, composite_function
from .sweep import Variation, check_runs_fit, run_sweep

__all__ = ["BOX", "ERRORS", "PARTS", "RegionOfAttraction", "certified_set", "composite_at_starts",
           "check_study", "draw_slice", "parse_box", "run_roa", "save_figure", "slice_figure",
           "started_parts", "wilson_interval"]

#: The initial errors a study varies, with their units.
ERRORS = {"x_e": "m", "y_e": "m", "theta_e": "rad"}
#: The default box of initial errors: |x_e|, |y_e| <= 3 m, |theta_e| <= 3.1 rad.
BOX = {"x_e": (-3.0, 3.0), "y_e": (-3.0, 3.0), "theta_e": (-3.1, 3.1)}
#: The slices: (file stem, the two varied errors, the fixed one).
_SLICES = (("y_theta", ("y_e", "theta_e"), "x_e"), ("x_y", ("x_e", "y_e"), "theta_e"))
#: Points per axis of the grid on which a slice's W is evaluated for the edge of the
#: certified set (W needs no run).
_FINE = 201
_LABELS = {"x_e": "$x_e$ [m]", "y_e": "$y_e$ [m]", "theta_e": r"$\theta_e$ [rad]"}


def parse_box(texts: Sequence[str]) -> dict[str, tuple[float, float]]:
    """The box of initial errors: :data:`BOX` with the ranges ``NAME=lo:hi`` given.

    Parameters
    ----------
    texts : sequence of str
        ``x_e=-2:2``, ``theta_e=-1:1``, ... (NAME one of :data:`ERRORS`, in its unit).

    Returns
    -------
    dict of str to (float, float)
        Each error's (low, high), low < high.

    Raises
    ------
    SweepError
        An unknown name, a name given twice, a malformed or empty range.
    """
    if isinstance(texts, str) or not all(isinstance(t, str) for t in texts):
        raise ParameterTypeError(f"`texts` must be a list of 'NAME=lo:hi' strings, got "
                                 f"{texts!r}")
    box, given = dict(BOX), {}
    for text in texts:
        name, _, spec = (part.strip() for part in text.partition("="))
        if name not in ERRORS:
            raise SweepError(f"`--box` names one of {', '.join(ERRORS)}, got {name!r} "
                             f"(in {text!r})")
        if name in given:
            raise SweepError(f"`--box {name}` is given twice ({given[name]!r} and {text!r}); "
                             "give each range once")
        given[name] = text
        parts = spec.split(":")
        try:
            low, high = (float(p) for p in parts)
        except ValueError:
            raise SweepError(f"`--box {name}` must be lo:hi (numbers, {ERRORS[name]}), got "
                             f"{spec!r}") from None
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise SweepError(f"`--box {name}` must be lo:hi with finite lo < hi, got {spec!r}")
        box[name] = (low, high)
    return box


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a binomial fraction k / n (95 % for the default z).

    Parameters
    ----------
    k, n : int
        Successes and trials, 0 <= k <= n, n >= 1.
    z : float
        Normal quantile of the confidence level.

    Returns
    -------
    (float, float)
        Its lower and upper end, in [0, 1].
    """
    if not (n >= 1 and 0 <= k <= n):
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k = {k}, n = {n}")
    p, z2 = k / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass
class RegionOfAttraction:
    """What a study found.

    Parameters
    ----------
    box : dict of str to (float, float)
        The box of initial errors [m, m, rad].
    samples : int
        Runs in the box.
    settled : int
        Of those, how many settled.
    slices : dict of str to dict
        Per slice (``y_theta``, ``x_y``): ``axes`` (the two varied errors), ``fixed``
        (name, value), ``grid`` (the two axes' values), ``settling_time`` (n, n) [s]
        (rows along the second axis; NaN: does not settle) and ``settled`` (count).
    paths : list of pathlib.Path
        The files written.
    certified : dict or None
        With a certified set (:func:`certified_set`): ``claim`` (its id), ``level`` c,
        ``inside`` and ``inside_settled`` (starts of the box with W < c, and of those
        how many settle), and per slice ``W`` (n, n) [m^2] at its starts (as
        ``settling_time``); None without.

    Examples
    --------
    >>> from dcl_sym import RegionOfAttraction
    >>> roa = RegionOfAttraction(box={"x_e": (-1.0, 1.0)}, samples=200, settled=196)
    >>> roa.fraction, [round(x, 3) for x in roa.interval]
    (0.98, [0.95, 0.992])
    """

    box: dict[str, tuple[float, float]]
    samples: int
    settled: int
    slices: dict[str, dict] = field(default_factory=dict)
    paths: list[Path] = field(default_factory=list)
    certified: dict | None = None

    @property
    def fraction(self) -> float:
        """The share of the box's samples that settle."""
        return self.settled / self.samples

    @property
    def interval(self) -> tuple[float, float]:
        """Its 95 % Wilson interval."""
        return wilson_interval(self.settled, self.samples)


#: The study's parts: the folders of ``out`` holding its three sweeps, in their order.
PARTS = ("box", *(f"slice_{stem}" for stem, _, _ in _SLICES))


def started_parts(out: str | Path) -> list[str]:
    """The parts of a study in ``out`` that were started (their sweep is on disk).

    Parameters
    ----------
    out : str or pathlib.Path
        The study's folder.

    Returns
    -------
    list of str
        Of :data:`PARTS`, those with a ``sweep.json``.
    """
    return [part for part in PARTS if (Path(out) / part / "sweep.json").exists()]


def check_study(out: str | Path, samples: int, grid: int, resume: bool) -> None:
    """Check, before any run, that the whole study fits in memory and that ``out``
    holds no study (or, to ``resume``, one was started there).

    Parameters
    ----------
    out : str or pathlib.Path
        The study's folder.
    samples, grid, resume
        As for :func:`run_roa`.

    Raises
    ------
    SweepError
        What would stop the study, named.
    """
    check_runs_fit(samples + len(_SLICES) * grid * grid, f"{samples:,} samples and "
                   f"{len(_SLICES)} slices of {grid:,} x {grid:,}", "study",
                   "give a smaller --grid or fewer --samples")
    started = started_parts(out)
    if started and not resume:
        raise SweepError(f"{out} already holds a study (its {', '.join(started)}); pass "
                         "--resume to finish it, or choose another folder")
    if resume and not started:
        raise SweepError(f"nothing to resume in {out}: no part of a study was started "
                         "there; run it without --resume")


def _settled(row: dict) -> bool:
    return not row["diverged"] and math.isfinite(row["settling_time"])


def run_roa(base: Scenario, out: str | Path, samples: int, grid: int = 21,
            box: dict[str, tuple[float, float]] | None = None, seed: int = 0,
            workers: int | None = None, resume: bool = False, progress: bool = True,
            cache_dir: str | Path = "build/cache",
            certified: tuple[RegionClaim, float] | None = None) -> RegionOfAttraction:
    """Run a region-of-attraction study of ``base`` into the folder ``out``.

    Parameters
    ----------
    base : Scenario
        Controller, limits (``tau_max``), disturbance, reference and horizon T of every
        run; its initial errors are replaced, its initial velocity kept.
    out : str or pathlib.Path
        The study's folder (see the module doc).
    samples : int
        Latin-hypercube runs in the box, >= 1.
    grid : int
        Points per axis of each slice, >= 2 (grid**2 runs per slice).
    box : dict of str to (float, float), optional
        The box of initial errors (:func:`parse_box`); default :data:`BOX`.
    seed : int
        Seed of the box's samples.
    workers, progress, cache_dir
        As for :func:`dcl_sym.studies.sweep.run_sweep`.
    resume : bool
        Finish the study already in ``out``, from whichever part it was stopped in (the
        parts it never started are run whole).
    certified : (RegionClaim, float), optional
        A region claim of the controller and its certified level c
        (:func:`certified_set`): W is evaluated at every start, the starts inside {W <
        c} are counted (with those that settle) and the figures draw the set's edge.

    Returns
    -------
    RegionOfAttraction

    Raises
    ------
    SweepError
        A bad number of samples or grid points, a bad box, a study too large for the
        memory, a folder that holds a study (without ``resume``) or none (with it): all
        checked before the first run.

    Examples
    --------
    >>> import tempfile
    >>> from dcl_sym import paper_scenario, run_roa, with_overrides
    >>> base = with_overrides(paper_scenario(), ["simulation.T=6", "disturbance.left.steps=[]",
    ...                                          "disturbance.right.steps=[]"])
    >>> roa = run_roa(base, tempfile.mkdtemp(), samples=4, grid=2, workers=1, progress=False)
    >>> roa.samples, 0 <= roa.settled <= 4
    (4, True)
    """
    if not isinstance(base, Scenario):
        raise ParameterTypeError(f"`base` must be a Scenario, got {base!r}")
    box = parse_box([]) if box is None else box
    if not isinstance(box, dict) or set(box) != set(ERRORS):
        raise SweepError(f"`box` must give the range of each of {', '.join(ERRORS)}, got "
                         f"{sorted(box)}")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SweepError(f"`samples` must be an integer >= 1, got {samples!r}")
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 2:
        raise SweepError(f"`grid` must be an integer >= 2 (points per axis), got {grid!r}")
    out = Path(out)
    check_study(out, samples, grid, resume)
    started = started_parts(out)
    options = {"workers": workers, "progress": progress, "cache_dir": cache_dir}
    ranges = [Variation(f"initial.{n}", low=lo, high=hi) for n, (lo, hi) in box.items()]
    points, rows = run_sweep(base, ranges, out / "box", samples=samples, seed=seed,
                             resume="box" in started, **options)
    table = [("box", point, row) for point, row in zip(points, rows, strict=True)]
    study = RegionOfAttraction(box, samples, sum(map(_settled, rows)))
    if certified is not None:
        study.certified = _inside(base, certified, points, rows)
    for stem, axes, fixed in _SLICES:
        values = {n: tuple(np.linspace(*box[n], grid).tolist()) for n in axes}
        middle = 0.5 * (box[fixed][0] + box[fixed][1])
        at = with_overrides(base, [f"initial.{fixed}={middle!r}"])
        points, rows = run_sweep(at, [Variation(f"initial.{n}", values[n]) for n in axes],
                                 out / f"slice_{stem}", resume=f"slice_{stem}" in started,
                                 **options)
        times = np.array([r["settling_time"] if _settled(r) else math.nan for r in rows])
        study.slices[stem] = {"axes": axes, "fixed": (fixed, middle),
                              "grid": [values[n] for n in axes],
                              "settling_time": times.reshape(grid, grid).T,
                              "settled": int(np.isfinite(times).sum())}
        if certified is not None:
            study.slices[stem].update(_slice_composite(at, certified[0], axes, fixed, middle,
                                                       values, box))
        table += [(f"slice_{stem}", {**point, f"initial.{fixed}": middle}, row)
                  for point, row in zip(points, rows, strict=True)]
    study.paths = [_write_table(out / "roa.csv", table),
                   _write_summary(out / "roa.json", study, base),
                   *(save_figure(slice_figure(study, stem, base), out / f"roa_{stem}.png")
                     for stem, _, _ in _SLICES)]
    return study


def composite_at_starts(base: Scenario, claim: RegionClaim,
                        starts: Sequence[Sequence[float]]) -> np.ndarray:
    """The composite function W of a region claim (:mod:`dcl_sym.verify.region`) at
    each start of a study of ``base``: t = 0, the initial errors given, the scenario's
    initial velocity, the controller state 0, its disturbance at t = 0.

    Parameters
    ----------
    base : Scenario
        The study's scenario (its controller declares ``claim``).
    claim : RegionClaim
        The claim whose W is evaluated.
    starts : sequence of (x_e, y_e, theta_e)
        The initial errors [m, m, rad].

    Returns
    -------
    numpy.ndarray, (len(starts),)
        W [m^2] at each start: a start with W below the claim's certified level starts
        inside the certified set.
    """
    W = composite_function(base.descriptor, claim)
    tau_d = [base.left.at(0.0), base.right.at(0.0)]
    p = base.descriptor.param_vector(base.robot, base.gains)
    # X(0) of every start at once: initial_state's, with the posture from each error
    X0, layout = initial_state(base), state_layout(base.descriptor)
    q_r0 = ca.DM([*_reference_point(base), X0[layout["theta_r"]]])
    q_e = ca.SX.sym("q_e", 3)
    X = ca.vertcat(inverse_error_transform(q_r0, q_e), ca.DM(X0[layout.through("nu", "theta_r")]))
    starts = np.asarray(starts, dtype=float).reshape(-1, 3).T
    at = ca.Function("W0", [q_e], [W(0.0, X, tau_d, p)]).map(starts.shape[1])
    return np.array(at(starts)).ravel()


def _inside(base: Scenario, certified: tuple[RegionClaim, float], points: list[dict],
            rows: list[dict]) -> dict:
    """The starts of the box inside the certified set {W < c}, and how many settle."""
    claim, level = certified
    W = composite_at_starts(base, claim, [[p[f"initial.{n}"] for n in ERRORS] for p in points])
    return {"claim": claim.id, "level": level, "inside": int(np.sum(W < level)),
            "inside_settled": sum(_settled(r) for r, w in zip(rows, W, strict=True)
                                  if w < level)}


def _slice_composite(at: Scenario, claim: RegionClaim, axes: tuple[str, str], fixed: str,
                     middle: float, values: dict, box: dict) -> dict:
    """W at a slice's starts (``W``, as its settling times) and on a grid of
    :data:`_FINE` points per axis (``W_fine``, ``grid_fine``: the set's edge drawn)."""
    def on(grids: list) -> np.ndarray:
        u, v = np.meshgrid(*grids)  # rows along the second axis
        starts = np.zeros((u.size, 3))
        for k, name in enumerate(ERRORS):
            starts[:, k] = {axes[0]: u.ravel(), axes[1]: v.ravel()}.get(name, middle)
        return composite_at_starts(at, claim, starts).reshape(u.shape)

    fine = [np.linspace(*box[n], _FINE) for n in axes]
    return {"W": on([np.asarray(values[n]) for n in axes]), "W_fine": on(fine),
            "grid_fine": fine}


def _reference_point(base: Scenario) -> np.ndarray:
    """x_r, y_r of the reference at t = 0 [m]."""
    return reference_start(base.reference)[0:2]


def certified_set(base: Scenario, level: float | None = None) -> tuple[RegionClaim, float]:
    """The certified set of the scenario's controller: its first region claim and the
    level of the verifier's search (:func:`dcl_sym.verify.region.certify_region`, the
    default effort) -- a certificate only when that search converged (the claim
    ``holds-numerically`` in ``make verify``); otherwise an estimate from above.  The
    claim is stated at its own settings, so the scenario must have them: the claim's
    torque limit on both wheels, reference and constant disturbance, the default robot
    (the plant the model) and gains, a continuous-time controller and ideal sensors; the
    initial errors and velocity are free.

    Parameters
    ----------
    base : Scenario
        The study's scenario.
    level : float, optional
        The claim's level c [m^2] where the claim is decided already (``numbers["level"]``
        of its :class:`dcl_sym.verify.engine.ClaimResult`, e.g. through the cache ``make
        verify`` keeps); None: the search is run.

    Returns
    -------
    (RegionClaim, float)
        The claim and its level c [m^2].

    Raises
    ------
    SweepError
        The controller declares no region claim, or the scenario differs from its
        settings (each difference named).
    """
    controller = base.descriptor
    if not controller.region_claims:
        raise SweepError(f"`--certified`: controller `{controller.name}` declares no region "
                         "claim (see `make verify`)")
    claim = controller.region_claims[0]
    differs = [text for text, same in (
        (f"actuators.tau_max = {claim.tau_max:g}", base.tau_max == (claim.tau_max,) * 2),
        (f"reference.name = {claim.reference}", base.reference == claim.reference),
        (f"disturbance.left = {claim.tau_d[0]:g}, disturbance.right = {claim.tau_d[1]:g} "
         "N m without steps", not base.left.steps and not base.right.steps
         and (base.left.base, base.right.base) == tuple(claim.tau_d)),
        ("the default robot, plant and gains", base.robot == RobotParams()
         and base.plant_params == base.robot and base.gains == controller.default_gains()),
        ("the model as the plant", base.physics == PlantPhysics()),
        ("simulation.controller_rate = 0 and ideal sensors",
         base.controller_rate == 0 and base.sensors.ideal)) if not same]
    if differs:
        raise SweepError(f"`--certified` needs the settings of `{claim.id}`: "
                         + "; ".join(differs))
    return claim, certify_region(controller, claim)["level"] if level is None else level


def _write_table(path: Path, table: list[tuple[str, dict, dict]]) -> Path:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(["part", "x_e [m]", "y_e [m]", "theta_e [rad]", "settled",
                     "settling_time [s]", "peak_torque [N m]", "reason"])
    for part, point, row in table:
        writer.writerow([part, *(repr(float(point[f"initial.{n}"])) for n in ERRORS),
                         int(_settled(row)), repr(row["settling_time"]),
                         repr(row["peak_torque"]), row["reason"]])
    return atomic_write_text(path, text.getvalue())


def _write_summary(path: Path, study: RegionOfAttraction, base: Scenario) -> Path:
    low, high = study.interval
    summary = {
        "controller": base.controller, "tau_max": list(base.tau_max), "T": base.T,
        "box": {n: list(r) for n, r in study.box.items()}, "samples": study.samples,
        "settled": study.settled, "fraction": study.fraction, "interval_95": [low, high],
        "slices": {stem: {"axes": list(s["axes"]), "at": list(s["fixed"]),
                          "runs": int(s["settling_time"].size), "settled": s["settled"]}
                   for stem, s in study.slices.items()},
    }
    if study.certified is not None:
        summary["certified"] = {
            **study.certified,
            "slices": {stem: {"inside": int(np.sum(s["W"] < study.certified["level"])),
                              "inside_settled": int(np.sum(np.isfinite(s["settling_time"])
                                                           & (s["W"] < study.certified[
                                                               "level"])))}
                       for stem, s in study.slices.items()}}
    return atomic_write_text(path, json.dumps(summary, indent=2) + "\n")


def _limits(base: Scenario) -> str:
    low, high = base.tau_max
    if math.isinf(low) and math.isinf(high):
        return "no torque limit"
    return f"tau_max = {low:g} N m" if low == high else f"tau_max = {low:g}, {high:g} N m"


def _edges(centres: np.ndarray) -> np.ndarray:
    """The cell edges of a uniform grid of cell centres."""
    half = 0.5 * (centres[1] - centres[0])
    return np.concatenate([centres - half, [centres[-1] + half]])


def _boundary(settled: np.ndarray, u: np.ndarray, v: np.ndarray) -> list[np.ndarray]:
    """The segments between cells that settle and cells that do not (rows of
    ``settled`` along v, columns along u), each as a (2, 2) array of points."""
    eu, ev = _edges(u), _edges(v)
    segments = []
    for j, i in zip(*np.nonzero(settled[:, 1:] != settled[:, :-1]), strict=True):
        segments.append(np.array([[eu[i + 1], ev[j]], [eu[i + 1], ev[j + 1]]]))
    for j, i in zip(*np.nonzero(settled[1:, :] != settled[:-1, :]), strict=True):
        segments.append(np.array([[eu[i], ev[j + 1]], [eu[i + 1], ev[j + 1]]]))
    return segments


def draw_slice(fig, ax, study: RegionOfAttraction, stem: str, base: Scenario) -> list:
    """Draw one slice of the study on ``ax`` (its colour bar beside it on ``fig``): the
    settling time of each grid cell [s] (colour), the cells that do not settle (grey),
    the boundary between them (black) and, with a certified set, its edge (red).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure of ``ax``.
    ax : matplotlib.axes.Axes
        Where to draw.
    study : RegionOfAttraction
        A finished study.
    stem : {"y_theta", "x_y"}
        Which slice.
    base : Scenario
        The study's scenario (its controller and limits name the panel).

    Returns
    -------
    list
        The legend's handles.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    part = study.slices[stem]
    (a, b), (fixed, at) = part["axes"], part["fixed"]
    u, v = (np.asarray(g) for g in part["grid"])
    times = part["settling_time"]
    settled = np.isfinite(times)
    if settled.any():
        mesh = ax.pcolormesh(u, v, times, shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label="settling time [s]")
    else:  # no colour to scale: say so where the colour bar would be
        ax.text(0.5, 0.5, "no start settles\n(errors within 0.01 by T)", ha="center",
                va="center", transform=ax.transAxes, bbox={"facecolor": "w"})
    ax.pcolormesh(u, v, np.where(settled, np.nan, 1.0), shading="nearest",
                  cmap=ListedColormap(["0.75"]))
    ax.add_collection(LineCollection(_boundary(settled, u, v), colors="k", linewidths=1.5))
    handles = [Patch(facecolor="0.75", label="does not settle"),
               Patch(facecolor="none", edgecolor="k", linewidth=1.5, label="boundary")]
    if study.certified is not None and "W" in part:
        level = study.certified["level"]
        ax.contour(*part["grid_fine"], part["W_fine"], levels=[level], colors="r",
                   linewidths=1.5)
        handles.append(Line2D([], [], color="r", linewidth=1.5,
                              label=f"certified set W < {level:.3g} ({study.certified['claim']})"))
    ax.set(xlabel=_LABELS[a], ylabel=_LABELS[b],
           title=f"{base.controller}, {_limits(base)}, T = {base.T:g} s\n"
                 f"slice at {fixed} = {at:g} {ERRORS[fixed]}: {part['settled']} of "
                 f"{times.size} settle; box: {study.settled} of {study.samples}")
    return handles


def slice_figure(study: RegionOfAttraction, stem: str, base: Scenario):
    """One slice of the study (:func:`draw_slice`) as a figure with its legend.

    Parameters
    ----------
    study : RegionOfAttraction
        A finished study.
    stem : {"y_theta", "x_y"}
        Which slice.
    base : Scenario
        The study's scenario (its controller and limits name the figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 5.6), layout="constrained")
    handles = draw_slice(fig, fig.subplots(), study, stem, base)
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles),
               fontsize="small")
    return fig


def save_figure(fig, path: Path) -> Path:
    """Write a figure as PNG (110 dpi), atomically; returns ``path``."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return atomic_write_bytes(path, buffer.getvalue())
