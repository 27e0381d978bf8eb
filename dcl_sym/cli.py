"""The ``dcl-sym`` command."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["main"]


def _verify(args: argparse.Namespace) -> int:
    from .report import design_ok, format_row, format_table, timed_run, write_reports
    from .verify import VerifyOptions

    opts = VerifyOptions(samples=args.samples, starts=args.starts, exact=not args.no_exact,
                         seed=args.seed)
    print(format_table([]), flush=True)
    results, elapsed = timed_run(opts, lambda r: print(format_row(r), flush=True))
    paths = write_reports(results, args.out, elapsed)
    counts: dict[str, int] = {}
    for r in results:
        counts[r.status] = counts.get(r.status, 0) + 1
    summary = ", ".join(f"{n} {status}" for status, n in counts.items())
    print(f"\n{len(results)} claims: {summary}  (* = relied on by the toolkit's design)")
    print(f"wrote {', '.join(str(p) for p in paths)}")
    print(f"verified in {elapsed:.1f} s")
    if not design_ok(results):
        failed = [r.claim.id for r in results if r.claim.relied_on and r.status == "falsified"]
        print(f"error: the toolkit's own design fails: {', '.join(failed)}", file=sys.stderr)
        return 1
    print("the toolkit's own design checks out")
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dcl-sym",
        description="Symbolic design, machine verification and code generation for the "
        "double closed-loop motion/force controller of a wheeled mobile robot.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    verify = sub.add_parser("verify", help="check every claim of the paper by machine")
    verify.add_argument("--out", default="build", help="report folder (default: build)")
    verify.add_argument("--samples", type=_positive_int, default=2000,
                        help="random points per check (default: 2000)")
    verify.add_argument("--starts", type=_positive_int, default=8,
                        help="IPOPT starts per sign check (default: 8)")
    verify.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    verify.add_argument("--no-exact", action="store_true", help="skip the exact SymPy proofs")
    verify.set_defaults(func=_verify)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``dcl-sym``; returns the exit code."""
    args = build_parser().parse_args(argv)
    return args.func(args)
