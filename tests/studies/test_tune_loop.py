"""The surrogate sampled loop of the refinement: its AD gradient, its delay buffer and
its noise model."""

import math

import casadi as ca
import numpy as np
import pytest

from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides
from dcl_sym.studies.tune_loop import measurement_noise, surrogate_cost
from dcl_sym.studies.tune_spec import Requirements

REQUIREMENTS = Requirements(transient=0.1, variation_weight=1e-3, effort_weight=1e-4)


def _scenario(*extra):
    return with_overrides(paper_scenario(), [
        "controller.name=kanayama_ct", "simulation.T=1.0", "simulation.controller_rate=500",
        "disturbance.left.steps=[]", "disturbance.right.steps=[[0.1, 0.5, 30.0]]",
        "actuators.tau_max=80.0", *extra])


def _cost(scenario, horizon=0.3):
    p = ca.MX.sym("p", 5 + len(scenario.descriptor.gain_names))
    J = surrogate_cost(scenario, p, REQUIREMENTS, horizon, seed=3)
    value = scenario.descriptor.param_vector(scenario.robot, scenario.gains)
    return ca.Function("J", [p], [J, ca.gradient(J, p)]), value


def test_the_gradient_by_ad_is_the_finite_difference():
    f, p = _cost(_scenario("sensors.delay=1", "sensors.nu_noise=[0.01, 0.02]"))
    J, grad = (np.array(v, dtype=float).ravel() for v in f(p))
    assert math.isfinite(J[0]) and J[0] > 0
    for k in (0, 5, 7):  # m (the controller's model), K_x, K_theta
        step = 1e-6 * max(1.0, abs(p[k]))
        up, down = p.copy(), p.copy()
        up[k] += step
        down[k] -= step
        fd = (float(f(up)[0]) - float(f(down)[0])) / (2 * step)
        assert grad[k] == pytest.approx(fd, rel=1e-4, abs=1e-9)


def test_a_measurement_delay_changes_the_run_and_the_plant_is_its_own():
    cost = {}
    for name, extra in (("ideal", ()), ("delay", ("sensors.delay=2",)),
                        ("heavier", ("plant.m=3.6",))):
        f, p = _cost(_scenario(*extra))
        cost[name] = float(f(p)[0])
    assert cost["delay"] != pytest.approx(cost["ideal"], rel=1e-6)
    assert cost["heavier"] != pytest.approx(cost["ideal"], rel=1e-6)


def test_encoder_quantization_enters_as_noise_of_its_variance():
    scenario = _scenario("sensors.encoder_ticks=1024")
    draws = measurement_noise(scenario, 20000, seed=0)
    tick = scenario.robot.r * 2 * math.pi / 1024 * 500  # m/s per tick per sample
    wheel = tick / math.sqrt(6)
    assert np.std(draws[:, 3]) == pytest.approx(wheel / math.sqrt(2), rel=0.03)
    assert np.std(draws[:, 4]) == pytest.approx(wheel / (math.sqrt(2) * 0.25), rel=0.03)
    assert not draws[:, 0:3].any()
    assert not measurement_noise(_scenario(), 10, seed=0).any()


def test_the_surrogate_has_the_sample_chains_stages_as_the_simulator(simulator):
    """The motors' lag, the timing's jitter and its overruns move the surrogate's error
    as they move the simulator's (kanayama_ct at 100 Hz, ideal sensors): with them the
    two agree to a tenth of what the stages change."""
    from dcl_sym.studies.compare_rows import run_row

    requirements = Requirements(transient=0.2, variation_weight=0.0, effort_weight=0.0)
    rms = {}
    for name, extra in (("none", ()), ("stages", ("actuators.lag=0.03", "timing.jitter=0.5",
                                                  "timing.overrun_every=2"))):
        scenario = with_overrides(_scenario(*extra), ["simulation.T=2.0",
                                                      "simulation.controller_rate=100",
                                                      "disturbance.right.steps=[]"])
        p = scenario.descriptor.param_vector(scenario.robot, scenario.gains)
        ours = float(surrogate_cost(scenario, ca.DM(p), requirements, 2.0, substeps=4))
        row, _ = run_row(simulator, scenario, 0.2, record=False)
        rms[name] = (ours, row["rms_position_error"])
    change = abs(rms["stages"][1] - rms["none"][1])
    assert change > 3e-3
    assert abs(rms["stages"][0] - rms["stages"][1]) < 0.1 * change
