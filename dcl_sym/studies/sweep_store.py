"""A sweep's folder: ``sweep.json`` (what the sweep is), ``batches/`` (each finished
batch with what proves it belongs: the indices of its runs and a hash of each run's
scenario) and the table (``results.csv`` and ``results.npz``, written together).

A batch is kept for ``--resume`` only if its file is whole and holds exactly the runs
the sweep would compute for it now; any other batch file (corrupt, from another batch
or another sweep) is named on stderr and its runs are done again.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import sys
from pathlib import Path

import numpy as np

from ..errors import SweepError
from ..fileio import atomic_write_files, atomic_write_text
from ..sim.scenario import Scenario

__all__ = ["METRIC_COLUMNS", "batch_path", "batch_runs", "claim_folder", "kept_batch",
           "load_table", "scenario_hash", "sweep_progress", "sweep_spec", "write_batch",
           "write_table"]

#: The metric columns of the sweep table, after the varied inputs.
METRIC_COLUMNS = (
    "settling_time", "rms_position_error", "peak_position_error", "rms_heading_error",
    "peak_heading_error", "peak_torque", "chattering", "control_effort",
    "observer_convergence_time", "observer_overshoot", "observer_error_0_5s", "steps",
    "diverged",
)
_ROW_KEYS = {*METRIC_COLUMNS, "reason"}


def scenario_hash(scenario: Scenario) -> str:
    """SHA-256 of a scenario's every value (its TOML layout), as a batch records it."""
    return hashlib.sha256(json.dumps(scenario.as_toml_dict(), sort_keys=True).encode()
                          ).hexdigest()


def sweep_spec(base: Scenario, variations, samples, method, seed, batch_size,
               n_runs) -> dict:
    """What ``sweep.json`` records of a sweep, with the hash that identifies it."""
    spec = {
        "base": base.as_toml_dict(),
        "variations": [{"field": v.field, "values": v.values, "low": v.low, "high": v.high}
                       for v in variations],
        "samples": samples, "method": method, "seed": seed, "batch_size": batch_size,
        "runs": n_runs,
    }
    spec["hash"] = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()
    return spec


def claim_folder(out: Path, spec: dict, resume: bool) -> None:
    """Check that ``out`` holds no sweep (then write ``spec`` there) or, to ``resume``,
    this very sweep."""
    spec_path = out / "sweep.json"
    if spec_path.exists():
        try:
            old = json.loads(spec_path.read_text())
            old_hash = old["hash"]
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise SweepError(f"{spec_path} is corrupt ({err}): the sweep in {out} cannot be "
                             "resumed; remove the folder to start again") from None
        if not resume:
            raise SweepError(f"{out} already holds a sweep; pass --resume to finish it, or "
                             "choose another folder")
        if old_hash != spec["hash"]:
            raise SweepError(f"{out} holds a different sweep (other variations, base or "
                             "batch size): --resume needs the same sweep")
    elif resume:
        raise SweepError(f"nothing to resume in {out}: no sweep.json")
    else:
        atomic_write_text(spec_path, json.dumps(spec, indent=2) + "\n")


def batch_runs(n_runs: int, batch_size: int) -> list[list[int]]:
    """The run indices of each batch."""
    return [list(range(k, min(k + batch_size, n_runs))) for k in range(0, n_runs, batch_size)]


def batch_path(out: Path, k: int) -> Path:
    return out / "batches" / f"batch_{k:05d}.json"


def write_batch(out: Path, k: int, runs: list[int], hashes: list[str],
                rows: list[dict]) -> None:
    """Batch ``k`` on disk: its runs' indices, their scenarios' hashes and their rows."""
    atomic_write_text(batch_path(out, k),
                      json.dumps({"runs": runs, "scenarios": hashes, "rows": rows}))


def kept_batch(out: Path, k: int, runs: list[int], hashes: list[str] | None = None,
               notice: bool = False) -> list[dict] | None:
    """The rows of batch ``k`` on disk if its file is whole and holds the runs ``runs``
    (and, when given, scenarios of the ``hashes``); else None, and with ``notice`` a
    line on stderr names the file and what is wrong with it: its runs are done again."""
    path = batch_path(out, k)
    if not path.exists():
        return None
    try:
        batch = json.loads(path.read_text())
        rows = batch["rows"]
        if not (isinstance(rows, list) and len(rows) == len(runs)
                and all(isinstance(r, dict) and set(r) == _ROW_KEYS for r in rows)):
            raise ValueError(f"not {len(runs)} result rows")
        if batch["runs"] != runs:
            raise LookupError(f"it holds runs {_span(batch['runs'])}, batch {k} is runs "
                              f"{_span(runs)}")
        if hashes is not None and batch["scenarios"] != hashes:
            differ = [i for i, a, b in zip(runs, batch["scenarios"], hashes, strict=False)
                      if a != b]
            raise LookupError(f"the scenario of run {differ[0] if differ else runs[0]} "
                              "is not the one it was run with")
    except (OSError, ValueError, KeyError, TypeError) as err:
        if notice:
            print(f"notice: {path} is corrupt ({err}); its runs are done again",
                  file=sys.stderr, flush=True)
        return None
    except LookupError as err:
        if notice:
            print(f"notice: {path} holds other runs than batch {k} ({err}); its runs are "
                  "done again", file=sys.stderr, flush=True)
        return None
    return rows


def _span(runs) -> str:
    if isinstance(runs, list) and runs and all(isinstance(r, int) for r in runs):
        return f"{runs[0]}-{runs[-1]}" if len(runs) > 1 else str(runs[0])
    return repr(runs)


def sweep_progress(out: str | Path) -> tuple[int, int]:
    """(batches kept on disk, batches in all) of the sweep in the folder ``out``: whole
    batch files of the right runs (a resume also checks their scenarios)."""
    out = Path(out)
    spec = json.loads((out / "sweep.json").read_text())
    batches = batch_runs(spec["runs"], spec["batch_size"])
    kept = sum(kept_batch(out, k, runs) is not None for k, runs in enumerate(batches))
    return kept, len(batches)


def write_table(out: Path, points: list[dict], rows: list[dict]) -> None:
    """``results.csv`` and ``results.npz``, together (both or neither)."""
    fields = list(points[0]) if points else []
    columns = ["run", *fields, *METRIC_COLUMNS, "reason"]
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(columns)
    for k, (point, row) in enumerate(zip(points, rows, strict=True)):
        writer.writerow([k, *(point[f] if isinstance(point[f], str) else repr(point[f])
                              for f in fields),
                         *(repr(row[c]) if isinstance(row[c], float) else row[c]
                           for c in METRIC_COLUMNS), row["reason"]])
    arrays = {"run": np.arange(len(rows))}
    arrays.update({f: np.array([p[f] for p in points],
                               dtype=str if isinstance(points[0][f], str) else float)
                   for f in fields})
    arrays.update({c: np.array([r[c] for r in rows], dtype=float) for c in METRIC_COLUMNS})
    arrays["reason"] = np.array([r["reason"] for r in rows], dtype=str)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_files({out / "results.csv": text.getvalue().encode(),
                        out / "results.npz": buffer.getvalue()})


def load_table(out: str | Path) -> dict[str, np.ndarray]:
    """The sweep table of a folder, as columns.

    Parameters
    ----------
    out : str or pathlib.Path
        The folder of a finished sweep (read from its ``results.npz``).

    Returns
    -------
    dict of str to numpy.ndarray
        Each column, shape (n_runs,): ``run``, the varied fields, the metric columns
        (:data:`METRIC_COLUMNS`, float, NaN for a failed run) and ``reason`` (str).

    Examples
    --------
    >>> import tempfile
    >>> from dcl_sym import load_table, paper_scenario, parse_variation, run_sweep, with_overrides
    >>> base = with_overrides(paper_scenario(), ["simulation.T=1", "disturbance.left.steps=[]",
    ...                                          "disturbance.right.steps=[]"])
    >>> out = tempfile.mkdtemp()
    >>> _ = run_sweep(base, [parse_variation("gains.k1=1,2")], out, workers=1, progress=False)
    >>> table = load_table(out)
    >>> table["gains.k1"].tolist(), table["peak_torque"].shape
    ([1.0, 2.0], (2,))
    """
    with np.load(Path(out) / "results.npz") as data:
        return {k: data[k] for k in data.files}
