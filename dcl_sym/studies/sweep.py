"""Gain sweeps: many closed-loop runs of one compiled library, in batches over all cores.

A sweep varies scenario fields (``gains.k4``, ``robot.d``, ``plant.m``,
``initial.theta_e``, ``disturbance.left.step``, ...) over a grid (``1:8:10`` = 10 values
from 1 to 8, or a list ``100,500,2000``; several variations make their product) or over
``samples`` random or Latin-hypercube points (each variation a range ``1:8`` or a list of
choices).  Every scenario is built, and so validated, before the first run.

Runs go in batches to worker threads (the compiled code releases the GIL) or, with
``backend="dask"``, to a ``dask.distributed`` cluster: a local one, or one that already
runs (``client=``, :func:`connect`).  Its workers are sent the compiled library (its
bytes and SHA-256, checked before it is loaded) or build it from their own sources; the
batches of a worker that dies are run again by dask elsewhere.

Each finished batch is written to ``DIR/batches/`` at once, with the indices of its
runs and a hash of each run's scenario, so an interrupted sweep loses nothing and
``resume=True`` runs only the batches missing, and any batch file that is corrupt or
holds other runs (named on stderr; :mod:`dcl_sym.studies.sweep_store`).
The table (``DIR/results.csv`` and ``DIR/results.npz``) has one row per run: the varied
inputs, every metric of the run (:data:`METRIC_COLUMNS`), ``diverged`` and the
``reason`` of a failed run.  A sweep whose runs would not fit in memory is refused
before any is planned.

Only a run that diverges (:class:`~dcl_sym.errors.SimulationError`, a property of its
scenario) is a failed row.  A failure of the library, the disk or the process stops the
sweep with :class:`~dcl_sym.errors.SweepAborted`; its batch is not written, so
``resume=True`` runs it again.
"""

from __future__ import annotations

import itertools
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..codegen.build import install_library, library_bytes
from ..errors import (
    LibraryError,
    ParameterTypeError,
    SimulationError,
    SweepAborted,
    SweepError,
)
from ..machine import check_fits
from ..sim.memory import check_memory
from ..sim.scenario import Scenario
from ..sim.scenario_toml import with_overrides
from ..sim.simulator import Simulator
from .sweep_store import (
    METRIC_COLUMNS,
    batch_path,
    batch_runs,
    claim_folder,
    kept_batch,
    load_table,
    scenario_hash,
    sweep_progress,
    sweep_spec,
    write_batch,
    write_table,
)

__all__ = ["METRIC_COLUMNS", "Variation", "check_runs_fit", "connect", "failure_reason",
           "latin_hypercube", "parse_variation", "plan", "run_sweep", "SweepAborted",
           "SweepError", "load_table", "sweep_progress"]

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

    Examples
    --------
    >>> from dcl_sym import Variation
    >>> Variation("gains.mu", values=(100.0, 500.0)).values
    (100.0, 500.0)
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

    Examples
    --------
    >>> from dcl_sym import parse_variation
    >>> parse_variation("gains.k4=1:8:3").values
    (1.0, 4.5, 8.0)
    >>> parse_variation("gains.mu=100:5000")
    Variation(field='gains.mu', values=None, low=100.0, high=5000.0)
    """
    if not isinstance(text, str):
        raise ParameterTypeError(f"a variation must be a string FIELD=SPEC, got {text!r}")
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
            check_runs_fit(n, f"{n:,} grid values of `{field}`")  # before they are made
            return Variation(field, tuple(np.linspace(low, high, n).tolist()), low, high)
        raise SweepError(f"`{field}`: a range is lo:hi or lo:hi:n, got {spec!r}")
    return Variation(field, _choices(field, [item.strip() for item in spec.split(",")]))


#: Bytes a sweep holds per run until its table is written: the planned scenario
#: (measured: 1.3 kB, its robot and gains shared), the inputs, the row, its JSON and its
#: line of the table.
RUN_BYTES = 4096


def plan(base: Scenario, variations: Sequence[Variation], samples: int | None = None,
         method: str = "lhs", seed: int = 0) -> tuple[list[dict], list[Scenario]]:
    """The inputs of every run and its scenario, all validated before any run; a sweep
    whose runs would not fit in memory is refused before any is planned."""
    if not isinstance(base, Scenario):
        raise ParameterTypeError(f"`base` must be a Scenario, got {base!r}")
    if isinstance(variations, str | Variation) or not all(
            isinstance(v, Variation) for v in variations):
        raise ParameterTypeError(f"`variations` must be a list of Variation (e.g. "
                                 f"[parse_variation('gains.mu=100,200')]), got {variations!r}")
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
        check_runs_fit(math.prod(len(v.values) for v in variations),
                    " x ".join(str(len(v.values)) for v in variations) + " grid values")
        points = [dict(zip(fields, combo, strict=True))
                  for combo in itertools.product(*(v.values for v in variations))]
    else:
        points = _sampled_points(variations, samples, method, seed)
    scenarios = []
    for k, point in enumerate(points):
        try:
            scenario = with_overrides(base, [f"{f}={v!r}" for f, v in point.items()])
            check_memory(scenario, record=False)
            scenarios.append(scenario)
        except (ValueError, TypeError) as err:
            raise SweepError(f"run {k} ({point}): {err}") from None
    return points, scenarios


def check_runs_fit(n_runs: int, what: str, study: str = "sweep",
                   fix: str = "give fewer values or --samples, or split it into several "
                   "sweeps") -> None:
    """Refuse, before anything is planned, a sweep (or a ``study`` of sweeps) whose
    runs, held until the table is written, would not fit in memory.

    Parameters
    ----------
    n_runs : int
        Its runs.
    what : str
        Where they come from (its samples, the values of its grid), for the message.
    study, fix : str
        What it is, and how to make it smaller, for the message.

    Raises
    ------
    SweepError
        It would need more than the memory budget (:mod:`dcl_sym.machine`).
    """
    check_fits(n_runs * RUN_BYTES, f"this {study} of {n_runs:,} runs ({what}, about "
               f"{RUN_BYTES // 1024} kB each until the table is written)", "", fix,
               SweepError)


def latin_hypercube(rng: np.random.Generator, samples: int) -> np.ndarray:
    """One column of a Latin hypercube on [0, 1): ``samples`` points, one in each of the
    ``samples`` equal strata, in random order.

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator (its state advances).
    samples : int
        Number of points, >= 1.

    Returns
    -------
    numpy.ndarray, shape (samples,)
    """
    return (rng.permutation(samples) + rng.random(samples)) / samples


def _sampled_points(variations: Sequence[Variation], samples: int, method: str,
                    seed: int) -> list[dict]:
    """``samples`` points: Latin-hypercube or random in each range, random choices of
    each list."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SweepError(f"`samples` must be an integer >= 1, got {samples!r}")
    if method not in ("lhs", "random"):
        raise SweepError(f"`method` must be 'lhs' or 'random', got {method!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"the sampling `seed` must be an integer >= 0, got {seed!r}")
    for v in variations:
        if v.values is not None and v.low is not None:
            raise SweepError(
                f"`{v.field}`: a grid lo:hi:n cannot be sampled (--samples): give a range "
                f"lo:hi to sample from, or a list v1,v2,... of choices, got "
                f"{v.low:g}:{v.high:g}:{len(v.values)}"
            )
    check_runs_fit(samples, f"{samples} samples")
    rng = np.random.default_rng(seed)
    columns = {}
    for v in variations:
        if v.values is not None and v.low is None:
            picks = rng.integers(len(v.values), size=samples)
            columns[v.field] = [v.values[i] for i in picks]
            continue
        if method == "lhs":
            u = latin_hypercube(rng, samples)
        else:
            u = rng.random(samples)
        columns[v.field] = (v.low + (v.high - v.low) * u).tolist()
    return [{v.field: columns[v.field][k] for v in variations} for k in range(samples)]


#: The table's columns that are the run's own metrics (the others summarize the
#: observer's steps, or the run).
_RUN_METRICS = METRIC_COLUMNS[:METRIC_COLUMNS.index("observer_convergence_time")]


def _row(result_metrics: dict, steps: int) -> dict:
    observer = result_metrics["observer"]

    def worst(key):
        values = [s[key] for s in observer]
        return float(np.max(values)) if values else math.nan

    return {
        **{k: result_metrics[k] for k in _RUN_METRICS},
        "observer_convergence_time": worst("convergence_time"),
        "observer_overshoot": worst("overshoot"),
        "observer_error_0_5s": worst("error_0_5s"),
        "steps": steps, "diverged": 0, "reason": "",
    }


def _failed(reason: str) -> dict:
    return {**{k: math.nan for k in METRIC_COLUMNS}, "steps": 0, "diverged": 1,
            "reason": reason}


#: How a simulation's error ends for the command that made one run, which writes no
#: record; a study writes its table, so its rows say only what happened.
_NOTHING_WRITTEN = "; nothing was written"


def failure_reason(err: SimulationError) -> str:
    """The reason a failed run gives in a study's table: the error's message, without
    the "nothing was written" that a single run's command ends it with.

    Parameters
    ----------
    err : SimulationError
        Why the run failed.

    Returns
    -------
    str
        What happened, in one line.
    """
    return str(err).split(_NOTHING_WRITTEN)[0]


def run_batch(scenarios: Sequence[Scenario], simulator: Simulator) -> list[dict]:
    """Run each scenario; a run that diverges (:class:`SimulationError`, a property of
    its scenario) becomes a row with its reason.  Any other failure (the library, the
    disk, the process) is raised: it says nothing about the scenario."""
    rows = []
    for scenario in scenarios:
        try:
            result = simulator.run(scenario, record=False)
        except SimulationError as err:
            rows.append(_failed(failure_reason(err)))
            continue
        rows.append(_row(result.metrics, result.steps))
    return rows


def _dask_batch(scenarios: Sequence[Scenario], libraries: list[tuple[str, bytes, str]]
                ) -> list[dict]:
    """A batch on a dask worker: the client's compiled libraries (name, bytes, SHA-256)
    are installed into the worker's own cache, each checked against its hash first
    (:func:`~dcl_sym.codegen.build.install_library`); one refused, or one that does not
    load there, is built on the worker from the sources of its dcl_sym."""
    from distributed import get_worker

    cache = Path(get_worker().local_directory) / "dcl_sym-cache"
    for name, data, sha256 in libraries:
        try:
            install_library(name, data, sha256, cache)
        except LibraryError as err:
            print(f"notice: {err}; building it here", file=sys.stderr, flush=True)
    return run_batch(scenarios, Simulator(cache))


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


def run_sweep(base: Scenario, variations: Sequence[Variation], out: str | Path,
              samples: int | None = None, method: str = "lhs", seed: int = 0,
              workers: int | None = None, batch_size: int = 25, resume: bool = False,
              backend: str = "threads", progress: bool = True,
              cache_dir: str | Path = "build/cache", client=None,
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
    client : distributed.Client or None
        For ``backend="dask"``: a client of an existing cluster (:func:`connect`); the
        workers need dcl_sym and the same CasADi, not the compiled library, which they
        are sent.  None: a ``LocalCluster`` of ``workers`` processes, closed at the end.
    on_batch : callable or None
        Called with each batch number once that batch is on disk.

    Returns
    -------
    inputs : list of dict
        The varied fields' values of each run (field -> value, in the field's unit).
    rows : list of dict
        Each run's metrics (:data:`METRIC_COLUMNS`, units of
        :data:`dcl_sym.sim.metrics.METRIC_UNITS`) with ``diverged`` and ``reason``.

    Raises
    ------
    SweepError
        An invalid sweep, or a folder that holds another (or no) sweep to resume.
    SweepAborted
        A failure that is not a result of a run (library, disk, process).

    Examples
    --------
    >>> import tempfile
    >>> from dcl_sym import paper_scenario, parse_variation, run_sweep, with_overrides
    >>> base = with_overrides(paper_scenario(), ["simulation.T=1", "disturbance.left.steps=[]",
    ...                                          "disturbance.right.steps=[]"])
    >>> inputs, rows = run_sweep(base, [parse_variation("gains.mu=500,2000")], tempfile.mkdtemp(),
    ...                          workers=1, progress=False)
    >>> inputs, [row["diverged"] for row in rows]
    ([{'gains.mu': 500.0}, {'gains.mu': 2000.0}], [0, 0])
    """
    workers = _checked_options(batch_size, backend, workers)
    points, scenarios = plan(base, variations, samples, method, seed)
    out = Path(out)
    claim_folder(out, sweep_spec(base, variations, samples, method, seed, batch_size,
                                 len(points)), resume)
    hashes = [scenario_hash(s) for s in scenarios]
    batches = [(runs, [hashes[i] for i in runs]) for runs in batch_runs(len(points),
                                                                        batch_size)]
    todo = {k: [scenarios[i] for i in runs] for k, (runs, proof) in enumerate(batches)
            if kept_batch(out, k, runs, proof, notice=True) is None}
    if todo:
        done = len(points) - sum(len(batch) for batch in todo.values())
        finish = _batch_writer(out, batches, _Progress(len(points), progress, done),
                               on_batch)
        if backend == "threads":
            _run_threads(todo, workers, cache_dir, finish, out)
        else:
            _run_dask(todo, workers, cache_dir, client, finish, out)
    rows = _kept_rows(out, batches)
    write_table(out, points, rows)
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


def _batch_writer(out: Path, batches: list[tuple[list[int], list[str]]], bar: _Progress,
                  on_batch: Callable[[int], None] | None) -> Callable[[int, list[dict]], None]:
    """What is done with the rows of a finished batch: written to disk with its runs and
    their scenarios' hashes, counted on the progress bar, reported to ``on_batch``."""

    def finish(k: int, rows: list[dict]) -> None:
        write_batch(out, k, *batches[k], rows)
        bar.update(len(rows))
        if on_batch:
            on_batch(k)

    return finish


def _collect(futures: dict, completed: Callable, finish: Callable, out: Path) -> None:
    """Write each batch as it finishes; stop at the first failure."""
    for future in completed(futures):
        k = futures.pop(future)  # its result is released once written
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
              client, finish: Callable, out: Path) -> None:
    """Run the batches ``todo`` on ``client``'s cluster, or on a local one of ``workers``
    processes (closed at the end).  The libraries the runs need are built (or taken from
    ``cache_dir``) here and sent once to every worker with their hashes; dask reruns
    elsewhere the batches of a worker that dies."""
    simulator = Simulator(cache_dir)
    controllers = {s.descriptor for batch in todo.values() for s in batch}
    libraries = [library_bytes(simulator.library(c)) for c in controllers]
    own = client is None
    client = client or _local_client(workers)
    futures, sent = {}, []
    try:
        sent = client.scatter([libraries], broadcast=True, hash=False)  # one object
        futures = {client.submit(_dask_batch, batch, sent[0], pure=False): k
                   for k, batch in todo.items()}
        from distributed import as_completed as dask_completed

        _collect(futures, dask_completed, finish, out)
    finally:
        client.cancel([*futures, *sent])
        if own:
            client.close()
            client.cluster.close()


def _kept_rows(out: Path, batches: list[tuple[list[int], list[str]]]) -> list[dict]:
    """Every run's row, from the batches on disk (each must be there by now)."""
    rows = []
    for k, (runs, proof) in enumerate(batches):
        kept = kept_batch(out, k, runs, proof)
        if kept is None:
            raise SweepAborted(f"{batch_path(out, k)} is missing or corrupt after the run; "
                               "run the same command with --resume to redo it")
        rows += kept
    return rows


def _distributed():
    try:
        import distributed
    except ImportError:
        raise SweepError("the dask backend needs dask.distributed: pip install "
                         "'dcl_sym[dask]'") from None
    return distributed


def _local_client(workers: int):
    distributed = _distributed()
    return distributed.Client(distributed.LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None))


def connect(scheduler: str, timeout: float = 10.0):
    """A ``distributed.Client`` of the running scheduler at ``scheduler``
    (``tcp://HOST:PORT``), for :func:`run_sweep`'s ``client``; the caller closes it.

    Raises
    ------
    SweepError
        A malformed address, or no scheduler answering there within ``timeout`` s.
    """
    if not isinstance(scheduler, str) or "://" not in scheduler:
        raise SweepError(f"`scheduler` must be an address PROTOCOL://HOST:PORT (e.g. "
                         f"tcp://127.0.0.1:8786), got {scheduler!r}")
    distributed = _distributed()
    try:
        return distributed.Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as err:
        raise SweepError(f"`scheduler`: no dask scheduler answered at {scheduler} within "
                         f"{timeout:g} s ({type(err).__name__}: {err}); start one (`dask "
                         "scheduler`) or check the address") from None
