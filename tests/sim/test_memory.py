"""Tests for :mod:`dcl_sym.sim.memory`: the memory guard."""

import math
from dataclasses import replace

import pytest

from dcl_sym.errors import ScenarioError, SimulationError
from dcl_sym.machine import memory_budget
from dcl_sym.sim import simulator as simulator_module
from dcl_sym.sim.memory import (
    MIN_MEAN_STEP,
    SAMPLES_PER_STEP,
    _row_bytes,
    check_memory,
    memory_estimate,
    step_limit,
    steps_estimate,
)
from dcl_sym.sim.scenario_toml import paper_scenario

from .conftest import SAMPLED, SHORT


def test_a_run_that_would_not_fit_in_memory_is_refused_before_any_work():
    paper = paper_scenario()
    assert memory_estimate(paper) < 100 * 2**20  # the paper's run: tens of MB at most
    huge = replace(paper, T=1e7)
    assert memory_estimate(huge) > 100 * 2**30
    with pytest.raises(ScenarioError, match=r"would need about [0-9.]+ GiB .*shorten "
                                            r"simulation.T, raise simulation.record_dt"):
        check_memory(huge)
    with pytest.raises(ScenarioError, match="controller_rate = 1e.09 Hz; shorten"):
        check_memory(replace(paper, controller_rate=1e9))


def test_the_step_limit_bounds_a_runs_buffers():
    paper = paper_scenario()
    limit = step_limit(paper)
    assert steps_estimate(paper, [0.0, paper.T]) <= limit <= math.ceil(paper.T / MIN_MEAN_STEP)
    assert limit * 3 * SAMPLES_PER_STEP * _row_bytes(paper) <= memory_budget()


@pytest.mark.parametrize("scenario", [SHORT, replace(SAMPLED, method="rk4", h=2.5e-4)],
                         ids=["continuous", "sampled"])
def test_a_run_that_needs_more_steps_than_its_limit_stops_with_an_error(
        scenario, simulator, monkeypatch):
    # the limit at a tenth of the steps the run takes beyond one per sample (a
    # chattering loop needs millions)
    result = simulator.run(scenario, record=False)
    beyond = result.steps - math.ceil(scenario.T * scenario.controller_rate)
    assert beyond > 10
    monkeypatch.setattr(simulator_module, "step_limit", lambda s: beyond // 10)
    with pytest.raises(SimulationError, match=rf"needs more than {beyond // 10:,} steps .* "
                                              r"by t = [0-9.]+ s of T = "):
        simulator.run(scenario, record=False)
