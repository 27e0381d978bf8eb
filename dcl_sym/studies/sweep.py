"""Gain sweeps: many closed-loop runs of one compiled library, in batches over all cores.

A sweep varies scenario fields (``gains.k4``, ``robot.d``, ``plant.m``,
``initial.theta_e``, ``disturbance.left.step``, ...) over a grid (``1:8:10`` = 10 values
from 1 to 8, or a list ``100,500,2000``; several variations make their product) or over
``samples`` random or Latin-hypercube points (each variation a range ``1:8`` or a list of
choices).  Every scenario is built, and so validated, before the first run.

Runs go in batches to worker threads (the compiled code releases the GIL) or, with
``backend="dask"``, to a ``dask.distributed`` cluster whose workers load the same
content-hashed library.  Each finished batch is written to ``DIR/batches/`` at once, so
an interrupted sweep loses nothing and ``resume=True`` runs only the missing batches
(and any batch file found corrupt, named on stderr).
The table (``DIR/results.csv`` and ``DIR/results.npz``) has one row per run: the varied
inputs, every metric of the run, ``diverged`` and the ``reason`` of a failed run.

Only a run that diverges (:class:`~dcl_sym.errors.SimulationError`, a property of its
scenario) is a failed row.  A failure of the library, the disk or the process stops the
sweep with :class:`~dcl_sym.errors.SweepAborted`; its batch is not written, so
``resume=True`` runs it again.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SimulationError, SweepAborted, SweepError
from ..fileio import atomic_write_bytes, atomic_write_text
from ..sim.memory import check_memory
from ..sim.scenario import Scenario
from ..sim.scenario_toml import with_overrides
from ..sim.simulator import Simulator

__all__ = ["METRIC_COLUMNS", "Variation", "parse_variation", "plan", "run_sweep",
           "SweepAborted", "SweepError", "load_table", "sweep_progress"]

#: The metric columns of the sweep table, after the varied inputs.
METRIC_COLUMNS = (
    "settling_time", "rms_position_error", "peak_position_error", "rms_heading_error",
    "peak_heading_error", "peak_torque", "chattering", "observer_convergence_time",
    "observer_overshoot", "observer_error_0_5s", "steps", "diverged",
)

@dataclass(frozen=True)
class Variation:
    """One varied field: explicit ``values``, or a ``low``-``high`` range to sample; a
    grid ``lo:hi:n`` has both (its n values and the range they span).

    Parameters
    ----------
    field : str
        The scenario field, as ``section.key`` (e.g. ``"gains.k4"``, ``"robot.d"``).
    values : tuple of float or str, or None
        The values to run (numbers in the field's SI unit, or names for a non-numeric
        field such as ``controller.name``); None for a range to sample.
    low, high : float or None
        The range to sample, ``low <= high``, in the field's SI unit; None for a plain
        list of values.
    """

    field: str
    values: tuple[float | str, ...] | None = None
    low: float | None = None
    high: float | None = None

    def __post_init__(self) -> None:
        if self.values is None and (self.low is None or self.high is None):
            raise SweepError(f"`{self.field}`: give values or a range")
        if self.values is not None and len(self.values) == 0:
            raise SweepError(f"`{self.field}`: no values")
        if self.low is not None and self.high is not None and not self.low <= self.high:
            raise SweepError(
                f"`{self.field}`: range must have low <= high, got {self.low}:{self.high}"
            )


def _number(field: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise SweepError(f"`{field}`: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise SweepError(f"`{field}`: values must be finite, got {text!r}")
    return value


def _choices(field: str, items: list[str]) -> tuple:
    """The values of a list: numbers, or words for a non-numeric field
    (``controller.name=paper,kanayama_ct``, ``reference.name=...``,
    ``simulation.method=...``), never a mix."""
    words = [item for item in items if not _is_number(item)]
    if not words:
        return tuple(_number(field, item) for item in items)
    if len(words) != len(items):
        raise SweepError(f"`{field}`: a list is all numbers or all words, got "
                         f"{','.join(items)!r}")
    for word in words:
        if not word.replace("_", "").replace("-", "").isalnum():
            raise SweepError(f"`{field}`: {word!r} is neither a number nor a name")
    return tuple(words)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_variation(text: str) -> Variation:
    """``FIELD=lo:hi:n`` (n values, lo to hi), ``FIELD=lo:hi`` (a range to sample) or
    ``FIELD=v1,v2,...`` (a list: numbers, or names for a non-numeric field such as
    ``controller.name``).

    Parameters
    ----------
    text : str
        The variation, as given to ``dcl-sym sweep --vary``.

    Returns
    -------
    Variation
        The field with its values (a list or a grid) or its range.

    Raises
    ------
    SweepError
        A malformed variation.
    """
    if "=" not in text:
        raise SweepError(f"a variation must be FIELD=SPEC, got {text!r}")
    field, spec = (part.strip() for part in text.split("=", 1))
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) == 2:
            return Variation(field, low=_number(field, parts[0]), high=_number(field, parts[1]))
        if len(parts) == 3:
            low, high = _number(field, parts[0]), _number(field, parts[1])
            try:
                n = int(parts[2])
            except ValueError:
                raise SweepError(f"`{field}`: the count in lo:hi:n must be an integer, "
                                 f"got {parts[2]!r}") from None
            if n < 1:
                raise SweepError(f"`{field}`: the count in lo:hi:n must be >= 1, got {n}")
            return Variation(field, tuple(np.linspace(low, high, n).tolist()), low, high)
        raise SweepError(f"`{field}`: a range is lo:hi or lo:hi:n, got {spec!r}")
    return Variation(field, _choices(field, [item.strip() for item in spec.split(",")]))


def plan(base: Scenario, variations: Sequence[Variation], samples: int | None = None,
         method: str = "lhs", seed: int = 0) -> tuple[list[dict], list[Scenario]]:
    """The inputs of every run and its scenario, all validated before any run."""
    if not variations:
        raise SweepError("nothing to vary: give at least one variation")
    fields = [v.field for v in variations]
    if len(set(fields)) != len(fields):
        raise SweepError(f"a field is varied twice: {fields}")
    if samples is None:
        for v in variations:
            if v.values is None:
                raise SweepError(f"`{v.field}`: a range lo:hi needs --samples (or give "
                                 "lo:hi:n for a grid)")
        points = [dict(zip(fields, combo, strict=True))
                  for combo in itertools.product(*(v.values for v in variations))]
    else:
        if samples < 1:
            raise SweepError(f"`samples` must be >= 1, got {samples}")
        if method not in ("lhs", "random"):
            raise SweepError(f"`method` must be 'lhs' or 'random', got {method!r}")
        for v in variations:
            if v.values is not None and v.low is not None:
                raise SweepError(
                    f"`{v.field}`: a grid lo:hi:n cannot be sampled (--samples): give a range "
                    f"lo:hi to sample from, or a list v1,v2,... of choices, got "
                    f"{v.low:g}:{v.high:g}:{len(v.values)}"
                )
        rng = np.random.default_rng(seed)
        columns = {}
        for v in variations:
            if v.values is not None and v.low is None:
                picks = rng.integers(len(v.values), size=samples)
                columns[v.field] = [v.values[i] for i in picks]
                continue
            if method == "lhs":
                u = (rng.permutation(samples) + rng.random(samples)) / samples
            else:
                u = rng.random(samples)
            columns[v.field] = (v.low + (v.high - v.low) * u).tolist()
        points = [{f: columns[f][k] for f in fields} for k in range(samples)]
    scenarios = []
    for k, point in enumerate(points):
        try:
            scenario = with_overrides(base, [f"{f}={v!r}" for f, v in point.items()])
            check_memory(scenario, record=False)
            scenarios.append(scenario)
        except (ValueError, TypeError) as err:
            raise SweepError(f"run {k} ({point}): {err}") from None
    return points, scenarios


def _row(result_metrics: dict, steps: int) -> dict:
    observer = result_metrics["observer"]

    def worst(key):
        values = [s[key] for s in observer]
        return float(np.max(values)) if values else math.nan

    return {
        **{k: result_metrics[k] for k in METRIC_COLUMNS[:7]},
        "observer_convergence_time": worst("convergence_time"),
        "observer_overshoot": worst("overshoot"),
        "observer_error_0_5s": worst("error_0_5s"),
        "steps": steps, "diverged": 0, "reason": "",
    }


def _failed(reason: str) -> dict:
    return {**{k: math.nan for k in METRIC_COLUMNS}, "steps": 0, "diverged": 1,
            "reason": reason}


def run_batch(scenarios: Sequence[Scenario], simulator: Simulator) -> list[dict]:
    """Run each scenario; a run that diverges (:class:`SimulationError`, a property of
    its scenario) becomes a row with its reason.  Any other failure (the library, the
    disk, the process) is raised: it says nothing about the scenario."""
    rows = []
    for scenario in scenarios:
        try:
            result = simulator.run(scenario, record=False)
        except SimulationError as err:
            rows.append(_failed(str(err)))
            continue
        rows.append(_row(result.metrics, result.steps))
    return rows


def _dask_batch(scenarios: Sequence[Scenario], cache_dir: str) -> list[dict]:
    return run_batch(scenarios, Simulator(cache_dir))


def _batch_path(out: Path, k: int) -> Path:
    return out / "batches" / f"batch_{k:05d}.json"


_ROW_KEYS = {*METRIC_COLUMNS, "reason"}


def _kept_batch(out: Path, k: int, size: int, notice: bool = False) -> list[dict] | None:
    """The rows of batch ``k`` on disk, or None if it is missing or corrupt (then, with
    ``notice``, a line on stderr names the file: it is run again)."""
    path = _batch_path(out, k)
    if not path.exists():
        return None
    try:
        rows = json.loads(path.read_text())
        if not (isinstance(rows, list) and len(rows) == size
                and all(isinstance(r, dict) and set(r) == _ROW_KEYS for r in rows)):
            raise ValueError(f"not a list of {size} result rows")
    except (OSError, ValueError) as err:
        if notice:
            print(f"notice: {path} is corrupt ({err}); its runs are done again",
                  file=sys.stderr, flush=True)
        return None
    return rows


def _batches(n_runs: int, batch_size: int) -> list[list[int]]:
    return [list(range(k, min(k + batch_size, n_runs))) for k in range(0, n_runs, batch_size)]


def sweep_progress(out: str | Path) -> tuple[int, int]:
    """(batches kept on disk, batches in all) of the sweep in the folder ``out``."""
    out = Path(out)
    spec = json.loads((out / "sweep.json").read_text())
    batches = _batches(spec["runs"], spec["batch_size"])
    kept = sum(_kept_batch(out, k, len(b)) is not None for k, b in enumerate(batches))
    return kept, len(batches)


def _aborted(out: Path, k: int, err: Exception) -> SweepAborted:
    kept, total = sweep_progress(out)
    return SweepAborted(
        f"the sweep stopped at batch {k}: {type(err).__name__}: {err}; this is not a "
        f"result of the runs, so nothing of that batch is kept; {kept} of {total} batches "
        f"are kept in {out / 'batches'}: fix the cause and run the same command with "
        "--resume to do the rest"
    )


class _Progress:
    def __init__(self, total: int, enabled: bool, done: int = 0) -> None:
        self.total, self.done = total, done
        self.enabled = enabled and sys.stderr.isatty()  # no \r lines in a redirected log
        self.start, self.start_done = time.perf_counter(), done

    def update(self, n: int) -> None:
        self.done += n
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        rate = (self.done - self.start_done) / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        bar = "#" * int(30 * self.done / self.total)
        sys.stderr.write(f"\r[{bar:<30}] {self.done}/{self.total} runs  {rate:.1f} runs/s  "
                         f"{left:.0f} s left ")
        if self.done == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _spec(base: Scenario, variations, samples, method, seed, batch_size, n_runs) -> dict:
    spec = {
        "base": base.as_toml_dict(),
        "variations": [{"field": v.field, "values": v.values, "low": v.low, "high": v.high}
                       for v in variations],
        "samples": samples, "method": method, "seed": seed, "batch_size": batch_size,
        "runs": n_runs,
    }
    spec["hash"] = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()
    return spec


def run_sweep(base: Scenario, variations: Sequence[Variation], out: str | Path,
              samples: int | None = None, method: str = "lhs", seed: int = 0,
              workers: int | None = None, batch_size: int = 25, resume: bool = False,
              backend: str = "threads", progress: bool = True,
              cache_dir: str | Path = "build/cache", dask_client=None,
              on_batch: Callable[[int], None] | None = None,
              ) -> tuple[list[dict], list[dict]]:
    """Run a sweep into the folder ``out``; returns (inputs, rows) of every run.

    Parameters
    ----------
    base : Scenario
        The scenario every run starts from.
    variations : sequence of Variation
        The varied fields: their product (a grid), or ``samples`` points.
    out : str or pathlib.Path
        The sweep's folder: ``sweep.json``, ``batches/``, ``results.csv`` and
        ``results.npz``.
    samples : int or None
        Number of sampled runs; None: the grid of every variation's values.
    method : {"lhs", "random"}
        How ``samples`` points are drawn: Latin hypercube or uniformly at random.
    seed : int
        Seed of the sampled points.
    workers : int or None
        Number of parallel workers; None: the number of cores.
    batch_size : int
        Runs per batch (the unit written to disk and resumed), >= 1.
    resume : bool
        Finish the sweep already in ``out``, running only its missing batches.
    backend : {"threads", "dask"}
        Worker threads in this process, or a ``dask.distributed`` cluster.
    progress : bool
        Show a progress bar on stderr (only when it is a terminal).
    cache_dir : str or pathlib.Path
        Folder of the compiled, content-hashed libraries.
    dask_client : distributed.Client or None
        An existing client for ``backend="dask"``; None: a ``LocalCluster`` with
        ``workers`` workers.
    on_batch : callable or None
        Called with each batch number once that batch is on disk.

    Returns
    -------
    inputs : list of dict
        The varied fields' values of each run (field -> value, in the field's unit).
    rows : list of dict
        Each run's metrics (:data:`METRIC_COLUMNS`, units of
        :data:`dcl_sym.metrics.METRIC_UNITS`) with ``diverged`` and ``reason``.

    Raises
    ------
    SweepError
        An invalid sweep, or a folder that holds another (or no) sweep to resume.
    SweepAborted
        A failure that is not a result of a run (library, disk, process).
    """
    workers = _checked_options(batch_size, backend, workers)
    points, scenarios = plan(base, variations, samples, method, seed)
    out = Path(out)
    _claim_folder(out, _spec(base, variations, samples, method, seed, batch_size,
                             len(points)), resume)
    batches = _batches(len(points), batch_size)
    todo = {k: [scenarios[i] for i in batch] for k, batch in enumerate(batches)
            if _kept_batch(out, k, len(batch), notice=True) is None}
    if todo:
        done = len(points) - sum(len(batch) for batch in todo.values())
        finish = _batch_writer(out, _Progress(len(points), progress, done), on_batch)
        if backend == "threads":
            _run_threads(todo, workers, cache_dir, finish, out)
        else:
            _run_dask(todo, workers, cache_dir, dask_client, finish, out)
    rows = _kept_rows(out, batches)
    _write_table(out, points, rows)
    return points, rows


def _checked_options(batch_size: int, backend: str, workers: int | None) -> int:
    """Refuse a bad batch size, backend or worker count; the workers (default: cores)."""
    if batch_size < 1:
        raise SweepError(f"`batch_size` must be >= 1, got {batch_size}")
    if backend not in ("threads", "dask"):
        raise SweepError(f"`backend` must be 'threads' or 'dask', got {backend!r}")
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise SweepError(f"`workers` must be >= 1, got {workers}")
    return workers


def _claim_folder(out: Path, spec: dict, resume: bool) -> None:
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


def _batch_writer(out: Path, bar: _Progress, on_batch: Callable[[int], None] | None
                  ) -> Callable[[int, list[dict]], None]:
    """What is done with the rows of a finished batch: written to disk, counted on the
    progress bar, reported to ``on_batch``."""

    def finish(k: int, rows: list[dict]) -> None:
        atomic_write_text(_batch_path(out, k), json.dumps(rows))
        bar.update(len(rows))
        if on_batch:
            on_batch(k)

    return finish


def _collect(futures: dict, completed: Callable, finish: Callable, out: Path) -> None:
    """Write each batch as it finishes; stop at the first failure."""
    for future in completed(futures):
        k = futures[future]
        try:
            finish(k, future.result())
        except Exception as err:  # noqa: BLE001 - not a result: the sweep stops
            raise _aborted(out, k, err) from err


def _run_threads(todo: dict[int, list[Scenario]], workers: int, cache_dir: str | Path,
                 finish: Callable, out: Path) -> None:
    """Run the batches ``todo`` on ``workers`` threads, each with its own simulator."""
    simulator = Simulator(cache_dir)
    free = [simulator] + [simulator.clone() for _ in range(workers - 1)]

    def work(k: int) -> list[dict]:
        sim = free.pop()
        try:
            return run_batch(todo[k], sim)
        finally:
            free.append(sim)

    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(work, k): k for k in todo}
        try:
            _collect(futures, as_completed, finish, out)
        except BaseException:  # Ctrl-C or a failure: start no further batch
            for future in futures:
                future.cancel()
            raise


def _run_dask(todo: dict[int, list[Scenario]], workers: int, cache_dir: str | Path,
              dask_client, finish: Callable, out: Path) -> None:
    """Run the batches ``todo`` on ``dask_client``'s cluster, or on a local one of
    ``workers`` processes (closed at the end)."""
    client = dask_client or _local_client(workers)
    futures = {}
    try:
        futures = {client.submit(_dask_batch, batch, str(Path(cache_dir).resolve()),
                                 pure=False): k
                   for k, batch in todo.items()}
        from distributed import as_completed as dask_completed

        _collect(futures, dask_completed, finish, out)
    finally:
        client.cancel(list(futures))
        if dask_client is None:
            client.close()
            client.cluster.close()


def _kept_rows(out: Path, batches: list[list[int]]) -> list[dict]:
    """Every run's row, from the batches on disk (each must be there by now)."""
    rows = []
    for k, batch in enumerate(batches):
        kept = _kept_batch(out, k, len(batch))
        if kept is None:
            raise SweepAborted(f"{_batch_path(out, k)} is missing or corrupt after the run; "
                               "run the same command with --resume to redo it")
        rows += kept
    return rows


def _local_client(workers: int):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise SweepError("the dask backend needs dask.distributed: pip install "
                         "'dcl_sym[dask]'") from None
    return Client(LocalCluster(n_workers=workers, threads_per_worker=1, processes=True))


def _write_table(out: Path, points: list[dict], rows: list[dict]) -> None:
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
    atomic_write_text(out / "results.csv", text.getvalue())
    arrays = {"run": np.arange(len(rows))}
    arrays.update({f: np.array([p[f] for p in points],
                               dtype=str if isinstance(points[0][f], str) else float)
                   for f in fields})
    arrays.update({c: np.array([r[c] for r in rows], dtype=float) for c in METRIC_COLUMNS})
    arrays["reason"] = np.array([r["reason"] for r in rows], dtype=str)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(out / "results.npz", buffer.getvalue())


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
    """
    with np.load(Path(out) / "results.npz") as data:
        return {k: data[k] for k in data.files}
