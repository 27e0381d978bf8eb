"""The C compiler and its flags, in one place: the compiler (``CC``, with any arguments
it carries), the strict compile every generated file passes alone, the firmware's
(strict, and clean of float promotion and conversion), and the host build of a
simulation library."""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
from pathlib import Path

from ..errors import CodegenError, CompileError

__all__ = ["CFLAGS", "FIRMWARE_CFLAGS", "STRICT_CFLAGS", "compiler", "check_strict"]

#: Flags of the strict compile every generated file must pass (alone).
STRICT_CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
#: The strict flags, and the float warnings the f32 firmware step is clean under too.
FIRMWARE_CFLAGS = (*STRICT_CFLAGS, "-Wdouble-promotion", "-Wfloat-conversion")
#: Flags of the library build: the strict ones every generated file passes, optimized.
#: CasADi's helpers (``casadi_sq``, ``casadi_fmin`` ...) are global functions: without
#: ``-fno-semantic-interposition`` a shared library calls each through the PLT, spilling
#: the evaluation's live registers around every call, instead of inlining it.  Neither
#: that nor ``-O3`` changes a floating-point result (no ``-ffast-math``).
CFLAGS = (*STRICT_CFLAGS, "-O3", "-fno-math-errno", "-fno-semantic-interposition", "-fPIC",
          "-shared")


def compiler() -> list[str]:
    """The host C compiler as a command: ``CC`` split as a shell would (``CC="gcc -m32"``
    is gcc with ``-m32``, ``CC="env gcc"`` runs gcc through env), default ``gcc``; the
    program it names must be on PATH."""
    text = os.environ.get("CC", "gcc")
    try:
        command = shlex.split(text)
    except ValueError as err:
        raise CodegenError(f"`CC` cannot be read as a command ({err}): {text!r}; quote it "
                           "as a shell would, or unset CC to use gcc") from None
    if not command:
        raise CodegenError("`CC` is set but empty; name a C compiler (e.g. CC=gcc) or unset "
                           "it to use gcc")
    if shutil.which(command[0]) is None:
        given = f" (from CC={text!r})" if len(command) > 1 else ""
        raise CodegenError(
            f"no C compiler: `{command[0]}`{given} is not on PATH; install gcc (e.g. "
            "`apt-get install gcc`) or set CC")
    return command


def check_strict(folder: str | os.PathLike) -> None:
    """Every C file in ``folder`` passes the strict compile alone (syntax and warnings,
    no object written): each ``.c``, and each ``.h`` as the one line of a file that
    includes it (an empty header is an empty translation unit, an error under
    ``-pedantic``).  Raises :class:`CompileError` with the compiler's message."""
    folder = Path(folder)
    cc = compiler()
    for path in sorted(folder.iterdir()):
        if path.suffix not in (".c", ".h"):
            continue
        command = [*cc, *STRICT_CFLAGS, "-fsyntax-only", f"-I{folder}"]
        if path.suffix == ".c":
            proc = subprocess.run([*command, str(path)], capture_output=True, text=True)
        else:
            proc = subprocess.run([*command, "-x", "c", "-"], capture_output=True, text=True,
                                  input=f'#include "{path.name}"\n')
        if proc.returncode != 0:
            output = (proc.stderr + proc.stdout).strip() or "(it printed nothing)"
            raise CompileError(f"the generated {path.name} fails the strict compile "
                               f"(`{shlex.join(cc)} {' '.join(STRICT_CFLAGS)}`), so it is not "
                               f"written: {output}")
