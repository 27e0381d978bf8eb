"""The actuator stage: its C rule (saturation, deadband, rate limit, exact lag) through
ctypes, the C struct and its ctypes twin, and the compiled sampled loop under it."""

import ctypes
import math
from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.errors import LibraryError, ScenarioError
from dcl_sym.runtime.compiled import check_layout
from dcl_sym.sim.actuators import ActuatorModel, Actuators
from dcl_sym.sim.scenario_toml import with_overrides

from .sampled_cases import _CALM as SHORT  # 0.12 s at 1 kHz, constant disturbances


@pytest.fixture(scope="module")
def library(simulator):
    return simulator.library(SHORT.descriptor)


@pytest.mark.parametrize("settings, match", [
    ({"lag": -1e-3}, r"`actuators.lag` must be finite and >= 0 \[s\] \(0: none\), got -0.001"),
    ({"deadband": math.inf}, r"`actuators.deadband` must be finite .* got inf"),
    ({"rate_max": 0.0}, r"`actuators.rate_max` must be > 0 \[N m/s\] .* got 0.0"),
    ({"lag": "fast"}, r"`actuators.lag` must be a number, got 'fast'"),
])
def test_bad_actuators_are_refused_naming_the_key(settings, match):
    with pytest.raises(ScenarioError, match=match):
        Actuators(**settings)


def test_the_default_stage_is_the_saturation_alone(library):
    stage = ActuatorModel((10.0, math.inf), Actuators(), library)
    for command in ([3.0, -4.0], [25.0, -1e6], [-12.5, 7.0]):
        np.testing.assert_array_equal(stage.apply(1e-3, 1e-3, np.array(command)),
                                      np.clip(command, [-10.0, -math.inf], [10.0, math.inf]))


def test_the_deadband_is_a_dead_zone(library):
    stage = ActuatorModel((math.inf, math.inf), Actuators(deadband=0.3), library)
    np.testing.assert_allclose(stage.apply(0.0, 1e-3, np.array([0.2, -0.29])), [0.0, 0.0])
    np.testing.assert_allclose(stage.apply(1e-3, 1e-3, np.array([1.0, -2.0])), [0.7, -1.7])


def test_the_rate_limit_moves_the_set_point_by_rate_max_dt(library):
    stage = ActuatorModel((math.inf, math.inf), Actuators(rate_max=1000.0), library)
    assert stage.apply(0.0, 1e-3, np.array([5.0, -5.0])).tolist() == [0.0, 0.0]  # at rest
    np.testing.assert_allclose(stage.apply(1e-3, 1e-3, np.array([5.0, -5.0])), [1.0, -1.0])
    np.testing.assert_allclose(stage.apply(2e-3, 2e-3, np.array([5.0, 0.5])), [3.0, 0.5])


def test_the_lag_gives_its_exact_mean_over_the_interval(library):
    lag, h, u = 4e-3, 1e-3, np.array([10.0, -6.0])
    stage = ActuatorModel((math.inf, math.inf), Actuators(lag=lag), library)
    s = np.linspace(0.0, h, 20001)
    # from rest: tau(s) = u (1 - exp(-s / lag)); its mean by the trapezoid
    response = np.outer(1 - np.exp(-s / lag), u)
    mean = np.trapezoid(response, s, axis=0) / h
    np.testing.assert_allclose(stage.apply(0.0, h, u), mean, rtol=1e-9)
    # the next interval starts from the lag's output at h
    start = u * (1 - math.exp(-h / lag))
    response = u + np.outer(np.exp(-s / lag), start - u)
    np.testing.assert_allclose(stage.apply(h, h, u), np.trapezoid(response, s, axis=0) / h,
                               rtol=1e-9)


def test_the_c_structs_and_their_ctypes_twins_agree(library):
    from dcl_sym.runtime.compiled import _Controller, _SampledRun
    from dcl_sym.sim.actuators import _ActuatorState
    from dcl_sym.sim.sensors import _SensorState

    lib = ctypes.CDLL(str(library))
    for name, struct in (("dcl_actuators", _ActuatorState), ("dcl_sensors", _SensorState),
                         ("dcl_sampled_run", _SampledRun), ("dcl_controller", _Controller)):
        check_layout(lib, name, struct)

    fields = _ActuatorState._fields_

    def twin(changed):
        return type("Twin", (ctypes.Structure,), {"_fields_": changed})

    with pytest.raises(LibraryError, match="field 5 of `dcl_actuators` is `out` in the C but "
                                           "missing in its ctypes structure Twin"):
        check_layout(lib, "dcl_actuators", twin(fields[:-1]))
    # two fields of one type swapped: the same offsets and sizes, not the same fields
    swapped = [fields[0], fields[2], fields[1], *fields[3:]]
    with pytest.raises(LibraryError, match="field 1 of `dcl_actuators` is `deadband` in the C "
                                           "but `lag`"):
        check_layout(lib, "dcl_actuators", twin(swapped))
    # a float where the C has a double: alignment keeps every offset and the size
    narrow = [fields[0], ("deadband", ctypes.c_float), *fields[2:]]
    assert ctypes.sizeof(twin(narrow)) == ctypes.sizeof(_ActuatorState)
    with pytest.raises(LibraryError, match=r"`dcl_actuators.deadband` is 8 bytes at byte 16 "
                                           r"in the C but 4 bytes at byte 16"):
        check_layout(lib, "dcl_actuators", twin(narrow))
    # packed to 4 bytes: the same fields of the same sizes, the long after an int moved
    packed = type("Twin", (ctypes.Structure,), {"_pack_": 4, "_fields_": _SensorState._fields_})
    with pytest.raises(LibraryError, match=r"`dcl_sensors.n` is 8 bytes at byte (\d+) in the "
                                           r"C but 8 bytes at byte (?!\1)\d+ in its ctypes"):
        check_layout(lib, "dcl_sensors", packed)


def _interval_torques(result):
    """The torque applied over each sample interval (the first row of each)."""
    starts = [int(np.flatnonzero(result.t == s)[0]) for s in np.unique(
        np.minimum(np.arange(120) * 1e-3, SHORT.T))]
    return result.tau[starts]


def test_the_sampled_loop_applies_the_stage(simulator):
    base = SHORT.with_controller("kanayama_ct")  # the paper's inner loop has 0.2 ms of margin
    ideal = _interval_torques(simulator.run(base, record=False))
    lag, h = 4e-3, 1e-3
    lagged = _interval_torques(simulator.run(
        with_overrides(base, [f"actuators.lag={lag}"]), record=False))
    # the first command is the same (the same state at t = 0); the lag starts at rest
    np.testing.assert_allclose(lagged[0], ideal[0] * (1 - lag / h * (1 - math.exp(-h / lag))),
                               rtol=1e-12)
    limited = _interval_torques(simulator.run(
        with_overrides(base, ["actuators.rate_max=2000"]), record=False))
    assert np.all(np.abs(np.diff(limited, axis=0)) <= 2000 * 1e-3 * (1 + 1e-12))
    assert np.abs(np.diff(ideal, axis=0)).max() > 2.0  # the limit acts


def test_actuator_dynamics_need_a_sampled_controller():
    with pytest.raises(ScenarioError, match=r"`actuators.lag` = 0.004 need a sampled "
                                            r"controller: `simulation.controller_rate`"):
        with_overrides(replace(SHORT, controller_rate=0.0), ["actuators.lag=0.004"])
