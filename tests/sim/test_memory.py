"""Tests for :mod:`dcl_sym.sim.memory`: the memory guard."""

from dataclasses import replace

import pytest

from dcl_sym.errors import ScenarioError
from dcl_sym.sim.memory import check_memory, memory_estimate
from dcl_sym.sim.scenario_toml import paper_scenario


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
