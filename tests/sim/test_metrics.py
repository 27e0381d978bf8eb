import math
from types import SimpleNamespace

import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.sim.metrics import (
    chattering_index,
    compute_metrics,
    heading_branch,
    held_fraction,
    limit_fraction,
    observer_steps,
    settling_time,
    slip_metrics,
)

t = np.linspace(0, 10, 1001)


def test_settling_time_is_the_last_exit_from_the_band():
    q_e = np.zeros((len(t), 3))
    q_e[:, 0] = 0.5 * np.exp(-t)  # below 0.01 after ln(50) = 3.91 s
    assert settling_time(t, q_e, 0.01) == pytest.approx(np.log(50), abs=0.011)
    q_e[-1, 2] = 1.0  # leaves the band at the end: never settles
    assert math.isnan(settling_time(t, q_e, 0.01))


def test_observer_convergence_and_overshoot():
    tau_d = np.where(t >= 2.0, 30.0, 10.0)[:, None].repeat(2, axis=1)
    tau_d[:, 1] = 5.0
    # estimate: first-order approach with 20 % overshoot shape
    s = np.clip(t - 2.0, 0, None)
    estimate = 10 + 20 * (1 - np.exp(-3 * s) * np.cos(4 * s))
    estimate[t < 2.0] = 10.0
    tau_hat = np.column_stack([estimate, np.full(len(t), 5.0)])
    (step,) = observer_steps(t, tau_d, tau_hat)
    assert step["wheel"] == "left" and step["height"] == 20.0
    peak = np.max(estimate) - 30.0
    assert step["overshoot"] == pytest.approx(peak / 20 * 100, rel=1e-6)
    assert 0.5 < step["convergence_time"] < 1.5
    assert step["error_0_5s"] == pytest.approx(abs(estimate[250] - 30.0), rel=1e-6)


def test_chattering_is_the_total_variation_per_second():
    smooth = np.column_stack([np.sin(t), np.cos(t)])
    # the integral of |d/dt sin| + |d/dt cos| over [0, 10], per second
    exact = (np.abs(np.cos(t)) + np.abs(np.sin(t))).mean()
    assert chattering_index(t, smooth) == pytest.approx(exact, rel=1e-3)
    # sampling-independent once the samples resolve the torque
    coarse = t[::10]
    assert chattering_index(coarse, smooth[::10]) == pytest.approx(exact, rel=1e-2)
    switching = smooth + 0.5 * (-1.0) ** np.arange(len(t))[:, None]  # flips every sample
    assert chattering_index(t, switching) > 50 * chattering_index(t, smooth)


def test_settling_time_interpolates_the_band_crossing():
    fine = np.linspace(0, 10, 100_001)
    q_e = np.zeros((len(fine), 3))
    q_e[:, 1] = 0.5 * np.exp(-fine)
    exact = np.log(50)
    assert settling_time(fine[::1000], q_e[::1000], 0.01) == pytest.approx(exact, abs=2e-3)
    assert settling_time(fine, q_e, 0.01) == pytest.approx(exact, abs=1e-6)


def test_compute_metrics_keys():
    result = SimpleNamespace(t=t, q_e=np.zeros((len(t), 3)), tau=np.ones((len(t), 2)),
                             tau_d=np.zeros((len(t), 2)), tau_hat=np.zeros((len(t), 2)))
    m = compute_metrics(result)
    assert m["settling_time"] == 0.0 and m["peak_torque"] == 1.0 and m["observer"] == []


@pytest.mark.parametrize("controller, turns", [("paper", 2), ("kanayama_ct", 1)])
def test_the_heading_error_is_taken_on_the_branch_the_run_converges_to(controller, turns):
    # a run that tracks perfectly from theta_e = 7: its heading error ends at 4 pi (the
    # paper's half-angle laws are 4 pi periodic; Kanayama's 2 pi periodic, ending at 2 pi)
    period = 2 * math.pi * turns
    q_e = np.zeros((len(t), 3))
    q_e[:, 2] = period + (7.0 - period) * np.exp(-2 * t)
    scenario = SimpleNamespace(descriptor=CONTROLLERS[controller])
    result = SimpleNamespace(t=t, q_e=q_e, tau=np.ones((len(t), 2)), tau_d=np.zeros((len(t), 2)),
                             tau_hat=None, scenario=scenario)
    m = compute_metrics(result)
    band_exit = math.log(abs(7.0 - period) / 0.01) / 2
    assert m["settling_time"] == pytest.approx(band_exit, abs=0.011)
    assert m["peak_heading_error"] < 0.01 and m["rms_heading_error"] < 0.01
    assert np.array_equal(heading_branch(q_e, period)[:, 2], q_e[:, 2] - period)
    # as given without a scenario: then it never settles
    del result.scenario
    assert math.isnan(compute_metrics(result)["settling_time"])


def test_slip_metrics_peaks_and_the_time_a_wheel_slips():
    times = np.linspace(0.0, 1.0, 1001)
    slip = np.zeros((len(times), 3))
    slip[(times >= 0.2) & (times < 0.5), 1] = 0.05  # the right wheel spins for 0.3 s
    slip[:, 2] = 0.004 * np.sin(times)              # sideways creep below the threshold
    m = slip_metrics(times, slip)
    assert m["peak_wheel_slip"] == 0.05
    assert m["peak_side_slip"] == pytest.approx(0.004 * np.sin(1.0))
    assert m["slip_time"] == pytest.approx(0.3, abs=1.5e-3)


def test_limit_fraction_is_the_share_of_time_a_wheel_is_at_its_limit():
    times = np.linspace(0.0, 1.0, 11)  # ten intervals of 0.1 s
    tau = np.zeros((11, 2))
    tau[2:4, 0] = 3.0  # the left wheel at +3 on two intervals
    tau[6, 1] = -2.0  # the right at -2 (its limit) on one
    tau[8, 1] = -1.9  # inside its limit
    assert limit_fraction(times, tau, (3.0, 2.0)) == pytest.approx(0.3)
    assert limit_fraction(times, tau, (math.inf, math.inf)) == 0.0
    tau[10, 0] = 3.0  # the last row starts no interval
    assert limit_fraction(times, tau, (3.0, 2.0)) == pytest.approx(0.3)


def test_held_fraction_is_the_share_of_samples_the_integrators_are_held():
    # 5 samples of 3 rows each (the held row repeats within a sample): a state entry that
    # always advances, two integrators held at the 2nd and the 4th sample boundary
    estimate = np.repeat(np.arange(5.0), 3)
    integral = np.repeat([0.0, 1.0, 1.0, 2.0, 2.0], 3)
    xc = np.column_stack([estimate, integral, 2 * integral])
    protected = [False, True, True]
    assert held_fraction(xc, protected) == pytest.approx(2 / 4)
    xc[12:, 2] += 1.0  # one integrator advancing at the last boundary: not held there
    assert held_fraction(xc, protected) == pytest.approx(1 / 4)
    assert held_fraction(xc, [False, False, False]) == 0.0  # no integrators
    assert math.isnan(held_fraction(xc, [True, True, True]))  # no sample to tell
