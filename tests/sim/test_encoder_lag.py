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


@pytest.mark.parametrize("timing", [["timing.jitter=0.1"], ["timing.overrun_every=100"]])
def test_paper_robusts_count_integral_is_exact_under_variable_timing(simulator, timing):
    """Each delayed measurement is handed with the time its counts were taken over, so
    the integral of the measured velocity sums the counts whatever the periods (weighted
    by the current period instead: 3.24 mm with the jitter, 3.01 mm with the overruns)."""
    _, nominal = _run(simulator, "encoder_lag", "controller.name=paper_robust")
    _, varied = _run(simulator, "encoder_lag", "controller.name=paper_robust", *timing)
    assert varied <= 1.1 * nominal


def test_every_stage_key_runs_the_generated_and_the_firmware_step_alike(simulator):
    """The keys of the sample chain at once (as ``dcl-sym simulate --set``): both steps
    see the same chain, so they track alike (18.8 mm here: a 4 ms lag and wheels the
    controller is not told of)."""
    stages = ["timing.jitter=0.1", "timing.overrun_every=100", "actuators.lag=0.004",
              "actuators.deadband=0.3", "plant.r_left=0.306", "plant.r_right=0.297"]
    rms = [_run(simulator, "encoder_lag", "controller.name=paper_robust",
                f"controller.firmware='{firmware}'", *stages)[1] for firmware in ("", "f32")]
    _, nominal = _run(simulator, "encoder_lag", "controller.name=paper_robust")
    assert rms[1] == pytest.approx(rms[0], rel=0.01) and rms[0] > 3 * nominal
