"""Compiling generated libraries for the host, the cache of the builds, and loading back.

A build is one shared library made of one or more generated libraries and, for the
simulation, the package's hand-written C (the stepping loop of ``csrc/``).  It is cached
under a name derived from the SHA-256 of every source and the flags, so a stale library
is never loaded for new expressions, and with the SHA-256 of the built file recorded
beside it, so a damaged one is rebuilt rather than loaded.  Builds go to a private
temporary folder and are moved into place with :func:`os.replace` under a lock.
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import os
import shlex
import subprocess
import sys
import tempfile
import threading
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from string import Template

import casadi as ca

from ..controllers.layout import layout_defines
from ..errors import CodegenError, CompileError, DiskFullError, LibraryError
from ..fileio import disk_full, locked
from .flags import CFLAGS, compiler
from .library import GeneratedLibrary, find

__all__ = [
    "LAYOUT_HEADER",
    "METRICS_SOURCES",
    "SIMULATION_SOURCES",
    "layout_header",
    "CodegenError",
    "CompileError",
    "LibraryError",
    "check_library",
    "compile_library",
    "compile_sources",
    "install_library",
    "library_bytes",
    "load",
    "load_library",
]

#: Hand-written C of the package (``dcl_sym/codegen/csrc/``) compiled into the simulation
#: library beside the generated code: the stepping loops (DOPRI5/RK4, the exponential
#: one), the actuator stage, the sampled loop, the metrics.
#: The header of the closed-loop layouts, printed from them (:func:`layout_header`).
LAYOUT_HEADER = "dcl_layout.h"
SIMULATION_SOURCES = ("dcl_integrate.h", "dcl_integrate.c", "dcl_expint.c", "dcl_fields.h",
                      "dcl_actuators.h", "dcl_actuators.c", LAYOUT_HEADER, "dcl_sampled.c",
                      "dcl_metrics.c")
#: The package's C of the metrics alone (:mod:`dcl_sym.sim.metrics`).
METRICS_SOURCES = ("dcl_integrate.h", "dcl_metrics.c")


def _package_source(name: str) -> str:
    if name == LAYOUT_HEADER:
        return layout_header()
    return resources.files("dcl_sym.codegen").joinpath(f"csrc/{name}").read_text()


def layout_header() -> str:
    """``dcl_layout.h``: the closed-loop vectors' widths and positions the compiled loops'
    C uses, as ``#define`` lines from :func:`dcl_sym.controllers.layout.layout_defines`,
    printed into its template ``csrc/dcl_layout.h.in``."""
    template = resources.files("dcl_sym.codegen").joinpath(f"csrc/{LAYOUT_HEADER}.in")
    defines = "\n".join(f"#define {name} {value}" for name, value in layout_defines().items())
    return Template(template.read_text()).substitute(defines=defines)


def compile_library(libraries: GeneratedLibrary | Sequence[GeneratedLibrary],
                    cache_dir: str | Path = "build/cache", *,
                    extra_sources: Sequence[str] = ()) -> Path:
    """Compile one generated library, or several into one shared library named after the
    first (with the package's hand-written C files ``extra_sources`` of
    ``dcl_sym/codegen/csrc/``), named by the hash of every source and the flags.

    A cached library of that name is reused once it passes :func:`check_library`; one
    that fails (truncated, emptied, overwritten, unloadable) is rebuilt, with a one-line
    notice on stderr.  Builds go to a private temporary folder and are moved into place
    with :func:`os.replace` under a lock, so concurrent processes never see half a file.
    """
    if isinstance(libraries, GeneratedLibrary):
        libraries = (libraries,)
    sources = [(f"{lib.name}{ext}", text) for lib in libraries
               for ext, text in ((".c", lib.source), (".h", lib.header))]
    sources += [(name, _package_source(name)) for name in extra_sources]
    return _cached_build(libraries[0].name, sources, cache_dir)


def compile_sources(name: str, sources: Sequence[str],
                    cache_dir: str | Path = "build/cache") -> Path:
    """The package's hand-written C files ``sources`` of ``dcl_sym/codegen/csrc/`` alone
    as a shared library ``name`` (cached and checked as :func:`compile_library`'s)."""
    return _cached_build(name, [(s, _package_source(s)) for s in sources], cache_dir)


def _cached_build(name: str, sources: Sequence[tuple[str, str]], cache_dir: str | Path) -> Path:
    """The shared library built from ``sources`` ((file name, text) pairs; every ``.c``
    is compiled, the rest are headers beside them), cached under ``cache_dir`` by the
    hash of every file, the compiler and the flags."""
    cc = compiler()
    digest = hashlib.sha256(" ".join((*cc, *CFLAGS)).encode())
    for file_name, text in sources:
        digest.update(b"\0" + file_name.encode() + b"\0" + text.encode())
    target = Path(cache_dir) / f"{name}-{digest.hexdigest()[:16]}.so"
    if check_library(target) is None:
        return target
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with locked(target):
            problem = check_library(target)  # another process may have built it meanwhile
            if problem is None:
                return target
            if target.exists():
                print(f"notice: the cached library {target} {problem}; rebuilding it",
                      file=sys.stderr, flush=True)
            _build(cc, sources, target)
    except DiskFullError:
        raise
    except OSError as err:
        if err.errno in (errno.ENOSPC, errno.EDQUOT):
            raise disk_full(target.parent, f"building `{target.name}`", _build_size(sources),
                            "free some space there or choose another --cache") from err
        raise CodegenError(
            f"cannot build {target.name} in {target.parent}: {err.strerror or err}; "
            "choose a writable cache folder (--cache DIR) with free space"
        ) from err
    problem = check_library(target)
    if problem is not None:
        raise LibraryError(f"the library {target}, freshly built with `{shlex.join(cc)}`, "
                           f"{problem}; check that CC builds shared libraries this Python can "
                           "load, or unset CC to use gcc")
    return target


def _hash_path(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def check_library(library: str | Path) -> str | None:
    """None if ``library`` is a complete build that loads: its size and SHA-256 match
    the ones recorded beside it (``NAME.so.sha256``); else what is wrong, in words."""
    library = Path(library)
    if not library.is_file():
        return "is missing"
    try:
        recorded_hash, recorded_size = _hash_path(library).read_text().split()
        recorded = int(recorded_size)
    except (OSError, ValueError):
        return "has no valid recorded hash (NAME.so.sha256)"
    data = library.read_bytes()
    if len(data) != recorded:
        return f"is truncated or changed ({len(data)} bytes, {recorded} recorded)"
    if hashlib.sha256(data).hexdigest() != recorded_hash:
        return "is corrupt (its SHA-256 differs from the recorded one)"
    try:
        _load_copy(library, data, recorded_hash)
    except OSError as err:
        return f"does not load ({err})"
    return None


#: The libraries loaded in this process, by (path, SHA-256): each from a private copy.
_LOADED: dict[tuple[str, str], ctypes.CDLL] = {}
_LOADING = threading.Lock()


def load_library(library: str | Path) -> ctypes.CDLL:
    """The compiled library at ``library``, loaded from a private copy of its bytes:
    a cached file damaged in place while this process runs it (truncated, overwritten)
    would otherwise be a bus error, not a message.  The bytes are checked against the
    hash recorded beside the file (``NAME.so.sha256``), when there is one, before they
    are loaded; the copy is unlinked once loaded, so nothing can reach it, and it is
    made once per process and content.

    Parameters
    ----------
    library : str or pathlib.Path
        A library built by :func:`compile_library` or :func:`compile_sources`.

    Returns
    -------
    ctypes.CDLL

    Raises
    ------
    LibraryError
        Its bytes are not the recorded ones (it changed since it was built).
    OSError
        It cannot be read or does not load.
    """
    library = Path(library)
    data = library.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    try:
        recorded = _hash_path(library).read_text().split()[0]
    except (OSError, IndexError):
        recorded = digest  # not one of the cache's: loaded as it is
    if digest != recorded:
        raise LibraryError(f"the library {library} changed since it was built (its SHA-256 "
                           "differs from the recorded one): run the command again, it is "
                           "rebuilt")
    return _load_copy(library, data, digest)


def _load_copy(library: Path, data: bytes, digest: str) -> ctypes.CDLL:
    """``data`` (the bytes of ``library``) loaded from a private, unlinked copy in the
    library's folder (or, if that is not writable, the temporary folder)."""
    key = (str(library.resolve()), digest)
    with _LOADING:
        if key not in _LOADED:
            try:
                fd, copy = tempfile.mkstemp(dir=library.parent, prefix=".dcl_sym-loaded-",
                                            suffix=".so")
            except OSError:
                fd, copy = tempfile.mkstemp(prefix=".dcl_sym-loaded-", suffix=".so")
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                _LOADED[key] = ctypes.CDLL(copy)
            finally:
                os.unlink(copy)
        return _LOADED[key]


def library_bytes(library: str | Path) -> tuple[str, bytes, str]:
    """(file name, bytes, SHA-256) of a built library that passes :func:`check_library`,
    to send to a machine that does not have it (:func:`install_library`)."""
    library = Path(library)
    problem = check_library(library)
    if problem is not None:
        raise LibraryError(f"the library {library} {problem}; it cannot be sent")
    data = library.read_bytes()
    return library.name, data, hashlib.sha256(data).hexdigest()


def install_library(name: str, data: bytes, sha256: str, cache_dir: str | Path) -> Path:
    """Put the library ``name`` received as ``data`` into ``cache_dir``, where
    :func:`compile_library` finds it, after checking the bytes against ``sha256``;
    a cached copy that passes :func:`check_library` is kept as it is.

    Raises :class:`LibraryError` for bytes whose hash is not ``sha256`` (nothing is
    written) or a name that is not a library file name.  A library that does not load
    on this machine (another platform) is installed all the same: :func:`check_library`
    refuses it, and :func:`compile_library` rebuilds it here from the sources.
    """
    if Path(name).name != name or not name.endswith(".so"):
        raise LibraryError(f"`name` must be the file name of a library (NAME.so), got "
                           f"{name!r}")
    got = hashlib.sha256(data).hexdigest()
    if got != sha256:
        raise LibraryError(f"the received {name} is corrupt: its SHA-256 is {got}, the "
                           f"sender's {sha256}; it was not installed")
    target = Path(cache_dir) / name
    target.parent.mkdir(parents=True, exist_ok=True)
    with locked(target):
        if check_library(target) is not None:
            with tempfile.TemporaryDirectory(dir=target.parent,
                                             prefix=f".{target.stem}-") as tmp:
                Path(tmp, name).write_bytes(data)
                _move_in(Path(tmp, name), target)
    return target


def _build_size(sources: Sequence[tuple[str, str]]) -> int:
    """Bytes a build needs in its folder: the sources, and the library and the
    compiler's intermediate files, together at most as large again (measured: the
    simulation libraries are about 0.6 of their sources)."""
    return 2 * sum(len(text.encode()) for _, text in sources)


def _build(cc: list[str], sources: Sequence[tuple[str, str]], target: Path) -> None:
    """Compile into a private folder (the compiler's own temporary files too), record
    the hash, move both into place."""
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=f".{target.stem}-") as tmp:
        for file_name, text in sources:
            Path(tmp, file_name).write_text(text)
        c_files = [str(Path(tmp, f)) for f, _ in sources if f.endswith(".c")]
        out = Path(tmp, target.name)
        cmd = [*cc, *CFLAGS, *c_files, "-o", str(out), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True,
                              env={**os.environ, "TMPDIR": tmp})
        if proc.returncode != 0 or not out.is_file():
            output = (proc.stderr + proc.stdout).strip() or "(it printed nothing)"
            if os.strerror(errno.ENOSPC) in output:
                raise disk_full(target.parent, f"building `{target.name}`",
                                _build_size(sources),
                                "free some space there or choose another --cache")
            raise CompileError(
                f"compiling {', '.join(Path(f).name for f in c_files)} with "
                f"`{shlex.join(cc)}` failed (exit {proc.returncode}): {output}\nfix: check "
                "that CC names a working C compiler, or unset CC to use gcc"
            )
        _move_in(out, target)


def _move_in(built: Path, target: Path) -> None:
    """Record the hash of ``built`` beside it, then move both onto ``target`` (the
    library first: until its hash follows, :func:`check_library` refuses it)."""
    data = built.read_bytes()
    recorded = built.with_name(built.name + ".hash")
    recorded.write_text(f"{hashlib.sha256(data).hexdigest()} {len(data)}\n")
    os.replace(built, target)
    os.replace(recorded, _hash_path(target))


def load(name: str, cache_dir: str | Path = "build/cache") -> ca.Function:
    """A generated function, its library compiled (or taken from the cache) and loaded
    back with :func:`casadi.external`."""
    return ca.external(name, str(compile_library(find(name), cache_dir)))
