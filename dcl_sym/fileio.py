"""Atomic file output: every file the toolkit writes is whole or absent.  Files are
written to a private temporary folder inside their destination's own folder, checked
(their size on disk, and whatever the caller checks, e.g. that generated C compiles),
then moved in with :func:`os.replace`; a set of files that belong together (a record and
its side file, generated sources) is moved in together, its last file (the record, the
manifest) removed first and moved in last, so where that file is, the rest is its own.
A full disk is a :class:`DiskFullError` naming the folder and the space needed.

A path that is a symbolic link (dangling or not) is written through: the file goes to
the link's target, atomically beside it, and the link stays (:func:`output_target`).

Also the checks of an output path made before the work starts
(:func:`check_output_file`, :func:`check_output_dir`, :func:`check_not_an_input`), so a
run never ends in an unwritable path nor overwrites what it reads; and :func:`locked`,
which lets processes that would make the same output take turns."""

from __future__ import annotations

import errno
import fcntl
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

from .errors import DiskFullError, OutputPathError

__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_write_files", "check_output_file",
           "check_output_dir", "check_not_an_input", "disk_full", "locked", "output_target"]

#: The errors of a file system without room (for the file or for the user's quota).
_FULL = (errno.ENOSPC, errno.EDQUOT)


def disk_full(folder: str | os.PathLike, what: str, need: int,
              fix: str = "free some space there or write elsewhere") -> DiskFullError:
    """The error for ``what`` (needing ``need`` bytes) not fitting in ``folder``."""
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        free = 0
    return DiskFullError(str(folder), what, need, free, fix)


def output_target(path: str | os.PathLike) -> Path:
    """Where a file written to ``path`` lands: ``path`` itself, or, if it is a symbolic
    link (possibly dangling, possibly to another link), the file it points to.

    Parameters
    ----------
    path : str or os.PathLike
        The path given.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = Path(path)
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (creating parent folders)."""
    return atomic_write_files({path: data})[0]


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_files(files: Mapping[str | os.PathLike, bytes],
                       check: Callable[[Path], None] | None = None) -> list[Path]:
    """Write files of one folder together, whole or not at all.

    Each is written to a private temporary folder inside the destination folder and
    synced, its size on disk compared with the data, then ``check(temporary folder)`` is
    called (it raises to refuse the set; the files carry their final names there).  Then
    they are moved in; of a set of two or more, the last file is removed first and
    moved in last, so where it is, the others are those written with it.  On any
    failure no new file is left (those already moved in are removed again); a single
    file keeps its previous version.

    Parameters
    ----------
    files : mapping of path to bytes
        The files, all in one folder (created if missing), and what each holds.
    check : callable or None
        Called with the temporary folder once every file is written there.

    Returns
    -------
    list of pathlib.Path
        The paths written, in the order given.

    Raises
    ------
    DiskFullError
        The folder's file system is full (the message names the space needed).
    OSError
        Any other failure to write; ``filename`` names the file.
    """
    given = [Path(p) for p in files]
    paths = [output_target(p) for p in given]
    folder = paths[0].parent
    if any(p.parent != folder for p in paths):
        raise OutputPathError(f"files written together must share a folder, got "
                              f"{', '.join(map(str, paths))}")
    try:
        _write_together(paths, list(files.values()), check)
    except OSError as err:
        if err.errno in _FULL and not isinstance(err, DiskFullError):
            names = [f"`{p.name}`" for p in paths]
            what = " and ".join(names) if len(names) <= 2 else \
                f"{names[-1]} and {len(names) - 1} other files"
            raise disk_full(folder, what, sum(map(len, files.values()))) from err
        raise
    return given


def _write_together(paths: list[Path], data: list[bytes],
                    check: Callable[[Path], None] | None) -> None:
    """The steps of :func:`atomic_write_files`; the temporary folder is removed after
    them whatever happens (so a full disk's free space is counted without it)."""
    folder = paths[0].parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=folder, prefix=".dcl_sym-"))
    except OSError as err:
        raise _named(err, folder) from err
    try:
        for path, content in zip(paths, data, strict=True):
            _write_synced(tmp / path.name, content, path)
        if check is not None:
            check(tmp)
        _move_in(tmp, paths)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _write_synced(tmp: Path, data: bytes, path: Path) -> None:
    """``data`` into ``tmp``, synced to disk and its size checked."""
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
            size = os.fstat(fh.fileno()).st_size
    except OSError as err:
        raise _named(err, path) from err
    if size != len(data):
        raise OSError(errno.EIO, f"wrote {size} of {len(data)} bytes", str(path))


def _move_in(tmp: Path, paths: list[Path]) -> None:
    """Move the written files into place; of a set, the last one is removed first and
    moved in last (a single file just replaces the previous one, atomically)."""
    done = []
    try:
        if len(paths) > 1:
            paths[-1].unlink(missing_ok=True)
        for path in paths:
            os.replace(tmp / path.name, path)
            done.append(path)
    except OSError as err:
        for path in done:
            path.unlink(missing_ok=True)
        raise _named(err, paths[len(done)]) from err


def _named(err: OSError, path: Path) -> OSError:
    """``err`` naming ``path`` if it names no file."""
    if err.errno is not None and err.filename is None:
        return OSError(err.errno, err.strerror, str(path))
    return err


def _check_creatable(folder: Path, what: str) -> None:
    """``folder`` exists as a writable folder, or can be created: its nearest existing
    ancestor is a folder in which a file can be created (tried, then removed)."""
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise OutputPathError(f"{what}: `{existing}` is a file, not a folder; choose "
                              "another path")
    try:
        fd, probe = tempfile.mkstemp(dir=existing, prefix=".dcl_sym-probe-")
    except OSError as err:
        raise OutputPathError(f"{what}: cannot write in `{existing}` ({err.strerror}); "
                              "choose a writable path") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(path: str | os.PathLike, suffixes: Sequence[str]) -> Path:
    """Check, before the work, that ``path`` can be written as a file ending in one of
    ``suffixes`` (e.g. ``(".npz",)``); raises :class:`OutputPathError` otherwise.  A
    symbolic link is checked at its target (:func:`output_target`)."""
    path = output_target(path)
    if path.is_dir():
        raise OutputPathError(f"`{path}` is a folder; give a file name, e.g. "
                              f"`{path / ('result' + suffixes[0])}`")
    if path.suffix.lower() not in suffixes:
        raise OutputPathError(f"`{path}` must end in {' or '.join(suffixes)}, got "
                              f"{path.suffix or 'no suffix'}")
    if path.exists() and not path.is_file():
        raise OutputPathError(f"`{path}` exists and is not a regular file")
    _check_creatable(path.parent, f"cannot write `{path}`")
    return path


def check_output_dir(path: str | os.PathLike) -> Path:
    """Check, before the work, that ``path`` is or can be made a writable folder;
    raises :class:`OutputPathError` otherwise."""
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise OutputPathError(f"`{path}` is a link to `{os.readlink(path)}`, which does not "
                              "exist; create that folder or give another one")
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"`{path}` is a file; give a folder (it is created if missing)")
    _check_creatable(path, f"cannot write into `{path}`")
    return path


def check_not_an_input(out: str | os.PathLike, inputs: Sequence[str | os.PathLike | None],
                       option: str = "--out") -> None:
    """Refuse, before the work, an output that is one of the run's input files (the same
    file by any path or link), which writing would destroy.

    Parameters
    ----------
    out : str or os.PathLike
        The output path.
    inputs : sequence of path or None
        The files the run reads (None: not given).
    option : str
        How the output was given, for the message.

    Raises
    ------
    OutputPathError
        ``out`` is one of ``inputs``.
    """
    target = Path(os.path.realpath(out))
    for given in inputs:
        if given is not None and Path(os.path.realpath(given)) == target:
            raise OutputPathError(f"`{option} {out}` is the input `{given}`: writing it would "
                                  "replace what the run reads; choose another output file")


@contextmanager
def locked(target: str | os.PathLike) -> Iterator[None]:
    """An exclusive lock on ``target``, held across processes while the block runs (an
    advisory ``flock`` on ``<target>.lock`` beside it, the folder created if missing):
    two processes building or deciding the same thing take turns, and the second finds
    the first's result."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target.with_name(target.name + ".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
