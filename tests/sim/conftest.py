"""Scenarios shared by the simulation tests."""

from dataclasses import replace

import numpy as np

from dcl_sym.sim.reference_run import reference_run
from dcl_sym.sim.scenario import Disturbance
from dcl_sym.sim.scenario_toml import paper_scenario

# 3 s of the paper's scenario, the left step moved inside the horizon
SHORT = replace(paper_scenario(), T=3.0, left=Disturbance(20.0, ((1.0, 2.0, 40.0),)))

# 1 s of the paper's scenario at 1 kHz, constant disturbances, every step recorded
SAMPLED = replace(paper_scenario(), T=1.0, left=Disturbance(20.0), right=Disturbance(25.0),
                  controller_rate=1000.0, record_dt=0.0)


def order_regression(simulator, base, tols):
    """Runs of ``base`` at each tolerance (rtol = atol) against the CVODES reference: the
    max posture errors, the steps, and the slopes of log(steps) on log(tol) and of
    log(error) on log(steps); the errors must fall with the tolerance."""
    runs = [simulator.run(replace(base, rtol=tol, atol=tol)) for tol in tols]
    reference = reference_run(base, runs[0].t)
    errors = [np.max(np.abs(r.q - reference[:, 0:3])) for r in runs]
    steps = [r.steps for r in runs]
    assert all(a > b for a, b in zip(errors, errors[1:], strict=False)), errors
    steps_slope = np.polyfit(np.log(tols), np.log(steps), 1)[0]
    error_slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    return errors, steps, steps_slope, error_slope
