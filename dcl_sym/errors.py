"""The toolkit's exceptions: one small hierarchy under :class:`DclError`.

Each class carries the exit code ``dcl-sym`` ends with when it reports the error (one
line, no traceback unless ``--debug``): 2 for a mistake in what was asked (a parameter,
a scenario, a variation, an output path), 1 for a run or an environment that failed (no
compiler, a diverging simulation, a full disk, a sweep stopped by a broken library).

The input errors are also :class:`ValueError` (:class:`ParameterTypeError` also a
:class:`TypeError`), the run errors :class:`RuntimeError` and :class:`DiskFullError` an
:class:`OSError` (``errno`` ENOSPC), so code that catches those keeps working.
"""

from __future__ import annotations

import errno

__all__ = [
    "DclError",
    "ParameterError",
    "ParameterTypeError",
    "ScenarioError",
    "SweepError",
    "MarginError",
    "OutputPathError",
    "LogError",
    "CodegenError",
    "CompileError",
    "LibraryError",
    "SimulationError",
    "SweepAborted",
    "DiskFullError",
]


class DclError(Exception):
    """Base of every error the toolkit raises on purpose."""

    #: Exit code of ``dcl-sym`` when it reports this error.
    exit_code = 1


class ParameterError(DclError, ValueError):
    """A value given to the API out of its range, where it is made: a robot parameter, a
    gain, a controller's descriptor, an argument of the firmware binding, an option of
    the verifier."""

    exit_code = 2


class ParameterTypeError(ParameterError, TypeError):
    """A value given to the API that is not of its kind (not a real number, not the
    controller's gains)."""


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


class LogError(DclError, ValueError):
    """A robot's log that cannot be used: a missing or extra column, a value that is not
    finite, a time that does not increase, a count that jumps, a pose that contradicts
    the encoders, too few rows (the message names the row or the column)."""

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


class DiskFullError(DclError, OSError):
    """A file could not be written whole: the file system of its folder (or of the
    temporary folder) is full.  Nothing of it is left; the message names the folder,
    the space needed and the space free.

    Parameters
    ----------
    folder : str
        The folder that is full.
    what : str
        What was being written there (e.g. "`x.npz`").
    need, free : int
        Bytes needed, bytes free [B].
    fix : str
        What to do about it.
    """

    def __init__(self, folder: str, what: str, need: int, free: int,
                 fix: str = "free some space there or write elsewhere") -> None:
        self.folder, self.what, self.need, self.free, self.fix = folder, what, need, free, fix
        self.message = (f"no space left in {folder} for {what}: it needs about "
                        f"{_size(need)}, {_size(free)} are free; {fix}")
        super().__init__(errno.ENOSPC, self.message, folder)

    def __str__(self) -> str:
        return self.message

    def __reduce__(self):  # OSError pickles its (errno, strerror, filename) otherwise
        return type(self), (self.folder, self.what, self.need, self.free, self.fix)


def _size(n: int) -> str:
    """A size in bytes for a person: B, kB, MB or GB (powers of 1000)."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n} B"
