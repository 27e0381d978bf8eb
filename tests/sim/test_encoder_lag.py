"""paper_robust on the sensor chain the paper's controller diverges on (issue 14): the
targets, measured on the shipped scenarios as ``dcl-sym simulate`` runs them, every
metric from the solution (errors after the 5 s transient, as ``dcl-sym compare``)."""

from __future__ import annotations

import pytest

import dcl_sym
from dcl_sym.sim.metrics import errors_after
from dcl_sym.studies.compare_rows import TRANSIENT, shipped_scenario

pytestmark = pytest.mark.slow


def _run(simulator, name: str, *settings: str):
    scenario = dcl_sym.with_overrides(shipped_scenario(name), list(settings))
    result = simulator.run(scenario, record=False)
    after = errors_after(result.t, result.q_e, TRANSIENT)
    return result.metrics, after["rms_position_error"]


def test_the_papers_controller_diverges_on_encoder_lag(simulator):
    with pytest.raises(dcl_sym.SimulationError, match="diverged"):
        _run(simulator, "encoder_lag")


@pytest.mark.parametrize("firmware", ["", "f32"])
def test_paper_robust_meets_the_targets_on_encoder_lag(simulator, firmware):
    metrics, rms = _run(simulator, "encoder_lag", "controller.name=paper_robust",
                        f"controller.firmware='{firmware}'")
    assert rms <= 3e-3 and metrics["peak_torque"] <= 150.0
    assert len(metrics["observer"]) == 4
    assert all(step["convergence_time"] <= 0.3 for step in metrics["observer"])


@pytest.mark.parametrize("settings", [["sensors.delay=2"],
                                      ["simulation.controller_rate=500"]])
def test_paper_robust_still_tracks_with_more_lag_or_a_slower_rate(simulator, settings):
    _, rms = _run(simulator, "encoder_lag", "controller.name=paper_robust", *settings)
    assert rms <= 10e-3


@pytest.mark.parametrize("name, bound", [("paper", 2e-3), ("torque_limit", 2e-3)])
def test_paper_robust_in_continuous_time(simulator, name, bound):
    metrics, rms = _run(simulator, name, "controller.name=paper_robust")
    assert rms <= bound
    if name == "torque_limit":
        assert metrics["peak_torque"] == pytest.approx(80.0)
