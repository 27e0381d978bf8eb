import csv
import json
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from dcl_sym.errors import LibraryError, SimulationError
from dcl_sym.sim.scenario import Disturbance
from dcl_sym.sim.scenario_toml import paper_scenario
from dcl_sym.sim.simulator import Simulator
from dcl_sym.studies.sweep import (
    METRIC_COLUMNS,
    SweepAborted,
    SweepError,
    Variation,
    connect,
    failure_reason,
    load_table,
    parse_variation,
    plan,
    run_sweep,
)
from tests.conftest import BUILD_CACHE

#: The libraries' cache the package's defaults use: compiled once for the whole suite
#: (the killed-worker test below ships its library from a cache of its own)
CACHE = BUILD_CACHE
# 1 s of the paper's scenario, its steps moved inside the horizon
SHORT = replace(paper_scenario(), T=1.0, left=Disturbance(20.0, ((0.4, 0.7, 40.0),)),
                right=Disturbance(25.0, ((0.2, 0.6, 55.0),)))


def test_parse_grid_list_and_range():
    assert parse_variation("gains.k4=1:8:3").values == (1.0, 4.5, 8.0)
    assert parse_variation("gains.mu=100,500,2000").values == (100.0, 500.0, 2000.0)
    v = parse_variation("gains.k4=1:8")
    assert (v.low, v.high, v.values) == (1.0, 8.0, None)


@pytest.mark.parametrize("text, message", [
    ("gains.k4", "FIELD=SPEC"),
    ("gains.k4=a:2:3", "'a' is not a number"),
    ("gains.k4=1:2:x", "count in lo:hi:n must be an integer"),
    ("gains.k4=1:2:0", "count in lo:hi:n must be >= 1"),
    ("gains.k4=5:1", "low <= high"),
    ("gains.k4=1:2:3:4", "a range is lo:hi or lo:hi:n"),
    ("gains.k4=1,inf", "must be finite"),
])
def test_bad_variations(text, message):
    with pytest.raises(SweepError, match=message):
        parse_variation(text)


def test_plan_product_and_validation_before_any_run():
    points, scenarios = plan(SHORT, [parse_variation("gains.k4=1:2:2"),
                                     parse_variation("robot.d=0,0.1,0.2")])
    assert len(points) == len(scenarios) == 6
    assert {(s.gains.k4, s.robot.d) for s in scenarios} == {
        (a, b) for a in (1.0, 2.0) for b in (0.0, 0.1, 0.2)}
    with pytest.raises(SweepError, match="unknown key `gains.k9`"):
        plan(SHORT, [parse_variation("gains.k9=1,2")])
    with pytest.raises(SweepError, match=r"run 1 .*`mu` must be > 0 \(Theorem 3\), got -1.0"):
        plan(SHORT, [parse_variation("gains.mu=1,-1")])
    with pytest.raises(SweepError, match="needs --samples"):
        plan(SHORT, [parse_variation("gains.k4=1:8")])
    with pytest.raises(SweepError, match="varied twice"):
        plan(SHORT, [parse_variation("gains.k4=1,2"), parse_variation("gains.k4=3,4")])


def test_a_grid_is_not_sampled_and_aliases_are_scenario_fields():
    with pytest.raises(SweepError, match="a grid lo:hi:n cannot be sampled"):
        plan(SHORT, [parse_variation("gains.k4=1:8:3")], samples=5)
    points, scenarios = plan(SHORT, [parse_variation("gains.k4=1,8")], samples=4, seed=1)
    assert {s.gains.k4 for s in scenarios} <= {1.0, 8.0}  # a list: choices
    _, (s,) = plan(SHORT, [parse_variation("initial.theta_e=0.5"),
                           parse_variation("disturbance.left.step=60")])
    assert s.q_e0[2] == 0.5 and s.left.steps == ((0.4, 0.7, 60.0),)


@pytest.mark.parametrize("variations, samples, message", [
    (["gains.k4=1:8:1000", "gains.k1=1:8:1000", "gains.k2=1:8:1000"], None,
     r"this sweep of 1,000,000,000 runs \(1000 x 1000 x 1000 grid values, about 4 kB each "
     r"until the table is written\) would need about 3814.7 GiB \(more than half of the "
     r"\d+ GiB here\)"),
    (["gains.k4=1:8"], 10**12, r"this sweep of 1,000,000,000,000 runs \(1000000000000 samples"
                               r".* would need about .*give fewer values or --samples"),
])
def test_a_sweep_that_would_not_fit_is_refused_before_any_run_is_planned(
        variations, samples, message):
    start = time.perf_counter()
    with pytest.raises(SweepError, match=message):
        plan(SHORT, [parse_variation(v) for v in variations], samples=samples)
    assert time.perf_counter() - start < 1  # no point was made


@pytest.mark.parametrize("seed", [-1, 1.5, True])
def test_a_sampling_seed_is_a_whole_number(seed):
    with pytest.raises(SweepError, match=f"the sampling `seed` must be an integer >= 0, got "
                                         f"{seed!r}"):
        plan(SHORT, [parse_variation("gains.k4=1:8")], samples=2, seed=seed)


def test_latin_hypercube_hits_every_stratum_once():
    points, _ = plan(SHORT, [Variation("gains.k4", low=1.0, high=9.0),
                             Variation("initial.theta_e", low=-1.0, high=1.0)],
                     samples=40, method="lhs", seed=3)
    k4 = np.array([p["gains.k4"] for p in points])
    strata = np.floor((k4 - 1.0) / 8.0 * 40).astype(int)
    assert sorted(strata) == list(range(40))
    theta = np.array([p["initial.theta_e"] for p in points])
    assert -1 <= theta.min() and theta.max() <= 1


def test_sweep_table_has_every_input_and_metric(tmp_path):
    points, rows = run_sweep(SHORT, [parse_variation("gains.k4=2,3"),
                                     parse_variation("disturbance.left.step=40,60")],
                             tmp_path / "s", progress=False, cache_dir=CACHE)
    with open(tmp_path / "s" / "results.csv") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4
    assert list(table[0]) == ["run", "gains.k4", "disturbance.left.step", *METRIC_COLUMNS,
                              "reason"]
    data = load_table(tmp_path / "s")
    assert np.array_equal(data["gains.k4"], [2, 2, 3, 3])
    # adaptive steps: more for the larger step of the disturbance
    assert np.all(data["diverged"] == 0) and np.all(data["steps"] > 100)
    assert data["steps"][0] < data["steps"][1] and data["steps"][2] < data["steps"][3]


def test_a_diverging_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    _, rows = run_sweep(replace(SHORT, method="rk4"),
                        [parse_variation("simulation.h=0.0005,0.01")], tmp_path / "s",
                        progress=False, cache_dir=CACHE, batch_size=1)
    assert rows[0]["diverged"] == 0 and np.isfinite(rows[0]["peak_torque"])
    assert rows[1]["diverged"] == 1 and "diverged at t =" in rows[1]["reason"]


def test_a_failure_that_is_not_a_result_is_not_a_row(tmp_path, monkeypatch):
    real = Simulator.run

    def broken(self, scenario, **options):
        if scenario.gains.k4 == 3.0:
            raise LibraryError("the library broke")
        return real(self, scenario, **options)

    monkeypatch.setattr(Simulator, "run", broken)
    spec = [parse_variation("gains.k4=2,3,4")]
    out = tmp_path / "s"
    with pytest.raises(SweepAborted, match=r"stopped at batch 1: LibraryError: the library broke"):
        run_sweep(SHORT, spec, out, batch_size=1, workers=1, progress=False,
                  cache_dir=CACHE)
    assert sorted(p.name for p in (out / "batches").iterdir()) == ["batch_00000.json"]
    monkeypatch.setattr(Simulator, "run", real)
    _, rows = run_sweep(SHORT, spec, out, batch_size=1, resume=True, progress=False,
                        cache_dir=CACHE)
    assert [r["diverged"] for r in rows] == [0, 0, 0]


def test_the_progress_bar_draws_only_on_a_terminal(tmp_path, capsys):
    run_sweep(SHORT, [parse_variation("gains.k4=2")], tmp_path / "s", progress=True,
              cache_dir=CACHE)
    assert "\r" not in capsys.readouterr().err  # pytest's stderr is not a terminal


def test_interrupted_sweep_resumes_without_redoing_batches(tmp_path):
    out = tmp_path / "s"
    spec = [parse_variation("gains.k4=1:8:6")]

    def interrupt(k):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(SHORT, spec, out, batch_size=2, workers=1, progress=False,
                  cache_dir=CACHE, on_batch=interrupt)
    done = sorted(p.name for p in (out / "batches").iterdir())
    assert len(done) == 1 and not (out / "results.csv").exists()
    first = (out / "batches" / done[0]).read_bytes()
    with pytest.raises(SweepError, match="already holds a sweep; pass --resume"):
        run_sweep(SHORT, spec, out, batch_size=2, progress=False, cache_dir=CACHE)
    with pytest.raises(SweepError, match="holds a different sweep"):
        run_sweep(SHORT, [parse_variation("gains.k4=1:8:7")], out, batch_size=2, resume=True,
                  progress=False, cache_dir=CACHE)
    ran = []
    _, rows = run_sweep(SHORT, spec, out, batch_size=2, resume=True, progress=False,
                        cache_dir=CACHE, on_batch=ran.append)
    assert len(rows) == 6 and len(ran) == 2
    assert (out / "batches" / done[0]).read_bytes() == first
    assert json.loads((out / "sweep.json").read_text())["runs"] == 6


def test_dask_backend_on_a_local_cluster_matches_threads(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = [parse_variation("gains.k4=2,4,6")]
    _, threads = run_sweep(SHORT, spec, tmp_path / "t", progress=False,
                           cache_dir=CACHE)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        _, dask_rows = run_sweep(SHORT, spec, tmp_path / "d", backend="dask", batch_size=1,
                                 client=client, progress=False, cache_dir=CACHE)
    for a, b in zip(threads, dask_rows, strict=True):
        assert a["peak_torque"] == b["peak_torque"] and a["steps"] == b["steps"]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def cluster(tmp_path):
    """A real `dask scheduler` and two `dask worker` processes (no nanny: a killed worker
    stays dead) on localhost, each worker with its own empty folder; yields (address,
    {worker name: (process, folder)})."""
    pytest.importorskip("distributed")
    dask = Path(sys.executable).with_name("dask")
    address = f"tcp://127.0.0.1:{_free_port()}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port",
                               address.rsplit(":", 1)[1], "--no-dashboard"], **quiet)]
    workers = {}
    try:
        for name in ("w0", "w1"):
            folder = tmp_path / name
            folder.mkdir()
            procs.append(subprocess.Popen(
                [dask, "worker", address, "--name", name, "--nthreads", "1", "--no-nanny",
                 "--no-dashboard", "--local-directory", str(folder)], cwd=folder, **quiet))
            workers[name] = procs[-1], folder
        yield address, workers
    finally:
        for proc in procs[::-1]:
            proc.kill()
            proc.wait()


def test_dask_sweep_on_a_running_cluster_survives_a_killed_worker(tmp_path, cluster):
    address, workers = cluster
    base = paper_scenario()
    spec = [parse_variation("gains.k4=1:8:4"), parse_variation("gains.mu=500,2000,4000")]
    run_sweep(base, spec, tmp_path / "t", progress=False, cache_dir=tmp_path / "c")
    table = (tmp_path / "t" / "results.csv").read_text()
    client = connect(address)
    try:
        client.wait_for_workers(2, timeout=30)
        run_sweep(base, spec, tmp_path / "d", backend="dask", batch_size=2, client=client,
                  progress=False, cache_dir=tmp_path / "c")
        assert (tmp_path / "d" / "results.csv").read_text() == table
        # each worker was sent the library: its own copy, the client's bytes
        sent = next((tmp_path / "c").glob("dcl_paper-*.so"))
        for _, folder in workers.values():
            (copy,) = folder.rglob("dcl_sym-cache/dcl_paper-*.so")
            assert copy.name == sent.name and copy.read_bytes() == sent.read_bytes()

        killed, done = [], []

        def kill_a_busy_worker(k):
            done.append(k)
            if killed:
                return
            busy = {addr: keys for addr, keys in client.processing().items() if keys}
            info = client.scheduler_info()["workers"]
            victim = next(iter(busy))  # a worker with a batch in progress
            proc, _ = workers[info[victim]["name"]]
            proc.kill()
            killed.append(busy[victim])

        run_sweep(base, spec, tmp_path / "k", backend="dask", batch_size=2, client=client,
                  progress=False, cache_dir=tmp_path / "c", on_batch=kill_a_busy_worker)
    finally:
        client.close()
    assert killed and killed[0]  # a batch was in progress on the worker killed
    assert sorted(done) == list(range(6))  # every batch finished once, none lost
    assert (tmp_path / "k" / "results.csv").read_text() == table


def test_connect_names_a_bad_or_silent_scheduler():
    pytest.importorskip("distributed")
    with pytest.raises(SweepError, match="`scheduler` must be an address PROTOCOL://HOST:PORT"):
        connect("127.0.0.1:8786")
    with pytest.raises(SweepError, match=r"no dask scheduler answered at tcp://127.0.0.1:\d+ "
                                         r"within 1 s"):
        connect(f"tcp://127.0.0.1:{_free_port()}", timeout=1.0)


# --- the paper's claims in §5, measured (metrics defined in dcl_sym.metrics) -------------

def test_larger_mu_converges_faster_and_overshoots_more(tmp_path):
    # the paper (§5): a bigger mu shortens the convergence and increases the overshoot.
    # Measured at full resolution (metrics from the solution) both hold over the grid.
    mus = [50, 100, 200, 500, 1000, 2000, 4000, 8000]
    _, rows = run_sweep(paper_scenario(), [Variation("gains.mu", tuple(map(float, mus)))],
                        tmp_path / "s", progress=False, cache_dir=CACHE)
    convergence = [r["observer_convergence_time"] for r in rows]
    overshoot = [r["observer_overshoot"] for r in rows]
    assert all(a > b for a, b in zip(convergence, convergence[1:], strict=False))
    assert all(a < b for a, b in zip(overshoot, overshoot[1:], strict=False))
    assert overshoot[0] < 30 and overshoot[-1] > 65


def test_kappa_governs_continuity_only_once_sampling_meets_it(tmp_path):
    kappas = (Variation("gains.kappa", (10.0, 100.0, 1000.0)),)
    _, continuous = run_sweep(paper_scenario(), kappas, tmp_path / "c1", progress=False,
                              cache_dir=CACHE)
    sampled_base = replace(paper_scenario(), controller_rate=1000.0)
    _, sampled = run_sweep(sampled_base, kappas, tmp_path / "s1", progress=False,
                           cache_dir=CACHE)
    chat_c = [r["chattering"] for r in continuous]
    chat_s = [r["chattering"] for r in sampled]
    # continuous time: the tanh slope barely changes the torque's roughness
    assert max(chat_c) < 1.2 * min(chat_c)
    # sampled at 1 kHz: sigma1 kappa dt > 2 (kappa = 1000) makes the torque chatter
    assert chat_s[2] > 3 * chat_s[0] and chat_s[1] < 1.2 * chat_s[0]


def test_a_failed_run_says_what_happened_not_that_nothing_was_written():
    err = SimulationError("the simulation diverged at t = 0.5 s; nothing was written (try "
                          "other gains)")
    assert failure_reason(err) == "the simulation diverged at t = 0.5 s"
    assert failure_reason(SimulationError("stalled")) == "stalled"
