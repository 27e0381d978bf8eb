"""The ``dcl-sym`` command."""

from __future__ import annotations

import argparse
import errno
import math
import shlex
import sys
import traceback
from collections.abc import Sequence

from .errors import DclError
from .version import __version__

__all__ = ["main", "build_parser"]


_EPILOG = """\
exit codes:
  0    done
  1    the run or the environment failed: a simulation diverged, a claim the toolkit
       relies on fails, no C compiler or a failing one, a full disk, a sweep stopped by
       a failure that is not a result (it says how to --resume)
  2    a mistake in what was asked: a bad argument, scenario, variation or output path
       (checked before any work starts)
  130  interrupted (Ctrl-C); an interrupted sweep prints the command that resumes it

Errors are one line with the fix; --debug adds the traceback.
"""


def _verify(args: argparse.Namespace) -> int:
    from .fileio import check_output_dir
    from .verify.engine import VerifyOptions
    from .verify.report import (
        design_ok,
        design_summary,
        format_row,
        format_table,
        status_summary,
        timed_run,
        write_reports,
    )

    check_output_dir(args.out)
    opts = VerifyOptions(samples=args.samples, starts=args.starts, exact=not args.no_exact,
                         seed=args.seed)
    print(format_table([]), flush=True)
    results, elapsed = timed_run(opts, lambda r: print(format_row(r), flush=True))
    paths = write_reports(results, args.out, elapsed)
    print(f"\n{status_summary(results)}")
    print(f"wrote {paths[0]}, {paths[1]} (the details), {paths[2]}")
    print(f"verified in {elapsed:.1f} s")
    if not design_ok(results):
        print(f"error: {design_summary(results)}", file=sys.stderr)
        return 1
    print(design_summary(results))
    return 0


def _codegen(args: argparse.Namespace) -> int:
    from .codegen.library import write_generated
    from .fileio import check_output_dir

    check_output_dir(args.out)
    for path in write_generated(args.out):
        print(f"wrote {path}")
    return 0


def _firmware(args: argparse.Namespace) -> int:
    from .codegen.firmware import FIGURES_PATH, controller_layout, firmware_sources
    from .controllers import CONTROLLERS
    from .studies.firmware import (
        ToolchainMissing,
        measure,
        measurement_samples,
        missed_targets,
        record_stable_periods,
        summary,
        write_figures,
    )

    wrong = (f"`--controller` must be one of {', '.join(CONTROLLERS)}, got "
             f"{args.controller!r}" if args.controller not in CONTROLLERS else
             "`--record` records the paper's figures (those the firmware README quotes); "
             f"drop it to measure {args.controller}" if args.record
             and args.controller != "paper" else None)
    if wrong:
        print(f"error: {wrong}", file=sys.stderr)
        return 2
    controller = CONTROLLERS[args.controller]
    try:
        samples = measurement_samples(cache_dir=args.cache, controller=controller.name)
        figures = measure(samples, controller.param_vector(), args.saturating_limit,
                          firmware_sources(controller_layout(controller)),
                          controller=controller.name, cache_dir=args.cache)
    except ToolchainMissing as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {write_figures(figures, args.out)}")
    if args.record:
        print(f"wrote {write_figures(figures, FIGURES_PATH)}")
        print(f"wrote {record_stable_periods()} (now run `make codegen`)")
    print("\n".join(summary(figures)))
    failed = missed_targets(figures)
    if failed:
        print("error: firmware targets missed: " + "; ".join(failed), file=sys.stderr)
        return 1
    print("the firmware step is within its targets")
    return 0


def _scenario(args: argparse.Namespace):
    """The scenario of ``--config`` with the ``--set`` overrides (and ``--record-dt``,
    which is ``--set simulation.record_dt=DT``)."""
    from .sim.scenario_toml import load_scenario, with_overrides

    settings = list(args.set or [])
    if getattr(args, "record_dt", None) is not None:
        settings.append(f"simulation.record_dt={args.record_dt!r}")
    return with_overrides(load_scenario(args.config), settings)


def _simulate(args: argparse.Namespace) -> int:
    from .fileio import check_output_dir
    from .sim.figures import draw_figures
    from .sim.metrics import METRIC_UNITS
    from .sim.mujoco_plant import INTEGRATOR
    from .sim.results import check_record_path
    from .sim.simulator import Simulator

    scenario = _scenario(args)
    check_record_path(args.out)
    if args.plots:
        check_output_dir(args.plots)
    result = Simulator(args.cache).run(scenario)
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
        print(f"  observer after the {step['wheel']} step at t = {step['t']:g} s: "
              f"converged in {_metric(step['convergence_time'], '.3g', 's', 'never')}, "
              f"overshoot {step['overshoot']:.3g} %, error 0.5 s later "
              f"{step['error_0_5s']:.3g} N m")
    print(f"wrote {result.save(args.out)}")
    if args.plots:
        for path in draw_figures(result, args.plots):
            print(f"wrote {path}")
    return 0


def _metric(value: float, spec: str, unit: str, missing: str) -> str:
    """A metric with its unit, or ``missing`` for NaN (e.g. the settling time of a run
    that never settles: "never", as compare prints it)."""
    return missing if math.isnan(value) else f"{value:{spec}} {unit}"


def _resume_command(argv: Sequence[str]) -> str:
    return "dcl-sym " + shlex.join([*argv, *([] if "--resume" in argv else ["--resume"])])


def _sweep(args: argparse.Namespace) -> int:
    from .fileio import check_output_dir
    from .studies.sweep import SweepError, connect, parse_variation, run_sweep, sweep_progress

    if args.scheduler is not None and args.backend != "dask":
        raise SweepError(f"--scheduler needs --backend dask, got --backend {args.backend}")
    base = _scenario(args)
    variations = [parse_variation(v) for v in args.vary or []]
    check_output_dir(args.out)
    client = None if args.scheduler is None else connect(args.scheduler)
    try:
        points, rows = run_sweep(
            base, variations, args.out, samples=args.samples, method=args.method,
            seed=args.seed, workers=args.workers, batch_size=args.batch, resume=args.resume,
            backend=args.backend, progress=not args.no_progress, cache_dir=args.cache,
            client=client,
        )
    except KeyboardInterrupt:
        if args.debug:
            traceback.print_exc()
        try:
            kept, total = sweep_progress(args.out)
        except (OSError, ValueError, KeyError):
            print("\ninterrupted before the sweep started; nothing is kept", file=sys.stderr)
            return 130
        print(f"\ninterrupted: {kept} of {total} batches are kept in {args.out}/batches; "
              f"to continue: {_resume_command(args.argv)}", file=sys.stderr)
        return 130
    finally:
        if client is not None:
            client.close()
    failed = sum(r["diverged"] for r in rows)
    print(f"{len(rows)} runs ({failed} diverged); table: {args.out}/results.csv, "
          f"{args.out}/results.npz")
    return 0


def _roa(args: argparse.Namespace) -> int:
    from .fileio import check_output_dir
    from .studies.roa import certified_set, parse_box, run_roa

    if args.controller:
        args.set = [*(args.set or []), f"controller.name={args.controller}"]
    base = _scenario(args)
    box = parse_box(args.box or [])
    check_output_dir(args.out)
    certified = certified_set(base) if args.certified else None
    study = run_roa(base, args.out, args.samples, grid=args.grid, box=box, seed=args.seed,
                    workers=args.workers, resume=args.resume, progress=not args.no_progress,
                    cache_dir=args.cache, certified=certified)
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


def _names(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


def _compare(args: argparse.Namespace) -> int:
    from .fileio import check_output_dir
    from .studies.compare import run_comparison
    from .studies.compare_rows import resolve_controllers, resolve_scenarios
    from .studies.tuning import TuningSpec

    controllers = resolve_controllers(_names(args.controllers))
    scenarios = resolve_scenarios(_names(args.scenarios))
    spec = TuningSpec(runs=args.tuning_runs, seed=args.seed)
    check_output_dir(args.out)

    def row(r: dict) -> None:
        if r["status"] == "diverged":
            what = f"diverged: {r['note']}"
        else:
            what = (f"RMS position error {r['rms_position_error'] * 1e3:.3g} mm, peak torque "
                    f"{r['peak_torque']:.4g} N m")
            if r["covered"] == "no":
                what += " (outside its claims)"
        print(f"  {r['scenario']:<15} {r['controller']:<14} {r['gains']:<8} {what}", flush=True)

    comparison = run_comparison(controllers, scenarios, args.out, tuned=args.tuned, spec=spec,
                                transient=args.transient, cache_dir=args.cache,
                                log=lambda line: print(line, flush=True), on_row=row,
                                roa=args.roa, roa_grid=args.roa_grid)
    diverged = sum(r["status"] == "diverged" for r in comparison.rows)
    for name, study in comparison.regions.items():
        low, high = study.interval
        print(f"  region of attraction, {name:<14} {study.settled} of {study.samples} starts "
              f"settle ({study.fraction:.3f}, 95 % interval {low:.3f}-{high:.3f})")
    print(f"{len(comparison.rows)} runs ({diverged} diverged); wrote "
          + ", ".join(str(p) for p in comparison.paths))
    return 0


def _eigenvalues(pairs: list[list[float]]) -> str:
    """Eigenvalues [re, im] as text, a conjugate pair once (a +- bj)."""
    return ", ".join(f"{re:.4g}" if im == 0 else f"{re:.4g} +- {im:.4g}j"
                     for re, im in pairs if im >= 0)


def _margins_table(found: dict, args: argparse.Namespace) -> list[str]:
    """The lines ``dcl-sym margins`` prints."""
    inner, loop, sampled = found["inner_loop"], found["continuous_loop"], found["sampled"]
    kind = ("autonomous, LTI once linearized" if inner["decoupled"] else
            f"coupled to the outer loop, frozen at t = {inner['t']:.4g} s")
    verdict = ("Hurwitz" if inner["hurwitz"] else "NOT Hurwitz") + \
        (" (exact test)" if inner["exact"] else "")
    samples = "1 sample" if args.delay == 1 else f"{args.delay} samples"
    lag = f"{samples} of {args.measurement} lag" if args.delay else "no lag"
    margins = ", ".join(f"{m} " + ("none" if d["seconds"] is None else
                                   f"{d['seconds'] * 1e3:.4g} ms at {d['omega']:.4g} rad/s")
                        for m, d in found["delay_margin"].items())
    rates = ", ".join(f"none up to {args.max_rate:g}" if f is None else f"{f:.0f}"
                      for f in found["lowest_stable_rate"].values())
    return [
        f"{found['controller']} on {found['reference']} ({found['points']} frozen points)",
        f"  inner loop [{', '.join(inner['state'])}]: {kind}; {verdict}",
        f"    eigenvalues [1/s]: {_eigenvalues(inner['eigenvalues'])}; damping "
        f"{inner['damping']:.4g}",
        f"  closed loop, continuous: largest real part {loop['max_real_part']:.4g} 1/s, "
        f"least damping {loop['damping']:.4g}",
        f"  sampled at {args.rate:g} Hz, {lag}: spectral radius "
        f"{sampled['spectral_radius']:.6g}, {'stable' if sampled['stable'] else 'UNSTABLE'}",
        f"  delay margin of the continuous loop: {margins}",
        f"  lowest stable rate with 0, 1, 2 samples of {args.measurement} lag: {rates} Hz",
    ]


def _margins(args: argparse.Namespace) -> int:
    import json

    from .controllers import CONTROLLERS
    from .errors import MarginError
    from .fileio import atomic_write_text, check_output_file
    from .verify.margins import MarginOptions, analyze_margins, check_request, jsonable

    if args.controller not in CONTROLLERS:
        raise MarginError(f"`--controller` must be one of {', '.join(CONTROLLERS)}, got "
                          f"{args.controller!r}")
    check_request(args.rate, args.delay, args.measurement)
    options = MarginOptions(reference=args.reference, max_rate=args.max_rate)
    check_output_file(args.out, (".json",))
    found = analyze_margins(CONTROLLERS[args.controller], args.rate, args.delay,
                            args.measurement, options)
    print("\n".join(_margins_table(found, args)))
    path = atomic_write_text(args.out, json.dumps(jsonable(found), indent=2) + "\n")
    print(f"wrote {path}")
    return 0



#: How to make each sub-command's work smaller when the memory ran out anyway.
_MEMORY_FIXES = {
    "simulate": "make the run smaller (a shorter simulation.T, a larger record_dt, a lower "
                "controller_rate)",
    "sweep": "make the sweep smaller (fewer runs, fewer --workers, runs of a shorter "
             "simulation.T)",
    "verify": "give fewer --samples",
    "compare": "compare fewer --scenarios or --controllers, or give fewer --tuning-runs",
}
_MEMORY_FIX = "close other programs, or run it on a machine with more memory"


def _design(args: argparse.Namespace) -> int:
    from .fileio import atomic_write_text, check_output_file
    from .sim.scenario_toml import load_scenario, with_overrides
    from .studies.design import design_summary, design_toml, synthesize
    from .verify.margins import check_request

    check_request(args.rate, args.delay, "both")
    if args.out:
        check_output_file(args.out, (".toml",))
    robot = with_overrides(load_scenario(args.config), args.set or []).robot
    design = synthesize(args.rate, args.delay, robot)
    if not args.out:
        print(design_toml(design), end="")
        return 0
    print("\n".join(design_summary(design)))
    print(f"wrote {atomic_write_text(args.out, design_toml(design))}")
    return 0


#: Fixes for the environment's errors, by errno.
_OS_FIXES = {
    errno.ENOSPC: "free some disk space or write elsewhere",
    errno.EDQUOT: "free some of your disk quota or write elsewhere",
    errno.EACCES: "check the permissions, or write elsewhere",
    errno.EPERM: "check the permissions, or write elsewhere",
    errno.EROFS: "the file system is read-only: write elsewhere",
}


def _os_message(err: OSError) -> str:
    where = f": {err.filename}" if err.filename else ""
    fix = _OS_FIXES.get(err.errno)
    return f"{err.strerror or err}{where}" + (f"; {fix}" if fix else "")


def _fail(args: argparse.Namespace, message: str, code: int) -> int:
    if args.debug:
        traceback.print_exc()
    print(f"error: {message}", file=sys.stderr)
    return code


def _at_least(least: int):
    """An argparse type: a whole number >= ``least`` (``1e6`` is one too)."""

    def integer(text: str) -> int:
        try:
            value = float(text) if "e" in text.lower() else int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
        if not math.isfinite(value) or value != int(value):
            raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}")
        if value < least:
            raise argparse.ArgumentTypeError(f"must be >= {least}, got {int(value)}")
        return int(value)

    return integer


_positive_int = _at_least(1)
_seed = _at_least(0)


def _at_least_two(text: str) -> int:
    value = int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be >= 2, got {value}")
    return value


def _scenario_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="scenario TOML (default: the paper's scenario)")
    parser.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                        help="override a scenario value, e.g. robot.d=0 or gains.mu=500")
    parser.add_argument("--cache", default="build/cache", help="compiled-library cache")


def _verify_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="build", help="report folder (default: build)")
    parser.add_argument("--samples", type=_positive_int, default=2000,
                        help="random points per check (default: 2000)")
    parser.add_argument("--starts", type=_positive_int, default=8,
                        help="IPOPT starts per sign check (default: 8)")
    parser.add_argument("--seed", type=_seed, default=0, help="random seed (default: 0)")
    parser.add_argument("--no-exact", action="store_true", help="skip the exact SymPy proofs")
    parser.set_defaults(func=_verify)


def _codegen_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="generated", help="folder (default: generated)")
    parser.set_defaults(func=_codegen)


def _firmware_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="build/firmware.json",
                        help="figures (default: build/firmware.json)")
    parser.add_argument("--record", action="store_true",
                        help="also record them and every controller's stable sample periods "
                             "for the firmware sources and README (then make codegen)")
    parser.add_argument("--controller", default="paper",
                        help="a registered controller (default: paper)")
    parser.add_argument("--saturating-limit", type=float, default=10.0,
                        help="tau_max [N m] of the saturating measurement (default: 10)")
    parser.add_argument("--cache", default="build/cache", help="compiled-library cache")
    parser.set_defaults(func=_firmware)


def _simulate_arguments(parser: argparse.ArgumentParser) -> None:
    _scenario_options(parser)
    parser.add_argument("--out", required=True,
                        help="result file: .npz, or .csv (with PATH.metrics.json beside it)")
    parser.add_argument("--record-dt", type=float, metavar="DT",
                        help="record spacing [s] (default: the scenario's "
                        "simulation.record_dt, 0.001; 0 records every step)")
    parser.add_argument("--plots", help="folder for the figures (Figs 3-6 and the torques)")
    parser.set_defaults(func=_simulate)


def _sweep_arguments(parser: argparse.ArgumentParser) -> None:
    _scenario_options(parser)
    parser.add_argument("--vary", action="append", metavar="FIELD=SPEC", required=True,
                        help="lo:hi:n (n values), v1,v2,... (a list), or lo:hi with --samples; "
                        "several --vary make their product")
    parser.add_argument("--samples", type=_positive_int,
                        help="sample N points instead of a grid")
    parser.add_argument("--method", choices=("lhs", "random"), default="lhs",
                        help="sampling method with --samples (default: lhs)")
    parser.add_argument("--seed", type=_seed, default=0, help="sampling seed (default: 0)")
    parser.add_argument("--out", required=True, help="result folder")
    parser.add_argument("--workers", type=_positive_int, help="parallel workers (default: cores)")
    parser.add_argument("--batch", type=_positive_int, default=25,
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


def _roa_arguments(parser: argparse.ArgumentParser) -> None:
    _scenario_options(parser)
    parser.add_argument("--controller", metavar="NAME",
                        help="the controller (default: the scenario's); same as --set "
                        "controller.name=NAME")
    parser.add_argument("--samples", type=_positive_int, required=True,
                        help="Latin-hypercube runs in the box of initial errors")
    parser.add_argument("--grid", type=_at_least_two, default=21,
                        help="points per axis of each slice (default: 21)")
    parser.add_argument("--box", action="append", metavar="NAME=LO:HI",
                        help="range of an initial error: x_e or y_e [m], theta_e [rad] "
                        "(default: x_e=-3:3, y_e=-3:3, theta_e=-3.1:3.1)")
    parser.add_argument("--seed", type=int, default=0, help="sampling seed (default: 0)")
    parser.add_argument("--certified", action="store_true",
                        help="also the controller's certified set (its region claim, at the "
                        "claim's settings): the starts inside it, its edge on the slices")
    parser.add_argument("--out", required=True, help="result folder")
    parser.add_argument("--workers", type=_positive_int, help="parallel workers (default: cores)")
    parser.add_argument("--resume", action="store_true", help="finish an interrupted study")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar (it is drawn only on a terminal anyway)")
    parser.set_defaults(func=_roa)


def _compare_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controllers", default="all", metavar="NAMES",
                        help="comma-separated controller names, or all (default)")
    parser.add_argument("--scenarios", default="all", metavar="NAMES",
                        help="comma-separated shipped scenario names or TOML files, or all "
                        "(default: paper, paper_sampled, encoder_lag, torque_limit, "
                        "model_mismatch, circle, slow_eight, reversing)")
    parser.add_argument("--tuned", action="store_true",
                        help="also run each controller with gains tuned on the paper's "
                        "scenario by the same budget (kept in OUT/tuned_gains.json)")
    parser.add_argument("--tuning-runs", type=_positive_int, default=40, metavar="N",
                        help="candidates per controller for --tuned (default: 40)")
    parser.add_argument("--seed", type=_seed, default=0, help="tuning seed (default: 0)")
    parser.add_argument("--transient", type=float, default=5.0, metavar="S",
                        help="errors are measured after this time [s] (default: 5)")
    parser.add_argument("--roa", type=int, default=0, metavar="N",
                        help="also each controller's region of attraction under 80 N m: N "
                        "starts in the box (default: 0, none)")
    parser.add_argument("--roa-grid", type=_at_least_two, default=11, metavar="n",
                        help="points per axis of each slice of --roa (default: 11)")
    parser.add_argument("--out", required=True, help="result folder")
    parser.add_argument("--cache", default="build/cache", help="compiled-library cache")
    parser.set_defaults(func=_compare)


def _margins_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controller", default="paper",
                        help="a registered controller (default: paper)")
    parser.add_argument("--rate", type=float, required=True, metavar="HZ",
                        help="sample rate of the sampled analysis [Hz]")
    parser.add_argument("--delay", type=int, default=0, metavar="N",
                        help="whole samples of measurement lag (default: 0)")
    parser.add_argument("--measurement", choices=("nu", "q", "both"), default="nu",
                        help="what the lag delays (default: nu)")
    parser.add_argument("--reference", default="figure_eight",
                        help="reference path (default: figure_eight)")
    parser.add_argument("--max-rate", type=float, default=1e5, metavar="HZ",
                        help="highest rate of the lowest-stable-rate search (default: 1e5)")
    parser.add_argument("--out", required=True, help="result file (.json)")
    parser.set_defaults(func=_margins)


def _crosscheck(args: argparse.Namespace) -> int:
    from .fileio import check_output_dir
    from .sim.physics import require_mujoco
    from .sim.simulator import Simulator
    from .studies.engine_check import crosscheck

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


def _crosscheck_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="folder for crosscheck.json and the figure")
    parser.add_argument("--cache", default="build/cache", help="compiled-library cache")
    parser.set_defaults(func=_crosscheck)


def _design_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rate", type=float, required=True, metavar="HZ",
                        help="sample rate of the controller step [Hz]")
    parser.add_argument("--delay", type=int, default=0, metavar="N",
                        help="whole samples of measurement lag (default: 0)")
    parser.add_argument("--config", help="scenario TOML whose [robot] is designed for "
                        "(default: the paper's)")
    parser.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                        help="override a scenario value, e.g. robot.I=0.2")
    parser.add_argument("--out", help="write the gains as [gains.paper_robust] to this "
                        ".toml (default: print them)")
    parser.set_defaults(func=_design)


#: The sub-commands, in the order of ``dcl-sym --help``: (name, help, their arguments).
_COMMANDS = (
    ("verify", "check every claim of the paper by machine", _verify_arguments),
    ("codegen", "generate the C code into a folder", _codegen_arguments),
    ("firmware", "cross-compile and measure the firmware step (needs gcc-arm-none-eabi, "
     "qemu-user)", _firmware_arguments),
    ("simulate", "simulate a scenario with the compiled code", _simulate_arguments),
    ("sweep", "many compiled runs over varied scenario fields", _sweep_arguments),
    ("compare", "every controller on every scenario: a table and figures",
     _compare_arguments),
    ("margins", "stability margins of a controller's continuous and sampled loops "
     "(eigenvalues, spectral radius, delay margins, lowest stable rates)",
     _margins_arguments),
    ("crosscheck", "the model against MuJoCo, open loop and in the paper's closed loop "
     "(needs the extra mujoco)", _crosscheck_arguments),
    ("roa", "region of attraction: the share of a box of initial errors that settles, "
     "and two slices of its boundary", _roa_arguments),
    ("design", "synthesize the inner-loop gains of paper_robust for a sample rate and a "
     "measurement lag", _design_arguments),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dcl-sym",
        description="Symbolic design, machine verification and code generation for the\n"
        "double closed-loop motion/force controller of a wheeled mobile robot.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, text, arguments in _COMMANDS:
        arguments(sub.add_parser(name, parents=[common], help=text, description=text,
                                 epilog=_EPILOG,
                                 formatter_class=argparse.RawDescriptionHelpFormatter))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``dcl-sym``; returns the exit code (see ``dcl-sym --help``).

    The toolkit's errors and the environment's (a full disk, a permission, memory) are
    reported in one line with the fix, never as a traceback unless ``--debug``.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    try:
        return args.func(args)
    except KeyboardInterrupt:
        if args.debug:
            traceback.print_exc()
        print("\ninterrupted", file=sys.stderr)
        return 130
    except DclError as err:
        return _fail(args, str(err), err.exit_code)
    except MemoryError:
        return _fail(args, f"out of memory; {_MEMORY_FIXES.get(args.command, _MEMORY_FIX)}", 1)
    except OSError as err:
        return _fail(args, _os_message(err), 1)
