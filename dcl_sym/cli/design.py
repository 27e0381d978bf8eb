"""The commands of the design and its checks: ``verify``, ``codegen``, ``firmware``,
``margins``, ``design``."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .options import levels, positive_int, seed


def _verify(args: argparse.Namespace) -> int:
    from ..fileio import check_output_dir
    from ..verify.engine import VerifyOptions
    from ..verify.report import (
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
                         seed=args.seed, region_levels=args.region_levels,
                         region_evaluations=args.region_evaluations)
    scenario = None
    if args.config:
        from ..sim.scenario_toml import load_scenario

        scenario = load_scenario(args.config)
        print(f"the claims of {scenario.controller} at the gains of {args.config}")
    print(format_table([]), flush=True)
    cache = None if args.no_cache else Path(args.out) / "cache" / "verify"
    if scenario is None:
        results, elapsed = timed_run(opts, lambda r: print(format_row(r), flush=True),
                                     args.jobs, cache)
    else:
        import time

        from ..verify.margins import MarginOptions
        from ..verify.tuned import verify_at_gains

        began = time.perf_counter()
        options = MarginOptions(**_scenario_margins(scenario, scenario.controller_rate,
                                                    scenario.sensors.delay))
        results = verify_at_gains(scenario.descriptor, scenario.gains, options, opts,
                                  args.jobs, lambda r: print(format_row(r), flush=True),
                                  str(args.config))
        elapsed = time.perf_counter() - began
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
    from ..codegen.library import write_generated
    from ..fileio import check_output_dir

    check_output_dir(args.out)
    for path in write_generated(args.out):
        print(f"wrote {path}")
    return 0


def _saturating_limit_error(tau_max: float) -> str | None:
    """Why ``--saturating-limit`` cannot be measured (both precisions step it, so it must
    be a normal float32 > 0: finite, a torque the f32 step can hold), or None."""
    import numpy as np

    f32 = np.finfo(np.float32)
    if math.isfinite(tau_max) and float(f32.tiny) <= tau_max <= float(f32.max):
        return None
    return (f"`--saturating-limit` must be a torque [N m] > 0 that the f32 step can hold "
            f"(from {float(f32.tiny):.4g} to {float(f32.max):.4g}; finite, for the "
            f"measurement to saturate), got {tau_max!r}")


def _firmware_design(args: argparse.Namespace):
    """(controller, p, its firmware sources) of ``dcl-sym firmware``: with ``--config``
    the scenario's controller at its robot and gains, the stable-period table computed
    for them (:func:`dcl_sym.runtime.firmware.verified_layout`: init refuses any other
    p); else ``--controller`` at its defaults."""
    from ..codegen.firmware import controller_layout, firmware_sources
    from ..controllers import CONTROLLERS

    if args.config:
        from ..runtime.firmware import verified_layout
        from ..sim.scenario_toml import load_scenario

        scenario = load_scenario(args.config)
        controller = scenario.descriptor
        layout = verified_layout(controller, scenario.robot, scenario.gains)
        return controller, controller.param_vector(scenario.robot, scenario.gains), \
            firmware_sources(layout)
    controller = CONTROLLERS[args.controller]
    return controller, controller.param_vector(), \
        firmware_sources(controller_layout(controller))


def _firmware(args: argparse.Namespace) -> int:
    from ..codegen.firmware import FIGURES_PATH
    from ..controllers import CONTROLLERS
    from ..fileio import atomic_write_files, check_output_dir, check_output_file
    from ..studies.firmware import (
        ToolchainMissing,
        measure,
        measurement_samples,
        missed_targets,
        record_stable_periods,
        summary,
        write_figures,
    )

    if args.every_controller:
        args.out = args.out or "build/firmware_controllers.json"
        return _firmware_every_controller(args)
    args.out = args.out or "build/firmware.json"
    args.controller = args.controller or "paper"
    wrong = (f"`--controller` must be one of {', '.join(CONTROLLERS)}, got "
             f"{args.controller!r}" if args.controller not in CONTROLLERS else
             "`--record` records the paper's figures (those the firmware README quotes); "
             f"drop it to measure {args.controller}" if args.record
             and (args.controller != "paper" or args.config) else
             _saturating_limit_error(args.saturating_limit))
    if wrong:
        print(f"error: {wrong}", file=sys.stderr)
        return 2
    check_output_file(args.out, (".json",))
    if args.sources:
        check_output_dir(args.sources)
    controller, p, sources = _firmware_design(args)
    if args.sources:
        for path in atomic_write_files({
                Path(args.sources) / f"{src.name}.{kind}": text.encode()
                for src in sources for kind, text in (("c", src.source), ("h", src.header))}):
            print(f"wrote {path}")
    try:
        samples = measurement_samples(cache_dir=args.cache, controller=controller.name)
        figures = measure(samples, p, args.saturating_limit, sources,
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


def _firmware_every_controller(args: argparse.Namespace) -> int:
    """``dcl-sym firmware --every-controller``: every shipped controller's f32 step at its
    defaults, its budgets met or missed."""
    from ..fileio import check_output_file
    from ..studies.firmware import (
        ToolchainMissing,
        budget_table,
        measure_controllers,
        missed_targets,
        write_figures,
    )

    alone = [f"`{option}`" for option, given in (
        ("--controller", args.controller), ("--config", args.config),
        ("--record", args.record), ("--sources", args.sources)) if given]
    wrong = (f"`--every-controller` measures every shipped controller at its defaults: "
             f"drop {', '.join(alone)}" if alone else
             _saturating_limit_error(args.saturating_limit))
    if wrong:
        print(f"error: {wrong}", file=sys.stderr)
        return 2
    check_output_file(args.out, (".json",))
    try:
        measured = measure_controllers(tau_max=args.saturating_limit, cache_dir=args.cache)
    except ToolchainMissing as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {write_figures(measured, args.out)}")
    print("\n".join(budget_table(measured)))
    failed = [f"{name}: {'; '.join(missed)}" for name, figures in measured.items()
              if (missed := missed_targets(figures))]
    if failed:
        print("error: firmware targets missed: " + " | ".join(failed), file=sys.stderr)
        return 1
    print("every controller's firmware step is within its targets")
    return 0


def _eigenvalues(pairs: list[list[float]]) -> str:
    """Eigenvalues [re, im] as text, a conjugate pair once (a +- bj)."""
    return ", ".join(f"{re:.4g}" if im == 0 else f"{re:.4g} +- {im:.4g}j"
                     for re, im in pairs if im >= 0)


def _jitter_words(found: dict, args: argparse.Namespace) -> str:
    """The delay requirement's line after "delay bound of N samples of lag"."""
    margin = "none" if found["margin"] is None else f"{found['margin'] * 1e3:.4g} ms"
    return (f" and +-{found['jitter']:g} jitter: {found['bound'] * 1e3:.4g} ms against the "
            f"delay margin on {args.measurement}, {margin}: "
            f"{'holds' if found['holds'] else 'FALLS SHORT'}")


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
    actuator = (f", a {found['actuator_lag'] * 1e3:g} ms actuator lag (all but the inner "
                "loop)" if found["actuator_lag"] else "")
    return [
        f"{found['controller']} on {found['reference']} ({found['points']} frozen points"
        f"{actuator})",
        f"  inner loop [{', '.join(inner['state'])}]: {kind}; {verdict}",
        f"    eigenvalues [1/s]: {_eigenvalues(inner['eigenvalues'])}; damping "
        f"{inner['damping']:.4g}",
        f"  closed loop, continuous: largest real part {loop['max_real_part']:.4g} 1/s, "
        f"least damping {loop['damping']:.4g}",
        f"  sampled at {args.rate:g} Hz, {lag}: spectral radius "
        f"{sampled['spectral_radius']:.6g}, {'stable' if sampled['stable'] else 'UNSTABLE'}",
        f"  delay margin of the continuous loop: {margins}",
        f"  delay bound of {lag}{_jitter_words(found['delay_requirement'], args)}",
        f"  lowest stable rate with 0, 1, 2 samples of {args.measurement} lag: {rates} Hz",
    ]


def _progress(lead: str):
    """Progress of a long analysis, one line each on stderr (stdout may carry the
    result)."""
    def log(line: str) -> None:
        print(f"{lead} {line}".strip() if lead else line, file=sys.stderr, flush=True)

    return log


def _margin_stages(args: argparse.Namespace) -> tuple[float, float]:
    """(actuator lag [s], jitter) of ``dcl-sym margins``: ``--lag`` and ``--jitter``,
    else the ``--config`` scenario's ``[actuators] lag`` and ``[timing] jitter``, else 0;
    checked (a MarginError) before any work."""
    from ..verify.operating_point import check_jitter

    lag, jitter = 0.0, 0.0
    if args.config:
        from ..sim.scenario_toml import load_scenario

        scenario = load_scenario(args.config)
        lag, jitter = scenario.actuators.lag, scenario.timing.jitter
    lag = lag if args.lag is None else args.lag
    jitter = jitter if args.jitter is None else args.jitter
    check_jitter(jitter)
    return lag, jitter


def _scenario_margins(scenario, rate: float, delay: int) -> dict:
    """MarginOptions' fields of a scenario's design: its robot and gains, its reference,
    and with a sampled controller the nominal run its sampled loop at ``rate`` [Hz] with
    ``delay`` samples of lag and its motors' limit (the run the simulator makes)."""
    fields = {"robot": scenario.robot, "gains": scenario.gains,
              "reference": scenario.reference}
    if scenario.controller_rate > 0 and rate:
        fields.update(nominal_rate=rate, nominal_delay=delay,
                      torque_limit=float(min(scenario.tau_max)))
    return fields


def _margin_problem(args: argparse.Namespace) -> tuple[str, float, int, dict]:
    """(controller, rate [Hz], delay [samples], MarginOptions' fields) of ``dcl-sym
    margins``: from the flags, and with ``--config`` from the scenario where a flag is
    not given: its controller, and for it its gains and robot; its rate, sensor delay
    and reference; the nominal run the sampled loop's at that rate, its motors' limit."""
    controller = args.controller or "paper"
    rate, delay, fields = args.rate, args.delay, {}
    if args.config:
        from ..sim.scenario_toml import load_scenario

        scenario = load_scenario(args.config)
        controller = args.controller or scenario.controller
        rate = scenario.controller_rate if rate is None else rate
        delay = scenario.sensors.delay if delay is None else delay
        fields = _scenario_margins(scenario, rate, delay)
        if controller != scenario.controller:  # another controller: its own defaults
            del fields["robot"], fields["gains"]
        fields["reference"] = args.reference or scenario.reference
    if not rate:
        from ..errors import MarginError

        raise MarginError("`--rate` must be given (a rate [Hz] > 0) unless the --config "
                          f"scenario has a `simulation.controller_rate` > 0, got {rate!r}")
    fields.setdefault("reference", args.reference or "figure_eight")
    return controller, rate, 0 if delay is None else delay, fields


def _margins(args: argparse.Namespace) -> int:
    import json

    from ..controllers import CONTROLLERS
    from ..errors import MarginError
    from ..fileio import atomic_write_text, check_output_file
    from ..studies.design import check_analysis
    from ..verify.margins import MarginOptions, analyze_margins, check_request, jsonable

    name, rate, delay, fields = _margin_problem(args)
    if name not in CONTROLLERS:
        raise MarginError(f"`--controller` must be one of {', '.join(CONTROLLERS)}, got "
                          f"{name!r}")
    check_request(rate, delay, args.measurement)
    lag, jitter = _margin_stages(args)
    options = MarginOptions(max_rate=args.max_rate, actuator_lag=lag, **fields)
    check_analysis(CONTROLLERS[name], rate, delay, args.measurement, options)
    check_output_file(args.out, (".json",))
    found = analyze_margins(CONTROLLERS[name], rate, delay, args.measurement, options,
                            jitter, log=_progress("computing the"))
    shown = argparse.Namespace(**{**vars(args), "rate": rate, "delay": delay})
    if "gains" in fields:
        print(f"at the gains and robot of {args.config}" + (
            f", frozen along its sampled run at {rate:g} Hz" if options.nominal_rate else ""))
    print("\n".join(_margins_table(found, shown)))
    path = atomic_write_text(args.out, json.dumps(jsonable(found), indent=2) + "\n")
    print(f"wrote {path}")
    return 0


def _design(args: argparse.Namespace) -> int:
    from ..fileio import atomic_write_text, check_not_an_input, check_output_file
    from ..sim.scenario_toml import load_scenario, with_overrides
    from ..studies.design import design_summary, design_toml, synthesize
    from ..verify.margins import check_request

    check_request(args.rate, args.delay, "both")
    if args.out:
        check_output_file(args.out, (".toml",))
        check_not_an_input(args.out, [args.config], "--out")
    robot = with_overrides(load_scenario(args.config), args.set or []).robot
    design = synthesize(args.rate, args.delay, robot, log=_progress(""))
    if not args.out:
        print(design_toml(design), end="")
        return 0
    print("\n".join(design_summary(design)))
    print(f"wrote {atomic_write_text(args.out, design_toml(design))}")
    return 0


def verify_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="build", help="report folder (default: build)")
    parser.add_argument("--samples", type=positive_int, default=2000,
                        help="random points per check (default: 2000)")
    parser.add_argument("--starts", type=positive_int, default=8,
                        help="IPOPT starts per sign check (default: 8)")
    parser.add_argument("--seed", type=seed, default=0, help="random seed (default: 0)")
    parser.add_argument("--no-exact", action="store_true", help="skip the exact SymPy proofs")
    parser.add_argument("--jobs", type=positive_int, default=None,
                        help="worker processes (default: the cores, at most 2)")
    parser.add_argument("--no-cache", action="store_true",
                        help="decide every claim afresh (default: an unchanged claim is "
                             "re-checked from OUT/cache/verify)")
    parser.add_argument("--config", metavar="S.toml",
                        help="decide the claims of a (tuned) scenario's controller at its "
                             "gains: its descriptor's claims with them substituted, its "
                             "margin claims at them (default: every claim, defaults)")
    parser.add_argument("--region-levels", type=levels, default=(0.003,), metavar="C,...",
                        help="levels [m^2] at which a region claim's torque side is tried, "
                             "the largest first (default: 0.003; 0.01,0.005,0.003 with "
                             "--region-evaluations 20000 reaches 0.005 in under a minute)")
    parser.add_argument("--region-evaluations", type=positive_int, default=2000,
                        help="affine evaluations of the torque side per level "
                             "(default: 2000)")
    parser.set_defaults(func=_verify)


def codegen_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="generated", help="folder (default: generated)")
    parser.set_defaults(func=_codegen)


def firmware_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default=None,
                        help="figures (default: build/firmware.json; with "
                             "--every-controller build/firmware_controllers.json)")
    parser.add_argument("--record", action="store_true",
                        help="also record them and every controller's stable sample periods "
                             "for the firmware sources and README (then make codegen)")
    parser.add_argument("--controller", default=None,
                        help="a registered controller at its defaults (default: paper)")
    parser.add_argument("--config", metavar="S.toml",
                        help="a (tuned) scenario: its controller at its robot and gains, "
                             "with the stable sample periods computed for them (init "
                             "refuses any other p); overrides --controller")
    parser.add_argument("--sources", metavar="DIR",
                        help="also write the firmware step's C files (f32, f64) there")
    parser.add_argument("--every-controller", action="store_true",
                        help="measure the f32 step of every shipped controller at its "
                             "defaults and print each budget met or missed (exit 1 if one "
                             "is missed); the figures go to --out")
    parser.add_argument("--saturating-limit", type=float, default=10.0,
                        help="tau_max [N m] of the saturating measurement (default: 10)")
    parser.add_argument("--cache", default="build/cache", help="compiled-library cache")
    parser.set_defaults(func=_firmware)


def margins_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controller", default=None,
                        help="a registered controller (default: the --config scenario's, "
                             "else paper)")
    parser.add_argument("--rate", type=float, default=None, metavar="HZ",
                        help="sample rate of the sampled analysis [Hz] (default: the "
                             "--config scenario's controller_rate)")
    parser.add_argument("--delay", type=int, default=None, metavar="N",
                        help="whole samples of measurement lag (default: the --config "
                             "scenario's sensors.delay, else 0)")
    parser.add_argument("--measurement", choices=("nu", "q", "both"), default="nu",
                        help="what the lag delays (default: nu)")
    parser.add_argument("--reference", default=None,
                        help="reference path (default: the --config scenario's, else "
                             "figure_eight)")
    parser.add_argument("--max-rate", type=float, default=1e5, metavar="HZ",
                        help="highest rate of the lowest-stable-rate search (default: 1e5)")
    parser.add_argument("--config", metavar="S.toml",
                        help="a scenario (a tuned one): its controller at its gains and "
                             "robot, its rate, delay, reference, [actuators] lag and "
                             "[timing] jitter, frozen along its sampled run with its "
                             "motors' limit (default: none)")
    parser.add_argument("--lag", type=float, default=None, metavar="S",
                        help="actuator first-order lag [s] (default: the scenario's, or 0)")
    parser.add_argument("--jitter", type=float, default=None, metavar="J",
                        help="timing jitter, a fraction of the period, as a delay bound "
                             "(default: the scenario's, or 0)")
    parser.add_argument("--out", required=True, help="result file (.json)")
    parser.set_defaults(func=_margins)


def design_arguments(parser: argparse.ArgumentParser) -> None:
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
