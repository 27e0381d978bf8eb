"""The ``dcl-sym`` command."""

from __future__ import annotations

import argparse
import errno
import os
import sys
import traceback
from collections.abc import Sequence

from ..errors import DclError
from ..version import __version__
from .design import (
    codegen_arguments,
    design_arguments,
    firmware_arguments,
    margins_arguments,
    verify_arguments,
)
from .identify import excite_arguments, identify_arguments
from .pil import pil_arguments
from .runs import (
    compare_arguments,
    crosscheck_arguments,
    roa_arguments,
    simulate_arguments,
    sweep_arguments,
)
from .tune import tune_arguments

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


#: The sub-commands, in the order of ``dcl-sym --help``: (name, help, their arguments).
_COMMANDS = (
    ("verify", "check every claim of the paper by machine", verify_arguments),
    ("codegen", "generate the C code into a folder", codegen_arguments),
    ("firmware", "cross-compile and measure the firmware step (needs gcc-arm-none-eabi, "
     "qemu-user)", firmware_arguments),
    ("pil", "processor in the loop: the f32 step in a timer interrupt of an emulated "
     "STM32F405, in closed loop (needs gcc-arm-none-eabi, qemu-system-arm)", pil_arguments),
    ("simulate", "simulate a scenario with the compiled code", simulate_arguments),
    ("sweep", "many compiled runs over varied scenario fields", sweep_arguments),
    ("compare", "every controller on every scenario: a table and figures",
     compare_arguments),
    ("margins", "stability margins of a controller's continuous and sampled loops "
     "(eigenvalues, spectral radius, delay margins, lowest stable rates)",
     margins_arguments),
    ("crosscheck", "the model against MuJoCo, open loop and in the paper's closed loop "
     "(needs the extra mujoco)", crosscheck_arguments),
    ("roa", "region of attraction: the share of a box of initial errors that settles, "
     "and two slices of its boundary", roa_arguments),
    ("design", "synthesize the inner-loop gains of paper_robust for a sample rate and a "
     "measurement lag", design_arguments),
    ("tune", "choose a controller's gains by requirements over a set of plants "
     "([uncertainty]) and write the tuned scenario", tune_arguments),
    ("identify", "the robot's parameters with 95 %% intervals from its log (CSV or "
     "rosbag2/MCAP), into a scenario with [uncertainty]", identify_arguments),
    ("excite", "a torque plan that keeps the robot inside an area and makes its "
     "parameters identifiable", excite_arguments),
)


class _Output:
    """Standard output that a broken pipe (``| head``, ``| true``) or a full stream
    (``> /dev/full``) cannot stop: the run goes on and writes its files, the rest of
    what it prints is dropped (a full stream is noted on stderr once)."""

    def __init__(self, stream) -> None:
        self.stream, self.broken = stream, False

    def write(self, text: str) -> int:
        self._guarded(self.stream.write, text)
        return len(text)

    def flush(self) -> None:
        self._guarded(self.stream.flush)

    def _guarded(self, call, *args) -> None:
        if self.broken:
            return
        try:
            call(*args)
        except OSError as err:
            self.broken = True
            if err.errno != errno.EPIPE:
                print(f"notice: the standard output cannot be written ({err.strerror}); "
                      "what the command prints is dropped, the files it writes are not",
                      file=sys.stderr)
            try:  # what is still buffered goes nowhere at exit, instead of failing again
                os.dup2(os.open(os.devnull, os.O_WRONLY), self.stream.fileno())
            except (OSError, ValueError, AttributeError):
                pass

    def __getattr__(self, name: str):
        return getattr(self.stream, name)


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
    stdout, sys.stdout = sys.stdout, _Output(sys.stdout)
    try:
        code = args.func(args)
        sys.stdout.flush()
        return code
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
    finally:
        sys.stdout = stdout
