"""Tuning of the compared controllers' gains, and the tuned gains kept for a rerun."""

from __future__ import annotations

import math
from dataclasses import asdict, replace

import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.errors import ScenarioError
from dcl_sym.studies.compare import run_comparison
from dcl_sym.studies.compare_rows import compare_rows
from dcl_sym.studies.tuning import TuningSpec, tune, tuning_cost
from tests.studies.conftest import TRANSIENT, short


def test_tuned_gains_are_no_worse_than_the_defaults_on_the_cost(simulator):
    spec = TuningSpec(runs=4, seed=1)
    base = short()
    entry = tune(simulator, base, "kanayama_ct", spec, TRANSIENT)
    assert entry["cost_tuned"] <= entry["cost_default"] < math.inf
    defaults = asdict(CONTROLLERS["kanayama_ct"].default_gains())
    assert set(entry["gains"]) == set(defaults)
    for name, value in entry["gains"].items():  # inside the sampled range
        assert defaults[name] / 4 <= value <= 4 * defaults[name]
    # the cost of the tuned gains, run again, is the one reported
    scenario = base.with_controller("kanayama_ct")
    tuned = replace(scenario, gains=replace(scenario.gains, **entry["gains"]))
    rows, _ = compare_rows(simulator, ["kanayama_ct"], [("s", tuned)], TRANSIENT, record=False)
    assert tuning_cost(rows[0], spec) == pytest.approx(entry["cost_tuned"], rel=1e-9)


def test_a_zero_default_gain_stays_zero_and_spec_is_validated(simulator):
    entry = tune(simulator, short(), "kanayama_pi", TuningSpec(runs=2), TRANSIENT)
    assert entry["gains"]["k_s"] == 0.0
    with pytest.raises(ScenarioError, match="`runs` must be an integer >= 1"):
        TuningSpec(runs=0)
    with pytest.raises(ScenarioError, match="`spread` must be > 1"):
        TuningSpec(spread=1.0)


def test_tuned_comparison_keeps_the_gains_for_a_rerun(simulator, tmp_path):
    lines: list[str] = []
    args = dict(controllers=["kanayama_ct"], scenarios=[("s", short())], out=tmp_path,
                tuned=True, spec=TuningSpec(runs=2), transient=TRANSIENT,
                cache_dir=simulator.cache_dir, figures=False, log=lines.append)
    first = run_comparison(**args)
    assert [r["gains"] for r in first.rows] == ["default", "tuned"]
    assert (tmp_path / "tuned_gains.json").exists()
    assert any(line.startswith("tuned kanayama_ct") for line in lines)
    lines.clear()
    second = run_comparison(**args)
    assert lines == [f"tuned gains of kanayama_ct: kept from {tmp_path / 'tuned_gains.json'}"]
    assert second.tuned["kanayama_ct"]["gains"] == first.tuned["kanayama_ct"]["gains"]
    assert "Tuned gains (cost J = RMS position error" in (tmp_path / "compare.md").read_text()
