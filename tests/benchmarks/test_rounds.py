"""The interleaved timing of `make bench` (benchmarks/rounds.py)."""

import sys
import time

import pytest

from tests.conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
from rounds import Timing, interleaved  # noqa: E402


def test_methods_run_round_by_round_in_a_rotating_order():
    order, calls = [], []
    methods = {name: (lambda name=name: calls.append(name) or name, runs)
               for name, runs in (("a", 3), ("b", 3), ("c", 1))}
    timings, load = interleaved(methods, order=order, log=lambda line: None)
    # ABC, then BCA without C (it ran its one run), then CAB without C
    assert order == ["a", "b", "c", "b", "a", "a", "b"] == calls
    assert [len(timings[n].times) for n in "abc"] == [3, 3, 1]
    assert timings["a"].out == "a"
    assert load["cores"] >= 1 and len(load["loadavg_start"]) == 3
    assert len(load["loadavg_1min_rounds"]) == 3
    assert load["other_processes_cores"] is None  # rounds far under a second


def test_the_load_of_other_processes_is_measured_over_a_second_of_rounds():
    timings, load = interleaved({"x": (lambda: time.sleep(0.4), 3)}, log=lambda line: None)
    others = load["other_processes_cores"]
    assert others is None or 0 <= others <= load["cores"]  # None without /proc/stat


def test_a_slow_burst_shows_in_the_spread_not_in_the_minimum():
    naps = iter([0.02, 0.002, 0.002])
    timings, _ = interleaved({"x": (lambda: time.sleep(next(naps)), 3)}, log=lambda line: None)
    row = timings["x"].summary()
    assert row["runs"] == 3 and row["min_s"] < 0.01 < row["max_s"]
    assert row["spread"] == pytest.approx((row["max_s"] - row["min_s"]) / row["median_s"])
    assert Timing([1.0, 3.0, 2.0]).summary()["median_s"] == 2.0


def test_a_method_with_no_run_is_refused():
    with pytest.raises(ValueError, match="`runs` of x must be >= 1, got 0"):
        interleaved({"x": (lambda: None, 0)})
