"""The processor-in-the-loop command: ``dcl-sym pil``."""

from __future__ import annotations

import argparse
import sys

from .options import positive_int, scenario_from_args


def _pil(args: argparse.Namespace) -> int:
    from ..controllers import CONTROLLERS
    from ..errors import ParameterError
    from ..fileio import check_output_dir
    from ..studies.pil import (
        PilRequest,
        PilToolchainMissing,
        missing_tools,
        pil_failures,
        run_pil,
        summary,
        write_outputs,
    )

    if args.controller not in CONTROLLERS:
        raise ParameterError(f"`--controller` must be one of {', '.join(CONTROLLERS)}, got "
                             f"{args.controller!r}")
    check_output_dir(args.out)
    scenario = scenario_from_args(args).with_controller(args.controller)
    rate = args.rate or scenario.controller_rate or 1000.0
    request = PilRequest(scenario, args.samples, rate, glitches=tuple(args.glitch or ()))
    message = missing_tools()
    if message:
        raise PilToolchainMissing(message)
    figures = run_pil(request, cache_dir=args.cache)
    print("\n".join(summary(figures)))
    for path in write_outputs(figures, args.out):
        print(f"wrote {path}")
    failed = pil_failures(figures)
    if failed:
        print("error: " + "; ".join(failed), file=sys.stderr)
        return 1
    return 0


def _glitch(text: str) -> tuple[int, str]:
    """An argparse type: ``SAMPLE:KIND`` (e.g. ``50:nan``)."""
    sample, _, kind = text.partition(":")
    if not sample.strip().isdigit() or not kind:
        raise argparse.ArgumentTypeError(f"must be SAMPLE:KIND (e.g. 50:nan), got {text!r}")
    return int(sample), kind.strip()


def pil_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controller", default="paper_robust",
                        help="a registered controller (default: paper_robust)")
    parser.add_argument("--config", help="scenario TOML: gains, robot, reference, initial "
                        "state, disturbance (default: the paper's scenario)")
    parser.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                        help="override a scenario value, e.g. robot.I=0.2")
    parser.add_argument("--samples", type=positive_int, default=1000,
                        help="samples of the run (default: 1000)")
    parser.add_argument("--rate", type=float, metavar="HZ",
                        help="sample rate of the SysTick interrupt [Hz] (default: the "
                        "scenario's simulation.controller_rate, else 1000)")
    parser.add_argument("--glitch", action="append", type=_glitch, metavar="SAMPLE:KIND",
                        help="a fault at a sample for the example's status policy: KIND nan "
                        "(a lost reading), far (x = 1e6 m), config (a bit of the controller's "
                        "config flipped in RAM) or state (one of its state's tag); "
                        "repeatable")
    parser.add_argument("--out", required=True,
                        help="folder of pil.json (the figures) and pil_samples.csv")
    parser.add_argument("--cache", default="build/cache", help="compiled-library cache")
    parser.set_defaults(func=_pil)
