"""The ``tune`` command: gains by requirements over a plant set, as a tuned scenario."""

from __future__ import annotations

import argparse

from .options import scenario_options


def _tune(args: argparse.Namespace) -> int:
    from ..fileio import check_output_file
    from ..sim.simulator import Simulator
    from ..studies.tune import load_problem, tune_design, write_tuned

    check_output_file(args.out, (".toml",))
    settings = list(args.set or [])
    for name in ("candidates", "iterations"):  # the budget's keys, as --set tuning.KEY
        if getattr(args, name) is not None:
            settings.append(f"tuning.{name}={getattr(args, name)}")
    problem = load_problem(args.config, args.controller, settings)
    result = tune_design(Simulator(args.cache), problem)
    record = result.candidate
    print(f"tuned {problem.scenario.controller} ({record.origin}) in {result.seconds:.0f} s: "
          f"worst-plant cost {result.default_cost:.4g} -> {record.cost:.4g} "
          f"(worst plant: {record.worst_plant})")
    own = result.own_plant
    print(f"  on the scenario's own plant: RMS position error after "
          f"{problem.requirements.transient:g} s {own['rms_position_error'] * 1e3:.4g} mm, "
          f"at the torque limit {100 * own['limit_fraction']:.3g} % of the time, peak "
          f"torque {own['peak_torque']:.4g} N m")
    print(f"  spectral radius {record.margins['spectral_radius']:.6g} <= "
          f"{1 - problem.requirements.epsilon:.6g}; delay margin "
          f"{record.margins['delay_margin'] * 1e3:.4g} ms >= "
          f"{record.margins['delay_margin_required'] * 1e3:.4g} ms")
    print(f"  at {record.margins['vertices']} vertices of the plant set "
          f"({', '.join(record.margins['vertex_keys']) or 'none varied'}): worst spectral "
          f"radius {record.margins['vertex_worst_radius']:.6g}, "
          f"{record.margins['vertex_worst_margin_radius']:.6g} with the velocity lag of the "
          "delay margin")
    print(f"wrote {write_tuned(args.out, result, problem)}")
    return 0


def tune_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controller", required=True,
                        help="a registered controller whose gains are tuned")
    scenario_options(parser)
    parser.add_argument("--out", required=True, help="the tuned scenario (.toml)")
    parser.add_argument("--candidates", type=int, default=None, metavar="N",
                        help="exploration candidates (default: [tuning] candidates, 48)")
    parser.add_argument("--iterations", type=int, default=None, metavar="N",
                        help="IPOPT iterations of the refinement (default: [tuning] "
                             "iterations, 10; 0: none)")
    parser.set_defaults(func=_tune)
