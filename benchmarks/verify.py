"""`make verify` cold and warm: the target is <= 30 s cold on an idle 2-core machine.

Each run is the command ``make verify`` runs (``dcl-sym verify --out DIR``) in a fresh
interpreter: *cold* into an empty folder (no cache: every claim decided, every import
paid), *warm* into a folder a cold run filled (every claim taken from its certificate,
re-checked).  The cold and warm runs are interleaved round by round (rounds.py), and the
machine's load is printed beside each method's min and median, with the cold run's
slowest claims (their wall times in the workers, from the cache's ``times.json``).  Run:
``.venv/bin/python benchmarks/verify.py [--rounds 3] [--out build/bench_verify.json]``
(``--rounds 1`` for a quick figure).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rounds import interleaved  # noqa: E402

from dcl_sym.fileio import atomic_write_text, check_output_file  # noqa: E402

#: The command of ``make verify``, in this interpreter.
COMMAND = [sys.executable, "-m", "dcl_sym", "verify"]
#: The slowest claims shown.
SHOWN = 8
#: Cores other processes may keep busy on an "idle" machine.
IDLE_CORES = 0.2


def _verify(out: Path) -> None:
    """One ``dcl-sym verify --out OUT``; its output is kept only if it fails."""
    done = subprocess.run([*COMMAND, "--out", str(out)], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"dcl-sym verify failed ({done.returncode}):\n{done.stdout}\n"
                         f"{done.stderr}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3,
                        help="cold and warm runs each (default: 3)")
    parser.add_argument("--out", default=None, help="also write the figures (JSON)")
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")
    if args.out:
        check_output_file(args.out, (".json",))
    work = Path(tempfile.mkdtemp(prefix="bench_verify_"))
    cold, warm = work / "cold", work / "warm"
    try:
        print("filling the warm run's cache (one cold run, not timed)", flush=True)
        _verify(warm)

        def run_cold() -> dict:
            shutil.rmtree(cold, ignore_errors=True)
            _verify(cold)
            return json.loads((cold / "cache" / "verify" / "times.json").read_text())

        timings, load = interleaved({"cold": (run_cold, args.rounds),
                                     "warm": (lambda: _verify(warm), args.rounds)})
    finally:
        shutil.rmtree(work, ignore_errors=True)
    figures = {name: timing.summary() for name, timing in timings.items()}
    claims = sorted(timings["cold"].out.items(), key=lambda item: -item[1])
    print(f"load average {load['loadavg_start'][0]:.2f} -> {load['loadavg_end'][0]:.2f} on "
          f"{load['cores']} cores; other processes kept "
          + ("?" if load["other_processes_cores"] is None else
             f"{load['other_processes_cores']:.2f}") + " cores busy")
    for name, summary in figures.items():
        print(f"{name}: min {summary['min_s']:.1f} s, median {summary['median_s']:.1f} s "
              f"over {summary['runs']} run(s)")
    others = load["other_processes_cores"]
    busy = others is None or others > IDLE_CORES
    print(f"target: cold <= 30 s idle on 2 cores: "
          f"{'met' if figures['cold']['min_s'] <= 30 else 'MISSED'} (min)"
          + (" -- not an idle measurement: other processes kept cores busy" if busy else ""))
    print(f"slowest claims of the last cold run ({len(claims)} claims, "
          f"{sum(t for _, t in claims):.1f} s in the workers): "
          + ", ".join(f"{cid} {t:.1f} s" for cid, t in claims[:SHOWN]))
    if args.out:
        atomic_write_text(args.out, json.dumps({"verify": figures, "load": load,
                                                "claims_s": dict(claims)}, indent=1) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
