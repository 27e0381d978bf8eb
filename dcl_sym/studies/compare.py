"""Every controller on every scenario with the compiled simulation (``dcl-sym compare``).

Each scenario's own controller is replaced by each compared one
(:meth:`dcl_sym.sim.scenario.Scenario.with_controller`): the controller runs with the gains
the scenario file gives it (``[gains.NAME]``, or ``[gains]`` for the file's own
controller) and otherwise with its own defaults (its published or standard tuning).
With ``tuned=True`` each controller also runs with gains tuned on the paper's scenario
by the same budget (:func:`dcl_sym.studies.tuning.tune`).  With ``tuned_by=FILE`` each
controller is tuned by the requirements of that scenario file
(:func:`dcl_sym.studies.compare_tuned.tuned_by`) and runs on it with those gains (rows of
gains ``tuned-by``), or has a row of status ``infeasible`` naming the binding
requirement and its best value.

The table (``DIR/compare.csv``, ``DIR/compare.md``) has a row per (scenario, controller,
gains), every metric from the solution (every accepted step of the integrator):

- ``rms_position_error``, ``peak_position_error`` [m]: RMS (time-weighted) and peak of
  sqrt(x_e^2 + y_e^2) **after the transient**, a fixed ``transient`` (default 5 s) from
  the start of the run -- not after settling, since a controller without a disturbance
  estimate never settles into the 0.01 band under the paper's disturbances;
- ``rms_heading_error``, ``peak_heading_error`` [rad]: the same for |theta_e| wrapped to
  (-pi, pi] (the physical heading difference: a law that is 2 pi periodic in theta_e may
  settle at theta_e = 2 pi, the same posture);
- ``settling_time`` [s]: :func:`dcl_sym.sim.metrics.settling_time` (band 0.01 on |x_e|,
  |y_e| [m] and the wrapped |theta_e| [rad]); NaN: never within T;
- ``peak_torque`` [N m]: max |tau_l|, |tau_r| (what the wheels get, after the actuator
  limit);
- ``control_effort`` [N^2 m^2 s]: the integral of |tau|^2 over the run;
- ``torque_variation`` [N m/s]: the total variation of the torque per second (the
  ``chattering`` metric);
- ``limit_fraction`` [1]: the share of the run a wheel's torque is at its limit
  (:func:`dcl_sym.sim.metrics.limit_fraction`), and ``held_fraction`` [1]: the share of
  samples at which the command beyond a limit holds the integrators
  (:func:`dcl_sym.sim.metrics.held_fraction`; 0 for a controller without integrators);
  ``dcl-sym tune``'s hard requirement ``limit_fraction`` bounds
  the larger of the two (:func:`dcl_sym.studies.tune.at_limit`);
- ``observer_convergence_time`` [s]: for a controller with a disturbance estimate the
  worst convergence time over the disturbance steps (inf if one never converges); NaN
  for a controller without one.

A run that diverges is a row with ``status = "diverged"`` and its reason; one the
scenario refuses for that controller (e.g. its firmware step is not stable at the
scenario's rate) a row with ``status = "refused"`` and the reason.  A scenario
whose reference speed v_r leaves the range a controller's claims cover
(:attr:`dcl_sym.controllers.Controller.v_r_range`, e.g. v_r < 0 for a law whose V_dot
<= 0 needs v_r > 0) runs, and its row has ``covered = "no"`` with the reason.

Figures (drawn from the full-resolution run: the record merged with the solution):
``metrics_default.png`` (and ``metrics_tuned.png``), a bar chart per metric across
controllers and scenarios, and ``error_<scenario>.png``, the position error against
time of every controller on that scenario.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from ..errors import ScenarioError, SweepError
from ..fileio import check_output_dir
from ..sim.simulator import Simulator
from .compare_figures import draw_comparison
from .compare_roa import compare_regions
from .compare_rows import (
    TRANSIENT,
    check_transient,
    compare_rows,
    resolve_controllers,
    resolve_scenarios,
)
from .compare_tables import Comparison, write_table
from .compare_tuned import GAINS_LABEL, tuning_problems
from .compare_tuned import tuned_by as tuned_by_requirements
from .tuning import TuningSpec, tuned_gains

__all__ = ["run_comparison"]


def _check_roa(roa: int, roa_grid: int) -> None:
    if isinstance(roa, bool) or not isinstance(roa, int) or roa < 0:
        raise SweepError(f"`roa` must be an integer >= 0 (starts per controller), got {roa!r}")
    if roa and (isinstance(roa_grid, bool) or not isinstance(roa_grid, int) or roa_grid < 2):
        raise SweepError(f"`roa_grid` must be an integer >= 2, got {roa_grid!r}")


def run_comparison(controllers: Sequence[str] | str | None = None,
                   scenarios: Sequence[str] | str | None = None, out: str | Path = "build/compare",
                   tuned: bool = False, spec: TuningSpec | None = None,
                   transient: float = TRANSIENT, cache_dir: str | Path = "build/cache",
                   figures: bool = True, log: Callable[[str], None] = lambda _: None,
                   on_row: Callable[[dict], None] | None = None, roa: int = 0,
                   roa_grid: int = 11, tuned_by: str | Path | None = None,
                   tune_settings: Sequence[str] = ()) -> Comparison:
    """Compare ``controllers`` (names or "all") on ``scenarios`` (names, TOML paths,
    already built ``(label, Scenario)`` pairs, or "all") and write the table and figures
    into ``out``.

    With ``tuned``, each controller's gains are tuned on the paper's scenario by ``spec``
    (default :class:`TuningSpec`), kept in ``out/tuned_gains.json`` for a rerun, and each
    controller runs with them beside its defaults.

    Parameters
    ----------
    controllers : sequence of str, str or None
        Names of :data:`dcl_sym.controllers.CONTROLLERS`, or "all" / None for every one.
    scenarios : sequence, str or None
        Shipped scenario names, TOML paths, ``(label, Scenario)`` pairs, or "all" / None
        for the shipped comparison scenarios.
    out : path
        The output folder (``compare.csv``, ``compare.md``, figures).
    tuned : bool
        Also run each controller with gains tuned on the paper's scenario.
    spec : TuningSpec, optional
        The tuning budget and cost (default :class:`TuningSpec`).
    transient : float
        Errors are measured on [transient, T] [s].
    cache_dir : path
        The compiled-library cache.
    figures : bool
        Draw the figures (and keep the records they need).
    log : callable
        Called with a line of progress text.
    on_row : callable, optional
        Called with each row of the table as soon as it is known.
    roa : int
        Starts per controller of its region-of-attraction study under 80 N m
        (:func:`dcl_sym.studies.compare_roa.compare_regions`); 0: none.
    roa_grid : int
        Points per axis of each slice of those studies, >= 2.
    tuned_by : path, optional
        A scenario file: every controller is also tuned by its ``[requirements]``,
        ``[uncertainty]`` and ``[tuning]`` and runs on it at the tuned gains (the
        tunings kept in ``out/tuned_by``, reused for the same problem).  It is compared
        beside ``scenarios`` (named by its stem); without ``scenarios``, alone.
    tune_settings : sequence of str
        ``section.key=value`` settings of that scenario and its tuning (e.g.
        ``tuning.candidates=8``, a reduced budget); they apply to its rows too.

    Returns
    -------
    Comparison
        The rows, the error curves, the tuned gains, the region-of-attraction studies
        (``regions``) and the files written.

    Raises
    ------
    SweepError
        ``roa`` < 0 or ``roa_grid`` < 2 (before any run).
    ScenarioError
        A bad ``tuned_by`` scenario, requirement, budget or setting (before any run).

    Examples
    --------
    >>> import tempfile
    >>> from dcl_sym import run_comparison
    >>> table = run_comparison(["kanayama_ct"], ["circle"], out=tempfile.mkdtemp())
    >>> [(row["scenario"], row["controller"], row["status"]) for row in table.rows]
    [('circle', 'kanayama_ct', 'ok')]
    """
    _check_roa(roa, roa_grid)
    names = resolve_controllers(controllers)
    if scenarios and not isinstance(scenarios, str) and all(
            isinstance(s, tuple) for s in scenarios):
        chosen = list(scenarios)
    elif tuned_by is not None and scenarios is None:
        chosen = []
    else:
        chosen = resolve_scenarios(scenarios)
    spec = spec or TuningSpec()
    out = check_output_dir(out)
    simulator = Simulator(cache_dir)
    by = None
    if tuned_by is not None:
        label = Path(tuned_by).stem
        if label in [name for name, _ in chosen]:
            raise ScenarioError(f"the scenario {label!r} of `tuned_by` is also among the "
                                "compared scenarios: name it once, as `tuned_by`")
        problems = tuning_problems(tuned_by, names, tune_settings)
        base = next(p for p in problems.values() if p is not None).scenario
        check_transient(transient, [*chosen, (label, base)])
        outcomes = tuned_by_requirements(simulator, problems, out / "tuned_by", log)
        chosen.append((label, base))
        by = (label, GAINS_LABEL, outcomes)
    check_transient(transient, chosen)
    tuned_entries = tuned_gains(simulator, names, spec, transient, out, log) if tuned else {}
    rows, curves = compare_rows(simulator, names, chosen, transient,
                                {n: e["gains"] for n, e in tuned_entries.items()},
                                record=figures, on_row=on_row, tuned_by=by)
    comparison = Comparison(rows, curves, tuned_entries, transient, spec if tuned else None)
    comparison.paths = write_table(out, comparison)
    if figures:
        comparison.paths += draw_comparison(comparison, out)
    if roa:
        log(f"region of attraction: {roa} starts and 2 x {roa_grid}^2 slice runs per "
            "controller")
        comparison.regions, paths = compare_regions(names, out, roa, roa_grid,
                                                    cache_dir=cache_dir)
        comparison.paths += paths
    return comparison
