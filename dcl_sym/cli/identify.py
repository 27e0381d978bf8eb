"""The commands of the robot's log: ``identify`` (its parameters with intervals, into a
scenario) and ``excite`` (a torque plan that makes them identifiable)."""

from __future__ import annotations

import argparse

from .options import scenario_from_args, scenario_options


def _identify(args: argparse.Namespace) -> int:
    from ..fileio import atomic_write_text, check_output_file
    from ..sim.robot_log import read_log, validate
    from ..studies.identify import ESTIMATED, PARAMS, identified_toml, identify

    out = check_output_file(args.out, (".toml",))
    scenario = scenario_from_args(args)
    log = validate(read_log(args.log), scenario,
                   ticks_from_radians=str(args.log).lower().endswith(".mcap"))
    result = identify(log, scenario, estimate=PARAMS if args.lag else ESTIMATED,
                      cache_dir=args.cache)
    print(result.summary())
    atomic_write_text(out, identified_toml(scenario, result))
    print(f"wrote {out}")
    return 0


def _excite(args: argparse.Namespace) -> int:
    import numpy as np

    from ..fileio import atomic_write_text, check_output_file
    from ..studies.identify import excitation_plan, plan_identifiability

    out = check_output_file(args.out, (".csv",))
    scenario = scenario_from_args(args)
    plan = excitation_plan(scenario, duration=args.duration, rate=args.rate, area=args.area)
    result = plan_identifiability(scenario, plan, cache_dir=args.cache)
    print(f"a plan of {plan[-1, 0]:g} s at {args.rate:g} Hz, inside a square of "
          f"{args.area:g} m on the scenario's model; |tau| <= {np.abs(plan[:, 1:]).max():.3g} "
          "N m")
    print(result.summary().rsplit("\n", 1)[0])
    log_out = check_output_file(args.mujoco, (".csv",)) if args.mujoco else None
    lines = ["t,tau_l,tau_r"] + [f"{t!r},{a!r},{b!r}" for t, a, b in plan.tolist()]
    atomic_write_text(out, "\n".join(lines) + "\n")
    print(f"wrote {out}")
    if log_out is not None:
        from ..sim.robot_log import mujoco_log, write_csv

        r_left, r_right = scenario.plant_wheels.radii(scenario.plant_params.r)
        write_csv(log_out, mujoco_log(scenario, plan, r_left=r_left, r_right=r_right))
        print(f"wrote {log_out} (the plan run on MuJoCo's robot of [plant], r_left {r_left:g} "
              f"m, r_right {r_right:g} m)")
    return 0


def identify_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--log", required=True,
                        help="the robot's log: .csv (t, tau_l, tau_r, enc_l, enc_r, x, y, "
                        "theta) or rosbag2 .mcap (docs/guide/identify.md)")
    scenario_options(parser)
    parser.add_argument("--out", required=True, metavar="IDENTIFIED.toml",
                        help="the scenario with [robot] and [plant] set to the estimates "
                        "and an [uncertainty] table")
    parser.add_argument("--lag", action="store_true",
                        help="estimate the actuator lag too (a log whose torques change "
                        "faster than the lag shows it)")
    parser.set_defaults(func=_identify)


def excite_arguments(parser: argparse.ArgumentParser) -> None:
    scenario_options(parser)
    parser.add_argument("--out", required=True, metavar="PLAN.csv",
                        help="the torque plan: t, tau_l, tau_r")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds (default 20)")
    parser.add_argument("--rate", type=float, default=1000.0, help="Hz (default 1000)")
    parser.add_argument("--area", type=float, default=2.0,
                        help="side of the square the robot stays in [m] (default 2)")
    parser.add_argument("--mujoco", metavar="LOG.csv",
                        help="also run the plan on the scenario's [plant] in MuJoCo (a "
                        "stand-in for the robot, each wheel its own radius) and write its "
                        "log (needs the mujoco extra)")
    parser.set_defaults(func=_excite)
