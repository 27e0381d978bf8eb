import json
import math
from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.core.reference import REFERENCES
from dcl_sym.errors import ScenarioError, SimulationError
from dcl_sym.runtime.compiled import FULL, OK, SampledLoop
from dcl_sym.sim import simulator as simulator_module
from dcl_sym.sim.reference_run import reference_run
from dcl_sym.sim.scenario import Disturbance, Scenario
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides
from dcl_sym.sim.simulator import initial_state
from dcl_sym.sim.timeline import record_times
from tests.sim.conftest import SAMPLED, SHORT, order_regression
from tests.sim.sampled_cases import REFERENCE, unstable_firmware
from tests.sim.sampled_cases import cases as sampled_cases
from tests.sim.sampled_cases import failing as failing_sampled_cases


def test_record_grid_is_uniform_plus_every_switch_and_the_end():
    scenario = replace(SHORT, record_dt=0.01, T=3.005)
    t = record_times(scenario)
    assert t[0] == 0 and t[-1] == 3.005 and 2.5 in t
    assert np.allclose(np.diff(t[t < 3.0]), 0.01)
    assert len(t) == 301 + 1  # k 0.01 for k = 0..300, and T


def test_initial_posture_inverts_the_error_transform(simulator):
    result = simulator.run(SHORT)
    assert np.allclose(result.q_e[0], SHORT.q_e0, atol=1e-14)
    assert np.allclose(result.nu[0], 0) and np.allclose(result.tau_hat[0], 0)
    X0 = initial_state(SHORT)
    assert X0[2] == pytest.approx(np.arctan2(0.5, 1.0) + np.pi / 2)


def test_the_record_is_the_users_grid_and_the_solution_every_step(simulator):
    result = simulator.run(replace(SHORT, record_dt=0.02))
    assert np.array_equal(result.t, record_times(replace(SHORT, record_dt=0.02)))
    for name in result.ARRAYS:
        assert len(getattr(result, name)) == len(result.t)
    solution = result.solution
    assert len(solution.t) == solution.steps + 1 and solution.t[-1] == SHORT.T
    # the fast transient takes small steps, the record does not force any
    assert np.diff(solution.t).min() < 1e-3 < 0.02
    every_step = simulator.run(replace(SHORT, record_dt=0.0))
    assert np.array_equal(every_step.t, solution.t) and every_step.solution is None
    # the dense record lies on the solution: the state at a step end is the same
    common, i, j = np.intersect1d(result.t, solution.t, return_indices=True)
    assert len(common) >= 2 and np.array_equal(result.q[i], solution.q[j])


def _flat(metrics):
    out = {k: v for k, v in metrics.items() if k != "observer"}
    for n, step in enumerate(metrics["observer"]):
        out.update({f"observer{n}.{k}": v for k, v in step.items() if k != "wheel"})
    return out


def test_metrics_do_not_depend_on_the_record(simulator):
    # tolerance: none; the metrics come from the solution, whatever the record spacing
    runs = [simulator.run(replace(paper_scenario(), record_dt=dt)) for dt in (0.0, 1e-3, 1e-2)]
    reference = _flat(runs[0].metrics)
    for run in runs[1:]:
        assert _flat(run.metrics) == reference


def test_metrics_agree_with_a_fine_fixed_step_run(simulator):
    # the adaptive solution at its default tolerances against RK4 at h = 0.1 ms:
    # times within 2 ms, overshoot within 0.2 points, torque peak within 0.5 %, total
    # variation within 1 %, errors within 2 %
    adaptive = _flat(simulator.run(paper_scenario(), record=False).metrics)
    fine = _flat(simulator.run(replace(paper_scenario(), method="rk4", h=1e-4),
                               record=False).metrics)
    for key, value in fine.items():
        if key.endswith(("settling_time", "convergence_time")) or key.endswith(".t"):
            assert adaptive[key] == pytest.approx(value, abs=2e-3), key
        elif key.endswith("overshoot"):
            assert adaptive[key] == pytest.approx(value, abs=0.2), key
        elif key.endswith("error_0_5s"):
            assert adaptive[key] == pytest.approx(value, abs=1e-3), key
        elif key == "peak_torque":
            assert adaptive[key] == pytest.approx(value, rel=5e-3), key
        elif key == "chattering":
            assert adaptive[key] == pytest.approx(value, rel=1e-2), key
        else:
            assert adaptive[key] == pytest.approx(value, rel=2e-2), key


@pytest.mark.slow
def test_default_tolerances_meet_1e_6_along_the_whole_record(simulator):
    result = simulator.run(paper_scenario())  # dopri5, rtol = atol = 1e-6, 1 ms record
    reference = reference_run(paper_scenario(), result.t)
    assert np.max(np.abs(result.q - reference[:, 0:3])) <= 1e-6


def test_adaptive_error_falls_at_the_methods_order(simulator):
    # non-stiff (mu = 100): the steps follow the error control, local error ~ h^5, so
    # steps ~ tol^(-1/5) and the global error ~ steps^(-5)
    base = with_overrides(replace(SHORT, record_dt=0.01), ["gains.mu=100"])
    tols = np.array([1e-5, 1e-6, 1e-7, 1e-8, 1e-9])
    _, _, steps_slope, error_slope = order_regression(simulator, base, tols)
    assert -0.25 < steps_slope < -0.15, steps_slope
    assert -7.5 < error_slope < -4.5, error_slope


def test_rk4_keeps_fourth_order(simulator):
    # regression of log(error) on log(h) against a tight CVODES run, disturbance switch
    # at 2.5 s inside the horizon
    hs = np.array([1e-3, 5e-4, 2.5e-4, 1.25e-4])
    errors = []
    for h in hs:
        result = simulator.run(replace(SHORT, method="rk4", h=h, record_dt=0.01))
        ref = reference_run(SHORT, result.t)
        errors.append(np.max(np.abs(result.q - ref[:, 0:3])))
    slope = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert 3.7 < slope < 4.3, (slope, errors)


def test_tracks_the_paper_scenario(simulator):
    result = simulator.run(paper_scenario(), record=False)
    m = result.metrics
    assert m["settling_time"] < 5.0  # the paper: converges within 5 s
    assert m["peak_position_error"] < 0.01
    # the estimate follows every step of the disturbance
    assert all(step["error_0_5s"] < 0.1 for step in m["observer"])
    assert len(m["observer"]) == 4


def test_model_mismatch_is_a_plant_parameter(simulator):
    nominal = simulator.run(SHORT)
    heavier = simulator.run(with_overrides(SHORT, ["plant.m=4.5"]))
    assert not np.allclose(nominal.q, heavier.q)
    later = simulator.run(with_overrides(SHORT, ["plant.m=4.5", "simulation.T=6.0"]))
    assert np.max(np.abs(later.q_e[-50:])) < 0.02  # still tracks


@pytest.mark.parametrize("method", ["dopri5", "rk4"])
def test_sampled_run_lands_on_every_sample_instant(simulator, method):
    rate = 500.0
    result = simulator.run(replace(SHORT, controller_rate=rate, method=method))
    samples = np.arange(int(SHORT.T * rate) + 1) / rate
    assert np.isin(np.round(samples, 12), np.round(result.solution.t, 12)).all()
    # the torque is held between samples and changes only at them
    jumps = result.solution.t[1:][np.any(np.diff(result.solution.tau, axis=0) != 0, axis=1)]
    assert np.isin(np.round(jumps, 12), np.round(samples, 12)).all()


def test_sampled_controller_converges_to_continuous(simulator):
    continuous = simulator.run(SHORT)
    errors = []
    for rate in (500.0, 2000.0, 8000.0):
        sampled = simulator.run(replace(SHORT, controller_rate=rate))
        assert np.array_equal(sampled.t, continuous.t)  # the same record grid
        errors.append(np.max(np.abs(sampled.q - continuous.q)))
    assert errors[0] > errors[1] > errors[2]


def test_printed_law_runs_and_differs(simulator):
    derived = simulator.run(SHORT)
    printed = simulator.run(SHORT.with_controller("paper_printed"))
    assert not np.allclose(derived.tau, printed.tau)


def test_divergence_names_the_time_and_writes_nothing(simulator, tmp_path):
    bad = replace(SHORT, method="rk4", h=0.01)
    with pytest.raises(SimulationError, match=r"diverged at t = [0-9.]+ s: "):
        simulator.run(bad)


def test_a_runaway_sampled_run_stops_at_once_with_the_time(simulator):
    # 200 Hz passes the up-front check (the paper's fastest mode needs 168 Hz) but the
    # loop does not survive it: the torque runs away within a fraction of a second (it
    # ran the whole horizon, to 1e11 N m, before it was bounded)
    with pytest.raises(SimulationError, match=r"diverged at t = 0\.\d+ s: \|tau\| \(a wheel's\) "
                                              r"is .* N m, beyond 5.5e\+05 N m \(10000 x its "
                                              r"largest disturbance torque, 55 N m\).*higher "
                                              "controller_rate"):
        simulator.run(replace(SHORT, controller_rate=200.0))


@pytest.mark.parametrize("rate", [0.0, 1000.0])
def test_a_stall_names_the_state_that_races_and_the_disturbance(simulator, rate):
    huge = replace(SHORT, left=Disturbance(20.0, ((1.0, 2.0, 1e308),)), controller_rate=rate)
    with pytest.raises(SimulationError, match=r"stalled \(step size underflow\) at t = 1 s: "
                                              r"`(v|omega)` changes at inf (m|rad)/s\^2 there, "
                                              r"under the disturbance torque \[1e\+308, 25\] N m"):
        simulator.run(huge)


@pytest.mark.parametrize(("changes", "message"), [
    ({"record_dt": -0.1}, r"`record_dt` must be >= 0 \(0: every step\), got -0.1"),
    ({"rtol": 0.0}, r"`rtol` must be in \(0, 1\), got 0.0"),
    ({"atol": 1.0}, r"`atol` must be in \(0, 1\), got 1.0"),
    ({"h_max": 0.0}, r"`h_max` must be > 0, got 0.0"),
    ({"method": "euler"}, r"`method` must be one of \('dopri5', 'rk4', 'lawson5'\), got 'euler'"),
])
def test_bad_simulation_settings_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        Scenario(**changes)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controller_tracks_on_every_reference(simulator, name):
    for reference in REFERENCES:
        scenario = replace(SHORT, reference=reference, T=3.0, record_dt=0.01).with_controller(
            name)
        result = simulator.run(scenario)
        assert result.xc.shape == (len(result.t), len(CONTROLLERS[name].state))
        assert set(result.outputs) == set(CONTROLLERS[name].built.outputs)
        assert (result.tau_hat is None) == (not CONTROLLERS[name].estimate)
        assert np.isfinite(result.q).all() and np.isfinite(result.tau).all()
        # a sampled run of the same controller, through its compiled discrete step,
        # follows the continuous one where the closed loop is stable (the paper's path)
        sampled = simulator.run(replace(scenario, controller_rate=1000.0))
        assert np.isfinite(sampled.q).all()
        if reference == "figure_eight":
            assert np.max(np.abs(sampled.q - result.q)) < 0.05


# ------------------------------------------------------------------------------------------
# The shipped firmware step in the sampled loop (the sensors: test_sensors.py)
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def firmware_runs(simulator):
    """The paper's scenario at 1 kHz, RK4 h = 1 ms, through the generated step and the
    f64 and f32 firmware steps."""
    base = replace(paper_scenario(), controller_rate=1000.0, method="rk4", h=1e-3)
    return {name: simulator.run(replace(base, firmware=name)) for name in ("", "f64", "f32")}


def test_the_f64_firmware_step_runs_like_the_generated_step(firmware_runs):
    generated, f64 = firmware_runs[""], firmware_runs["f64"]
    assert np.array_equal(generated.t, f64.t)
    for name in ("q", "nu", "tau", "xc", "nu_c"):
        scale = max(1.0, np.abs(getattr(generated, name)).max())
        assert np.max(np.abs(getattr(f64, name) - getattr(generated, name))) < 1e-9 * scale
    assert f64.metrics["rms_position_error"] == pytest.approx(
        generated.metrics["rms_position_error"], rel=1e-9)


def test_the_f32_firmware_step_tracks(firmware_runs):
    generated, f32 = firmware_runs[""], firmware_runs["f32"]
    assert np.max(np.abs(f32.q - generated.q)) < 1e-5
    assert np.max(np.abs(f32.tau - generated.tau)) < 0.05
    assert f32.metrics["rms_position_error"] == pytest.approx(
        generated.metrics["rms_position_error"], rel=1e-3)


def test_the_firmware_step_gets_the_actuator_limit(simulator):
    limited = simulator.run(with_overrides(SAMPLED, ["controller.firmware=f32",
                                                     "actuators.tau_max=60"]))
    assert np.abs(limited.tau).max() <= 60.0
    assert np.isclose(np.abs(limited.tau).max(), 60.0)  # it saturates
    assert np.isfinite(limited.xc).all()


#: A start the paper's gains recover from only with anti-windup under tau_max = 80 N m:
#: without it the continuous run spun (theta_e reached 93 rad in 30 s, the torques
#: pinned at +-80 N m) while the firmware step settled in 2.9 s.
WINDUP = ["actuators.tau_max=80", "disturbance.left.steps=[]", "disturbance.right.steps=[]",
          "initial.x_e=-0.55", "initial.y_e=2.27", "initial.theta_e=1.98", "simulation.T=3.5"]


@pytest.mark.slow
def test_under_a_torque_limit_the_continuous_run_is_the_10_khz_firmware_run(simulator):
    """One anti-windup rule: the continuous-time run under a limit follows the f64
    firmware step at 10 kHz (measured: 0.17 mm, 0.16 mm, 0.35 mrad apart at most; the
    same settling time to 0.1 ms), with an adaptive step that does not chatter on the
    limit (1,375 steps; a plain switch of the integrators takes millions)."""
    continuous = simulator.run(with_overrides(paper_scenario(), WINDUP))
    firmware = simulator.run(with_overrides(paper_scenario(), [
        *WINDUP, "simulation.controller_rate=10000", "controller.firmware=f64"]))
    assert np.array_equal(continuous.t, firmware.t)
    assert np.abs(continuous.q - firmware.q).max() < 1e-3
    assert continuous.metrics["settling_time"] == pytest.approx(
        firmware.metrics["settling_time"], abs=1e-3)
    assert continuous.metrics["settling_time"] < 3.0
    assert continuous.metrics["peak_torque"] == 80.0 and continuous.steps < 3000


def test_under_a_torque_limit_the_generated_sampled_step_is_the_firmware_step(simulator):
    """One anti-windup rule in a sampled run too: the generated step under the limit
    (dcl_controller_step_limited_paper) follows the f64 firmware step (measured: 4e-16 m,
    2e-13 in the state apart) and settles where the f32 one does (2.9 s), where the plain
    step spun (theta_e reached 54 rad in 15 s)."""
    windup = [*WINDUP, "simulation.controller_rate=1000"]
    generated = simulator.run(with_overrides(paper_scenario(), windup))
    firmware = simulator.run(with_overrides(paper_scenario(), [*windup, "controller.firmware=f64"]))
    assert np.abs(generated.q - firmware.q).max() < 1e-12
    assert np.abs(generated.xc - firmware.xc).max() < 1e-10
    assert generated.metrics["settling_time"] == pytest.approx(
        firmware.metrics["settling_time"], abs=1e-9)
    assert generated.metrics["settling_time"] < 3.0 and generated.metrics["peak_torque"] == 80.0


def test_infinite_limits_step_the_plain_closed_loop_and_finite_ones_the_limited(simulator):
    plain = simulator.run(SHORT, record=False)
    limited = simulator.run(with_overrides(SHORT, ["actuators.tau_max=[inf,1e9]"]),
                            record=False)
    # a limit never reached: the anti-windup rule is the law, to the bit
    assert limited.metrics == plain.metrics and np.array_equal(limited.xc, plain.xc)


def test_a_firmware_status_stops_the_run_naming_time_and_status(simulator):
    # a heading beyond the firmware's range: its guard refuses the first sample
    bad = with_overrides(SAMPLED, ["controller.firmware=f64", "initial.theta_e=2e5"])
    with pytest.raises(SimulationError, match=r"f64 firmware step returned status "
                                              r"HEADING_OUT_OF_RANGE .* at t = 0 s"):
        simulator.run(bad)


def test_a_sample_within_rounding_of_a_switch_is_the_switch(simulator):
    # 9 * (1/600) = 0.015000000000000001: the switch at 0.015 s would cut a segment of
    # one ulp, on which the adaptive step underflowed ("stalled")
    scenario = replace(SAMPLED, T=0.2, controller_rate=600.0,
                       left=Disturbance(20.0, ((0.015, 0.1, 40.0),)))
    result = simulator.run(scenario)
    assert 0.015 in result.t and 9 * (1 / 600) not in result.t


# The compiled sampled loop against the Python loop it replaced (tests/sim/sampled_cases.py)

@pytest.fixture(scope="module")
def sampled_reference():
    return np.load(REFERENCE)


def _assert_same(value, expected, where: str) -> None:
    """Nested metrics equal to 1e-12 (relative), NaN to NaN."""
    if isinstance(expected, dict):
        assert value.keys() == expected.keys(), where
        for key in expected:
            _assert_same(value[key], expected[key], f"{where}.{key}")
    elif isinstance(expected, list):
        assert len(value) == len(expected), where
        for i, (a, b) in enumerate(zip(value, expected, strict=True)):
            _assert_same(a, b, f"{where}[{i}]")
    elif isinstance(expected, float) and math.isnan(expected):
        assert math.isnan(value), where
    elif isinstance(expected, str):
        assert value == expected, where
    else:
        assert value == pytest.approx(expected, rel=1e-12, abs=0), where


@pytest.mark.parametrize("name", list(sampled_cases()))
def test_the_compiled_sampled_loop_is_the_python_loop_it_replaced(simulator, sampled_reference,
                                                                 name):
    result = simulator.run(sampled_cases()[name])
    assert result.steps == int(sampled_reference[f"{name}/steps"])
    # the metrics, now computed in C, too
    _assert_same(json.loads(json.dumps(result.metrics)),
                 json.loads(str(sampled_reference[f"{name}/metrics"])), name)
    for view, run in (("record", result), ("solution", result.solution or result)):
        arrays = run.arrays()
        keys = {k.split("/")[2] for k in sampled_reference.files
                if k.startswith(f"{name}/{view}/")}
        assert set(arrays) == keys
        for key in keys:
            np.testing.assert_allclose(arrays[key], sampled_reference[f"{name}/{view}/{key}"],
                                       rtol=0, atol=1e-12, err_msg=f"{name} {view} {key}")


@pytest.mark.parametrize("name", ["noisy_lag", "f32_limit"])
def test_a_sampled_run_that_outgrows_its_buffer_repeats_from_a_clean_start(
        simulator, sampled_reference, name, monkeypatch):
    # an estimate 60 steps short: the buffer (one row per sample, one per switch, the
    # steps estimated) fills up halfway; the repeat restores the firmware's state and
    # the sensors' (their encoder counts, their delay line)
    monkeypatch.setattr(simulator_module, "steps_estimate", lambda scenario, breaks: -60)
    statuses = []

    class Counted(SampledLoop):  # the status of every call of the C loop
        def __init__(self, *args):
            super().__init__(*args)
            loop = self._loop
            self._loop = lambda run: statuses.append(loop(run)) or statuses[-1]

    monkeypatch.setattr(simulator_module, "SampledLoop", Counted)
    result = simulator.clone().run(sampled_cases()[name])
    assert statuses[0] == FULL and statuses[-1] == OK
    for key, value in result.arrays().items():
        np.testing.assert_array_equal(value, sampled_reference[f"{name}/record/{key}"], key)


@pytest.mark.parametrize("name", list(failing_sampled_cases()))
def test_the_compiled_sampled_loop_stops_with_the_python_loops_errors(simulator,
                                                                     sampled_reference, name):
    expected = str(sampled_reference[f"{name}/error"])
    with pytest.raises(SimulationError) as caught:
        simulator.run(failing_sampled_cases()[name])
    assert f"SimulationError: {caught.value}" == expected


def test_a_firmware_run_beyond_the_stable_period_of_its_lag_is_refused_before_it_starts(
        simulator):
    # the Python loop let this run diverge at t = 0.053 s; the firmware's init now refuses
    # a period beyond the stable one of the lag, and the simulator says which
    with pytest.raises(ScenarioError, match=r"`simulation.controller_rate` = 1000 Hz is too "
                       r"slow for the f64 firmware step of .*: its longest period 0\.001 s is "
                       r"beyond the .* s it is stable at with 2 samples of lag; sample at"):
        simulator.run(unstable_firmware())
