"""The commands that run the compiled code: ``simulate``, ``sweep``, ``roa``, ``compare``,
``crosscheck``."""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import traceback
from collections.abc import Sequence

from .options import at_least_two, names, positive_int, scenario_from_args, scenario_options, seed


def _simulate(args: argparse.Namespace) -> int:
    from ..fileio import check_not_an_input, check_output_dir
    from ..sim.figures import draw_figures
    from ..sim.metrics import METRIC_UNITS
    from ..sim.mujoco_plant import INTEGRATOR
    from ..sim.results import check_record_path
    from ..sim.simulator import Simulator

    scenario = scenario_from_args(args)
    check_record_path(args.out)
    check_not_an_input(args.out, [args.config])
    if args.plots:
        check_output_dir(args.plots)
    result = Simulator(args.cache).run(scenario)
    # the files first: what is printed cannot lose them (a broken pipe, a full stdout)
    written = [result.save(args.out), *(draw_figures(result, args.plots) if args.plots else ())]
    how = (f"{scenario.method}, rtol {scenario.rtol:g}, atol {scenario.atol:g}"
           if scenario.method == "dopri5" else f"rk4, h {scenario.h:g} s")
    if scenario.physics.engine == "mujoco":
        how = f"MuJoCo {INTEGRATOR}, h <= {scenario.physics.timestep:g} s"
    print(f"simulated {scenario.T:g} s ({result.steps} steps of {how}; controller "
          f"{scenario.controller}, "
          f"reference {scenario.reference}); {len(result.t)} records")
    for key, value in result.metrics.items():
        if key != "observer":
            missing = "never" if key == "settling_time" else "- (the run never settles)"
            print(f"  {key:<20} {_metric(value, '.6g', METRIC_UNITS[key], missing)}")
    for step in result.metrics["observer"]:
        converged = _metric(step["convergence_time"], ".3g", "s", "")
        print(f"  observer after the {step['wheel']} step at t = {step['t']:g} s: "
              + (f"converged in {converged}, " if converged else "never converged, ")
              + f"overshoot {step['overshoot']:.3g} %, error 0.5 s later "
              f"{step['error_0_5s']:.3g} N m")
    for path in written:
        print(f"wrote {path}")
    return 0


def _metric(value: float, spec: str, unit: str, missing: str) -> str:
    """A metric with its unit, or ``missing`` for NaN (e.g. the settling time of a run
    that never settles: "never", as compare prints it)."""
    return missing if math.isnan(value) else f"{value:{spec}} {unit}"


def _runs(n: int) -> str:
    """``n`` runs, in words ("1 run", "3 runs")."""
    return f"{n} run" if n == 1 else f"{n} runs"


def _resume_command(argv: Sequence[str]) -> str:
    return "dcl-sym " + shlex.join([*argv, *([] if "--resume" in argv else ["--resume"])])


def _interrupted(args: argparse.Namespace, kept: str | None) -> int:
    """Exit 130 for Ctrl-C in a study: what is ``kept`` and the command that continues
    it, or that nothing was (None: it had not started)."""
    if args.debug:
        traceback.print_exc()
    name = "study" if args.command == "roa" else args.command
    print(f"\ninterrupted: {kept}; to continue: {_resume_command(args.argv)}" if kept else
          f"\ninterrupted before the {name} started; nothing is kept", file=sys.stderr)
    return 130


def _sweep(args: argparse.Namespace) -> int:
    from ..fileio import check_output_dir
    from ..studies.sweep import SweepError, connect, parse_variation, run_sweep, sweep_progress

    if args.scheduler is not None and args.backend != "dask":
        raise SweepError(f"--scheduler needs --backend dask, got --backend {args.backend}")
    for option, value in (("--method", args.method), ("--seed", args.seed)):
        if value is not None and args.samples is None:
            raise SweepError(f"`{option} {value}` is for sampled sweeps: give --samples N "
                             "(and ranges lo:hi), or drop it for a grid")
    base = scenario_from_args(args)
    variations = [parse_variation(v) for v in args.vary or []]
    check_output_dir(args.out)
    client = None if args.scheduler is None else connect(args.scheduler)
    try:
        points, rows = run_sweep(
            base, variations, args.out, samples=args.samples, method=args.method or "lhs",
            seed=args.seed or 0, workers=args.workers, batch_size=args.batch,
            resume=args.resume, backend=args.backend, progress=not args.no_progress,
            cache_dir=args.cache, client=client,
        )
    except KeyboardInterrupt:
        try:
            kept, total = sweep_progress(args.out)
        except (OSError, ValueError, KeyError):
            return _interrupted(args, None)
        return _interrupted(args, f"{kept} of {total} batches are kept in {args.out}/batches")
    finally:
        if client is not None:
            client.close()
    failed = sum(r["diverged"] for r in rows)
    print(f"{_runs(len(rows))} ({failed} diverged); table: {args.out}/results.csv, "
          f"{args.out}/results.npz")
    return 0


def _roa(args: argparse.Namespace) -> int:
    from ..fileio import check_output_dir
    from ..studies.roa import certified_set, check_study, parse_box, run_roa, started_parts

    if args.controller:
        args.set = [*(args.set or []), f"controller.name={args.controller}"]
    base = scenario_from_args(args)
    box = parse_box(args.box or [])
    check_output_dir(args.out)
    check_study(args.out, args.samples, args.grid, args.resume)
    certified = certified_set(base) if args.certified else None
    try:
        study = run_roa(base, args.out, args.samples, grid=args.grid, box=box, seed=args.seed,
                        workers=args.workers, resume=args.resume,
                        progress=not args.no_progress, cache_dir=args.cache,
                        certified=certified)
    except KeyboardInterrupt:
        parts = started_parts(args.out)
        return _interrupted(args, parts and f"the finished batches of its {', '.join(parts)} "
                            f"are kept in {args.out}")
    low, high = study.interval
    print(f"settled fraction of the box: {study.settled} of {study.samples} = "
          f"{study.fraction:.3f} (95 % interval {low:.3f}-{high:.3f})")
    for part in study.slices.values():
        (a, b), (fixed, at) = part["axes"], part["fixed"]
        print(f"  slice ({a}, {b}) at {fixed} = {at:g}: {part['settled']} of "
              f"{part['settling_time'].size} settle")
    if study.certified:
        found = study.certified
        print(f"certified set W < {found['level']:.4g} ({found['claim']}): {found['inside']} "
              f"of {study.samples} starts of the box inside, {found['inside_settled']} of "
              "them settle")
    print("wrote " + ", ".join(str(p) for p in study.paths))
    return 0


def _compare(args: argparse.Namespace) -> int:
    from ..errors import ScenarioError
    from ..fileio import check_output_dir
    from ..studies.compare import run_comparison
    from ..studies.compare_rows import resolve_controllers, resolve_scenarios
    from ..studies.tuning import TuningSpec

    controllers = resolve_controllers(names(args.controllers))
    if args.tuned_by_set and not args.tuned_by:
        raise ScenarioError("--tuned-by-set needs --tuned-by SCENARIO.toml")
    # with --tuned-by alone, its scenario alone; else the named ones (default: all)
    given = args.scenarios or (None if args.tuned_by else "all")
    scenarios = resolve_scenarios(names(given)) if given else None
    spec = TuningSpec(runs=args.tuning_runs, seed=args.seed)
    check_output_dir(args.out)

    def row(r: dict) -> None:
        if r["status"] != "ok":
            what = f"{r['status']}: {r['note']}"
        else:
            what = (f"RMS position error {r['rms_position_error'] * 1e3:.3g} mm, peak torque "
                    f"{r['peak_torque']:.4g} N m")
            if r["covered"] == "no":
                what += " (outside its claims)"
        print(f"  {r['scenario']:<15} {r['controller']:<14} {r['gains']:<8} {what}", flush=True)

    comparison = run_comparison(controllers, scenarios, args.out, tuned=args.tuned, spec=spec,
                                transient=args.transient, cache_dir=args.cache,
                                log=lambda line: print(line, flush=True), on_row=row,
                                roa=args.roa, roa_grid=args.roa_grid,
                                figures=not args.no_figures, tuned_by=args.tuned_by,
                                tune_settings=args.tuned_by_set or [])
    diverged = sum(r["status"] == "diverged" for r in comparison.rows)
    infeasible = sum(r["status"] == "infeasible" for r in comparison.rows)
    for name, study in comparison.regions.items():
        low, high = study.interval
        print(f"  region of attraction, {name:<14} {study.settled} of {study.samples} starts "
              f"settle ({study.fraction:.3f}, 95 % interval {low:.3f}-{high:.3f})")
    print(f"{_runs(len(comparison.rows))} ({diverged} diverged"
          + (f", {infeasible} tunings by requirements infeasible" if args.tuned_by else "")
          + "); wrote "
          + ", ".join(str(p) for p in comparison.paths))
    return 0


def _crosscheck(args: argparse.Namespace) -> int:
    from ..fileio import check_output_dir
    from ..sim.physics import require_mujoco
    from ..sim.simulator import Simulator
    from ..studies.engine_check import crosscheck

    require_mujoco()
    check_output_dir(args.out)
    found = crosscheck(Simulator(args.cache), args.out)
    open_loop, closed = found["open_loop"], found["closed_loop"]
    print(f"open loop, 5 s, {open_loop['path']:.1f} m: model and MuJoCo within "
          f"{open_loop['position'] * 1e3:.3g} mm ({open_loop['position_pct']:.3g} % of the "
          f"path), {open_loop['heading'] * 1e3:.3g} mrad")
    for name, wrong in found["wrong_robots"].items():
        print(f"  {name}: {wrong['position']:.3g} m ({wrong['position_pct']:.3g} %)")
    print(f"the paper's scenario at 1 kHz: within {closed['position'] * 1e3:.3g} mm, "
          f"{closed['torque']:.3g} N m ({closed['torque_pct']:.3g} % of the peak torque)")
    print(f"wrote {args.out}/crosscheck.json, {args.out}/model_vs_mujoco.png")
    return 0


def simulate_arguments(parser: argparse.ArgumentParser) -> None:
    scenario_options(parser)
    parser.add_argument("--out", required=True,
                        help="result file: .npz, or .csv (with PATH.metrics.json beside it)")
    parser.add_argument("--record-dt", type=float, metavar="DT",
                        help="record spacing [s] (default: the scenario's "
                        "simulation.record_dt, 0.001; 0 records every step)")
    parser.add_argument("--plots", help="folder for the figures (Figs 3-6 and the torques)")
    parser.set_defaults(func=_simulate)


def sweep_arguments(parser: argparse.ArgumentParser) -> None:
    scenario_options(parser)
    parser.add_argument("--vary", action="append", metavar="FIELD=SPEC", required=True,
                        help="lo:hi:n (n values), v1,v2,... (a list), or lo:hi with --samples; "
                        "several --vary make their product")
    parser.add_argument("--samples", type=positive_int,
                        help="sample N points instead of a grid")
    parser.add_argument("--method", choices=("lhs", "random"),
                        help="sampling method with --samples (default: lhs)")
    parser.add_argument("--seed", type=seed,
                        help="sampling seed with --samples (default: 0)")
    parser.add_argument("--out", required=True, help="result folder")
    parser.add_argument("--workers", type=positive_int, help="parallel workers (default: cores)")
    parser.add_argument("--batch", type=positive_int, default=25,
                        help="runs per batch written to disk (default: 25)")
    parser.add_argument("--resume", action="store_true", help="finish an interrupted sweep")
    parser.add_argument("--backend", choices=("threads", "dask"), default="threads",
                        help="worker threads here, or a dask.distributed cluster (default: "
                        "threads)")
    parser.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                        help="with --backend dask: the scheduler of a running cluster "
                        "(default: a local cluster of --workers processes)")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar (it is drawn only on a terminal anyway)")
    parser.set_defaults(func=_sweep)


def roa_arguments(parser: argparse.ArgumentParser) -> None:
    scenario_options(parser)
    parser.add_argument("--controller", metavar="NAME",
                        help="the controller (default: the scenario's); same as --set "
                        "controller.name=NAME")
    parser.add_argument("--samples", type=positive_int, required=True,
                        help="Latin-hypercube runs in the box of initial errors")
    parser.add_argument("--grid", type=at_least_two, default=21,
                        help="points per axis of each slice (default: 21)")
    parser.add_argument("--box", action="append", metavar="NAME=LO:HI",
                        help="range of an initial error: x_e or y_e [m], theta_e [rad] "
                        "(default: x_e=-3:3, y_e=-3:3, theta_e=-3.1:3.1)")
    parser.add_argument("--seed", type=seed, default=0, help="sampling seed (default: 0)")
    parser.add_argument("--certified", action="store_true",
                        help="also the controller's certified set (its region claim, at the "
                        "claim's settings): the starts inside it, its edge on the slices")
    parser.add_argument("--out", required=True, help="result folder")
    parser.add_argument("--workers", type=positive_int, help="parallel workers (default: cores)")
    parser.add_argument("--resume", action="store_true", help="finish an interrupted study")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar (it is drawn only on a terminal anyway)")
    parser.set_defaults(func=_roa)


def compare_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controllers", default="all", metavar="NAMES",
                        help="comma-separated controller names, or all (default)")
    parser.add_argument("--scenarios", default=None, metavar="NAMES",
                        help="comma-separated shipped scenario names or TOML files, or all "
                        "(default: paper, paper_sampled, encoder_lag, torque_limit, "
                        "model_mismatch, circle, slow_eight, reversing; with --tuned-by: "
                        "none besides its scenario)")
    parser.add_argument("--tuned", action="store_true",
                        help="also run each controller with gains tuned on the paper's "
                        "scenario by the same budget of random candidates (kept in "
                        "OUT/tuned_gains.json)")
    parser.add_argument("--tuned-by", metavar="SCENARIO.toml",
                        help="also tune each controller by this scenario's [requirements], "
                        "[uncertainty] and [tuning] (dcl-sym tune) and run it there at those "
                        "gains; an infeasible tuning's row names the binding requirement "
                        "(tunings kept in OUT/tuned_by, reused for the same problem)")
    parser.add_argument("--tuned-by-set", action="append", metavar="SECTION.KEY=VALUE",
                        help="a setting of the --tuned-by scenario or its tuning, e.g. "
                        "tuning.candidates=8 for a reduced budget (repeatable)")
    parser.add_argument("--tuning-runs", type=positive_int, default=40, metavar="N",
                        help="candidates per controller for --tuned (default: 40)")
    parser.add_argument("--seed", type=seed, default=0, help="tuning seed (default: 0)")
    parser.add_argument("--transient", type=float, default=5.0, metavar="S",
                        help="errors are measured after this time [s] (default: 5)")
    parser.add_argument("--roa", type=int, default=0, metavar="N",
                        help="also each controller's region of attraction under 80 N m: N "
                        "starts in the box (default: 0, none)")
    parser.add_argument("--roa-grid", type=at_least_two, default=11, metavar="n",
                        help="points per axis of each slice of --roa (default: 11)")
    parser.add_argument("--no-figures", action="store_true",
                        help="the table alone (no figures: faster)")
    parser.add_argument("--out", required=True, help="result folder")
    parser.add_argument("--cache", default="build/cache", help="compiled-library cache")
    parser.set_defaults(func=_compare)


def crosscheck_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="folder for crosscheck.json and the figure")
    parser.add_argument("--cache", default="build/cache", help="compiled-library cache")
    parser.set_defaults(func=_crosscheck)
