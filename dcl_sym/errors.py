"""The toolkit's exceptions: one small hierarchy under :class:`DclError`.

Each class carries the exit code ``dcl-sym`` ends with when it reports the error (one
line, no traceback unless ``--debug``): 2 for a mistake in what was asked (a scenario,
a variation, an output path), 1 for a run or an environment that failed (no compiler,
a diverging simulation, a sweep stopped by a broken library or a full disk).

The input errors are also :class:`ValueError` and the run errors :class:`RuntimeError`,
so code that catches those keeps working.
"""

from __future__ import annotations

__all__ = [
    "DclError",
    "ScenarioError",
    "SweepError",
    "MarginError",
    "OutputPathError",
    "CodegenError",
    "CompileError",
    "LibraryError",
    "SimulationError",
    "SweepAborted",
]


class DclError(Exception):
    """Base of every error the toolkit raises on purpose."""

    #: Exit code of ``dcl-sym`` when it reports this error.
    exit_code = 1


class ScenarioError(DclError, ValueError):
    """A scenario that cannot be simulated faithfully: an unknown key, a bad value, a
    disturbance step outside the horizon, a controller rate too low for the run."""

    exit_code = 2


class SweepError(DclError, ValueError):
    """A sweep cannot start (bad variation, unknown field, a folder in the way)."""

    exit_code = 2


class MarginError(DclError, ValueError):
    """A margin analysis that cannot be made as asked (an unknown controller or
    reference, a rate, lag or option out of range)."""

    exit_code = 2


class OutputPathError(DclError, ValueError):
    """An output path that cannot be written (checked before the work starts)."""

    exit_code = 2


class CodegenError(DclError, RuntimeError):
    """Code generation or compilation cannot proceed (e.g. no C compiler)."""


class CompileError(CodegenError):
    """The C compiler rejected a generated file; the message carries its output."""


class LibraryError(DclError, RuntimeError):
    """A compiled library that cannot be loaded or called even after a fresh build."""


class SimulationError(DclError, RuntimeError):
    """The run cannot continue (it diverged, or the scenario cannot be simulated)."""


class SweepAborted(DclError, RuntimeError):
    """A sweep stopped by a failure that is not a property of its scenarios (the
    library, the disk, the process); the finished batches are kept for ``--resume``."""
