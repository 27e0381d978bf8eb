"""The actuator's first-order lag in the loop models (dcl_sym.verify.loop_models) and
through them in the margins: a lag of 0 is the loop without one, bit for bit; a long lag
destabilizes a loop that is stable without it; the delay margin shrinks by about the
lag's phase at the crossing; the prediction agrees with the compiled loop's actuator
stage; the timing jitter's delay bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dcl_sym
from dcl_sym import CONTROLLERS
from dcl_sym.errors import MarginError
from dcl_sym.verify.delay_margin import delay_margin
from dcl_sym.verify.loop_models import loop_state_layout, step_map
from dcl_sym.verify.margins import (
    MarginOptions,
    continuous_loop,
    delay_requirement,
    sampled_loop,
)

ROBUST = CONTROLLERS["paper_robust"]
#: Two frozen points: enough for the lag's effect, fast.
TWO = MarginOptions(points=2)


def test_a_zero_lag_is_the_loop_without_one_bit_for_bit():
    # provenance: the same calls on main at d3a8698, before the lag existed
    assert sampled_loop(ROBUST, 1000.0, 1, "both", TWO)["spectral_radius"] \
        == 0.9989484055382217
    assert delay_margin(ROBUST, "nu", TWO)["seconds"] == 0.006118621727964967
    assert continuous_loop(ROBUST, TWO)["max_real_part"] == -1.0501447703633227
    assert step_map(ROBUST, "figure_eight", 1, 0, 8, 0.0).serialize() \
        == step_map(ROBUST, "figure_eight", 1, 0, 8).serialize()
    assert loop_state_layout(ROBUST, 0.0).width == 5 + len(ROBUST.state)
    assert loop_state_layout(ROBUST, 0.002)["tau_a"] == slice(5 + len(ROBUST.state),
                                                              7 + len(ROBUST.state))


def test_the_step_map_applies_the_lag_exactly_over_the_sample():
    """The torque held is the lag's mean over the sample and tau_a ends at the lag's
    value (dcl_actuators.c): moving tau_a moves the next tau_a by exp(-h/lag)."""
    lag, h = 0.004, 1e-3
    layout = loop_state_layout(ROBUST, lag)
    step = step_map(ROBUST, "figure_eight", 0, 0, 8, lag)
    J = np.array(step(10.0, h, np.zeros(layout.width), ROBUST.param_vector())[1])
    block = J[layout["tau_a"], layout["tau_a"]]
    assert block == pytest.approx(math.exp(-h / lag) * np.eye(2), abs=1e-15)


def test_a_long_lag_destabilizes_a_loop_stable_without_it():
    # two samples of velocity lag at 1 kHz: stable without actuator lag (claim
    # robust_1khz_lag2 proves it with the posture lagged too); a 10 ms lag is not
    assert sampled_loop(ROBUST, 1000.0, 2, "nu", TWO)["stable"]
    lagged = sampled_loop(ROBUST, 1000.0, 2, "nu", MarginOptions(points=2, actuator_lag=0.01))
    assert not lagged["stable"] and 1.001 < lagged["spectral_radius"] < 1.01


def test_the_delay_margin_shrinks_by_the_lags_phase():
    without = delay_margin(ROBUST, "nu", TWO)["seconds"]
    found = delay_margin(ROBUST, "nu", MarginOptions(points=2, actuator_lag=0.002))
    # a first-order lag of T_a adds the phase atan(w T_a) at the crossing w: a delay of
    # atan(w T_a) / w; the crossing itself moves a little (the lag's gain), so roughly
    phase_delay = math.atan(found["omega"] * 0.002) / found["omega"]
    assert found["seconds"] < without
    assert (without - found["seconds"]) / phase_delay == pytest.approx(1.0, abs=0.2)


def test_the_jitter_adds_a_delay_bound():
    found = delay_requirement(ROBUST, 1000.0, 1, "nu", 0.1, TWO)
    assert found["jitter_delay"] == pytest.approx(2 * 0.1e-3)  # (delay + 1) jitter T
    assert found["bound"] == pytest.approx(1.2e-3)
    assert found["margin"] == 0.006118621727964967 and found["holds"]
    with pytest.raises(MarginError, match=r"`jitter` must be a fraction of the period in "
                                          r"\[0, 1\), got 1.5"):
        delay_requirement(ROBUST, 1000.0, 1, "nu", 1.5, TWO)
    with pytest.raises(MarginError, match="`actuator_lag` must be a finite number >= 0 s"):
        MarginOptions(actuator_lag=-0.001)


@pytest.mark.slow
@pytest.mark.parametrize("lag", [0.002, 0.01])
def test_the_lag_prediction_agrees_with_the_compiled_actuator_stage(simulator, lag):
    """paper_robust at 1 kHz with two samples of q and nu lag (the simulator's sensor
    delay) and the compiled loop's actuator lag (dcl_actuators.c), 1.5 s from the
    reference with the velocity 1 cm/s off: stable as predicted with 2 ms, growing with
    10 ms (radius 1.0054 a sample: x3000 over the run)."""
    predicted = sampled_loop(ROBUST, 1000.0, 2, "both",
                             MarginOptions(points=4, actuator_lag=lag))["stable"]
    assert predicted is (lag == 0.002)
    scenario = dcl_sym.with_overrides(dcl_sym.paper_scenario(), [
        "controller.name=paper_robust", "simulation.controller_rate=1000",
        "sensors.delay=2", "simulation.T=1.5", f"actuators.lag={lag}",
        "disturbance.left.steps=[]", "disturbance.right.steps=[]",
        "disturbance.left.base=0.0", "disturbance.right.base=0.0",
        "initial.q_e=[0.0, 0.0, 0.0]", f"initial.nu=[{math.sqrt(1.25) + 0.01}, 0.0]"])
    try:
        run = simulator.run(scenario, record=False)
    except dcl_sym.SimulationError as error:  # diverged: only where predicted unstable
        assert not predicted, error
        return
    late = np.max(np.linalg.norm(run.nu_c - run.nu, axis=1)[run.t > 1.0])
    assert late < 0.1 if predicted else late > 1.0


def test_the_plant_rate_derived_once_is_the_derivation_at_every_call():
    import casadi as ca

    from dcl_sym.core.model import BODY_FRAME, plant_acceleration
    from dcl_sym.core.tracking import error_dynamics
    from dcl_sym.verify.loop_models import _plant_rate

    q_e, nu, tau, nu_r = (ca.SX.sym(n, k) for n, k in (("q", 3), ("w", 2), ("u", 2), ("r", 2)))
    called = _plant_rate(q_e, nu, tau, nu_r)
    derived = ca.vertcat(error_dynamics(q_e, nu, nu_r),
                         plant_acceleration(BODY_FRAME, nu, tau, ca.SX.zeros(2)))
    inputs = ca.symvar(ca.vertcat(called, derived))
    assert {s.name() for s in ca.symvar(called)} == {s.name() for s in inputs}
    point = np.random.default_rng(0).uniform(0.1, 1.0, len(inputs))
    one, two = (ca.Function("f", inputs, [e])(*point) for e in (called, derived))
    assert np.array_equal(np.array(one), np.array(two))  # the same operations: bit for bit
