"""paper_robust's margins against its compiled sampled simulation: predicted unstable
<=> diverges, on a grid of rates and lags; and the margins it was designed for."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dcl_sym
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.verify.margins import MarginOptions, delay_margin, sampled_loop

ROBUST = CONTROLLERS["paper_robust"]
FEW = MarginOptions(points=4)
#: On the reference, the velocity 1 cm/s off (the estimate starts at 0: it must converge).
ON_REFERENCE = ["initial.q_e=[0.0, 0.0, 0.0]", f"initial.nu=[{math.sqrt(1.25) + 0.01}, 0.0]"]


def _sampled_run(simulator, rate: float, delay: int):
    """paper_robust on the paper's scenario sampled at ``rate`` with ``delay`` samples of
    lag on q and nu (ideal sensors otherwise, as the margins model them), no disturbance,
    1.5 s from near the reference."""
    scenario = dcl_sym.with_overrides(dcl_sym.paper_scenario(), [
        "controller.name=paper_robust", f"simulation.controller_rate={rate}",
        f"sensors.delay={delay}", "simulation.T=1.5", "disturbance.left.steps=[]",
        "disturbance.right.steps=[]", "disturbance.left.base=0.0",
        "disturbance.right.base=0.0", *ON_REFERENCE])
    return simulator.run(scenario, record=False)


def test_the_delay_margin_is_three_times_the_sensor_delay_of_the_design():
    # designed for 1 kHz with one sample: (1 + 1) / 1000 s, times 3; the paper's: 0.197 ms
    margin = delay_margin(ROBUST, "nu", FEW)["seconds"]
    assert 6e-3 <= margin < 6.2e-3


@pytest.mark.slow
@pytest.mark.parametrize("rate, delay", [(1000, 1), (1000, 2), (500, 1), (250, 1),
                                         (250, 0), (250, 3), (150, 2)])
def test_prediction_agrees_with_the_sampled_simulation(simulator, rate, delay):
    predicted = sampled_loop(ROBUST, float(rate), delay, "both", FEW)["stable"]
    if predicted:
        run = _sampled_run(simulator, rate, delay)
        e_nu = np.linalg.norm(run.nu_c - run.nu, axis=1)
        assert np.max(e_nu[run.t > 1.0]) < 0.1
    else:
        with pytest.raises(dcl_sym.SimulationError, match="diverged"):
            _sampled_run(simulator, rate, delay)
    # stable at the rates and lags of its margin claims and at 250 Hz with one sample;
    # at 250 Hz without lag, with 3 samples, and at 150 Hz with 2, it is not
    assert predicted is ((rate, delay) in ((1000, 1), (1000, 2), (500, 1), (250, 1)))
