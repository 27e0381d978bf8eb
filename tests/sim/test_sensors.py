"""Tests for :mod:`dcl_sym.sim.sensors`: what the sampled controller step measures
(noise, a delay, quantized encoders), through sampled runs."""

from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.sim.scenario import Sensors
from dcl_sym.sim.scenario_toml import with_overrides
from tests.sim.conftest import SAMPLED


def _at_samples(result, rate):
    """Row of the solution at each sample instant k / rate (its held values are those
    the step computed at that sample)."""
    samples = np.arange(round(result.t[-1] * rate)) / rate
    rows = np.searchsorted(np.round(result.t, 12), np.round(samples, 12))
    assert np.allclose(result.t[rows], samples, atol=1e-12)
    return rows


def test_ideal_sensors_leave_the_sampled_run_bit_identical(simulator):
    default = simulator.run(SAMPLED)
    ideal = simulator.run(replace(SAMPLED, sensors=Sensors(seed=7), firmware=""))
    assert "q_meas" not in default.outputs
    for name, value in default.arrays().items():
        assert np.array_equal(value, ideal.arrays()[name]), name


def test_noise_with_a_seed_is_reproducible_and_changes_the_run(simulator):
    noisy = with_overrides(SAMPLED, ["sensors.q_noise=[0.001, 0.001, 0.002]",
                                     "sensors.nu_noise=[0.01, 0.02]", "sensors.seed=3"])
    a, b = simulator.run(noisy), simulator.run(noisy)
    for name, value in a.arrays().items():
        assert np.array_equal(value, b.arrays()[name]), name
    other = simulator.run(with_overrides(noisy, ["sensors.seed=4"]))
    clean = simulator.run(SAMPLED)
    assert not np.array_equal(a.tau, other.tau) and not np.array_equal(a.tau, clean.tau)
    # the measurement is the truth plus white noise of the given deviations
    rows = _at_samples(a, 1000.0)
    error = np.column_stack([a.outputs["q_meas"][rows] - a.q[rows],
                             a.outputs["nu_meas"][rows] - a.nu[rows]])
    sigma = np.array([0.001, 0.001, 0.002, 0.01, 0.02])
    assert np.allclose(error.std(axis=0), sigma, rtol=0.1)
    assert np.all(np.abs(error.mean(axis=0)) < 4 * sigma / np.sqrt(len(rows)))
    assert np.max(np.abs(a.q - clean.q)) < 0.01  # still tracks like the clean run


@pytest.mark.parametrize("delay", [1, 3])
def test_the_delay_shifts_the_measurements_by_whole_samples(simulator, delay):
    # with Kanayama's law: the paper's gains do not survive a delay (README; at 4 kHz and
    # 3 samples its torque passes 1e5 N m within 0.1 s, a run the simulator now stops)
    rate = 1000.0
    result = simulator.run(with_overrides(replace(SAMPLED, T=0.1, controller_rate=rate),
                                          ["controller.name=kanayama_ct",
                                           f"sensors.delay={delay}"]))
    rows = _at_samples(result, rate)
    measured = np.column_stack([result.outputs["q_meas"], result.outputs["nu_meas"]])[rows]
    truth = np.column_stack([result.q, result.nu])[rows]
    assert np.array_equal(measured[delay:], truth[:-delay])
    assert np.array_equal(measured[:delay], np.repeat(truth[:1], delay, axis=0))


def test_encoders_measure_nu_on_the_quantized_grid(simulator):
    ticks, rate = 64, 1000.0
    scenario = with_overrides(replace(SAMPLED, T=0.5).with_controller("kanayama_ct"),
                              [f"sensors.encoder_ticks={ticks}"])
    result = simulator.run(scenario)
    rows = _at_samples(result, rate)
    v, omega = result.outputs["nu_meas"][rows].T
    R, r = scenario.robot.R, scenario.robot.r
    wheel = np.column_stack([(v - R * omega) / r, (v + R * omega) / r])
    counts = wheel / (2 * np.pi / ticks * rate)  # ticks per sample
    assert np.allclose(counts, np.round(counts), atol=1e-9)
    assert np.all(counts[0] == 0)  # no earlier count at the first sample
    assert len(np.unique(counts)) > 2  # the wheels turned
    # the counts add up to the wheel angles of the true motion, to within a tick
    travel = np.concatenate([[0], np.cumsum(np.diff(result.t) * (result.nu[1:, 0]
                                                                  + result.nu[:-1, 0]) / 2)])
    turn = result.q[:, 2] - result.q[0, 2]
    phi = np.column_stack([travel - R * turn, travel + R * turn])[rows[-1]] / r
    assert np.all(np.abs(counts.sum(axis=0) - phi / (2 * np.pi / ticks)) <= 1 + 1e-9)
