"""Arguments shared by the commands: whole numbers with a floor, the scenario options and
the scenario they give, lists of names."""

from __future__ import annotations

import argparse
import math


def scenario_from_args(args: argparse.Namespace):
    """The scenario of ``--config`` with the ``--set`` overrides (and ``--record-dt``,
    which is ``--set simulation.record_dt=DT``)."""
    from ..sim.scenario_toml import load_scenario, with_overrides

    settings = list(args.set or [])
    if getattr(args, "record_dt", None) is not None:
        settings.append(f"simulation.record_dt={args.record_dt!r}")
    return with_overrides(load_scenario(args.config), settings)


def at_least(least: int):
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


positive_int = at_least(1)


seed = at_least(0)


def at_least_two(text: str) -> int:
    value = int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be >= 2, got {value}")
    return value


def scenario_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="scenario TOML (default: the paper's scenario)")
    parser.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                        help="override a scenario value, e.g. robot.d=0 or gains.mu=500")
    parser.add_argument("--cache", default="build/cache", help="compiled-library cache")


def levels(text: str) -> tuple[float, ...]:
    """An argparse type: a comma-separated list of finite numbers > 0."""
    try:
        values = tuple(float(item) for item in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be numbers > 0 separated by commas, got "
                                         f"{text!r}") from None
    if not all(math.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"must be numbers > 0 separated by commas, got "
                                         f"{text!r}")
    return values


def names(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]
