import math
from types import SimpleNamespace

import numpy as np
import pytest

from dcl_sym.metrics import chattering_index, compute_metrics, observer_steps, settling_time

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


def test_chattering_separates_smooth_from_switching():
    tau_d = np.zeros((len(t), 2))
    smooth = np.column_stack([np.sin(t), np.cos(t)])
    switching = smooth + 0.5 * (-1.0) ** np.arange(len(t))[:, None]  # flips every sample
    assert chattering_index(t, smooth, tau_d) < 1e-3
    assert chattering_index(t, switching, tau_d) > 0.5


def test_compute_metrics_keys():
    result = SimpleNamespace(t=t, q_e=np.zeros((len(t), 3)), tau=np.ones((len(t), 2)),
                             tau_d=np.zeros((len(t), 2)), tau_hat=np.zeros((len(t), 2)))
    m = compute_metrics(result)
    assert m["settling_time"] == 0.0 and m["peak_torque"] == 1.0 and m["observer"] == []
