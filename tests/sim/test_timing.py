"""The timing stage: jittered sample instants, overruns, and the sampled loop under
them."""

from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.errors import ScenarioError
from dcl_sym.sim.scenario_toml import with_overrides
from dcl_sym.sim.timeline import sample_times
from dcl_sym.sim.timing import Timing, jittered_instants, skipped

from .sampled_cases import _CALM as SHORT  # 0.12 s at 1 kHz, constant disturbances


@pytest.mark.parametrize("settings, match", [
    ({"jitter": 1.0}, r"`timing.jitter` must be a fraction of the period in \[0, 1\), got 1.0"),
    ({"jitter": -0.1}, r"`timing.jitter` must be .* got -0.1"),
    ({"jitter": True}, r"`timing.jitter` must be .* got True"),
    ({"overrun_every": 1}, r"`timing.overrun_every` must be 0 .* or >= 2 .* got 1"),
    ({"overrun_every": 2.5}, r"`timing.overrun_every` must be a whole number >= 0, got 2.5"),
    ({"seed": -1}, r"`timing.seed` must be a whole number >= 0, got -1"),
])
def test_bad_timing_is_refused_naming_the_key(settings, match):
    with pytest.raises(ScenarioError, match=match):
        Timing(**settings)


def test_jittered_periods_are_within_the_fraction_seeded_and_end_at_T():
    timing = Timing(jitter=0.1, seed=3)
    instants = jittered_instants(timing, 1e-3, 0.5)
    periods = np.diff(instants)
    assert instants[0] == 0.0 and instants[-1] == 0.5
    assert np.all(periods[:-1] >= 0.9e-3) and np.all(periods[:-1] <= 1.1e-3)
    assert 0 < periods[-1] <= 1.1e-3
    assert periods.std() > 0.04e-3  # uniform on +-10 %: about 0.058 ms
    np.testing.assert_array_equal(instants, jittered_instants(timing, 1e-3, 0.5))
    assert not np.array_equal(instants[:10], jittered_instants(Timing(0.1, seed=4), 1e-3,
                                                               0.5)[:10])


def test_nominal_timing_keeps_the_instants_k_over_rate():
    assert np.array_equal(sample_times(SHORT), np.minimum(np.arange(121) * 1e-3, 0.12))
    jittered = sample_times(with_overrides(SHORT, ["timing.jitter=0.2"]))
    assert jittered[-1] == 0.12 and not np.allclose(jittered[1:11], np.arange(1, 11) * 1e-3)


def test_every_nth_step_overruns():
    assert skipped(Timing(), 10) is None
    assert np.flatnonzero(skipped(Timing(overrun_every=4), 12)).tolist() == [3, 7, 11]


def test_an_overrun_holds_the_torque_and_the_controller_state(simulator):
    result = simulator.run(with_overrides(SHORT, ["timing.overrun_every=5"]), record=False)
    nominal = simulator.run(SHORT, record=False)
    t, tau, xc = result.t, result.tau, result.xc
    samples = np.arange(120) * 1e-3
    starts = [int(np.flatnonzero(np.isclose(t, s))[0]) for s in samples]
    rows_tau, rows_xc = tau[starts], xc[starts]
    for k in range(4, 120, 5):  # held over the overrun sample k
        np.testing.assert_array_equal(rows_tau[k], rows_tau[k - 1])
        np.testing.assert_array_equal(rows_xc[k], rows_xc[k - 1])
    # before the first overrun the run is the nominal one, after it no longer
    np.testing.assert_array_equal(rows_tau[:4], nominal.tau[starts[:4]])
    assert not np.array_equal(rows_tau[5], nominal.tau[starts[5]])


def test_timing_needs_a_sampled_controller():
    with pytest.raises(ScenarioError, match=r"`timing.jitter` = 0.1 need a sampled controller:"
                                            r" `simulation.controller_rate` must be > 0"):
        with_overrides(replace(SHORT, controller_rate=0.0), ["timing.jitter=0.1"])
