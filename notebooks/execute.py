"""Execute every notebook from a clean kernel (``make notebooks``).

    python notebooks/execute.py [--small] [--out DIR] [NOTEBOOK ...]

Each notebook runs in a fresh Python kernel of this environment, from the repository root;
the executed copy, with its outputs, is written to ``DIR`` (default
``build/notebooks``), atomically.  ``--small`` sets DCL_SYM_SMALL=1: every study runs in a
reduced size, as the tests do.  Exits non-zero if a cell fails, naming the notebook.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from dcl_sym.fileio import atomic_write_text

HERE = Path(__file__).resolve().parent


def execute(path: Path, out: Path, small: bool, timeout: int = 900) -> float:
    """Run one notebook; returns its wall time in seconds."""
    notebook = nbformat.read(path, as_version=4)
    os.environ["DCL_SYM_SMALL"] = "1" if small else "0"
    os.environ["DCL_SYM_WORK"] = str((out / "work").resolve())
    start = time.perf_counter()
    NotebookClient(notebook, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(HERE.parent)}}).execute()
    atomic_write_text(out / path.name, nbformat.writes(notebook))
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", help="default: every notebook here")
    parser.add_argument("--small", action="store_true", help="reduced-size studies")
    parser.add_argument("--out", default=str(HERE.parent / "build" / "notebooks"))
    args = parser.parse_args(argv)
    paths = [Path(p) for p in args.notebooks] or sorted(HERE.glob("[0-9]*.ipynb"))
    out = Path(args.out)
    for path in paths:
        try:
            seconds = execute(path, out, args.small)
        except CellExecutionError as err:
            print(f"{path.name}: a cell failed:\n{err}", file=sys.stderr)
            return 1
        print(f"{path.name}: executed in {seconds:.1f} s -> {out / path.name}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
