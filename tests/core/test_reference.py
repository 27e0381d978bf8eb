import casadi as ca
import numpy as np
import pytest

from dcl_sym.core.reference import REFERENCES, SIGNAL_NAMES, reference_signals


def _signals(name, times, compiled_form=True):
    t, sig = reference_signals(REFERENCES[name], compiled_form)
    f = ca.Function("r", [t], [sig])
    return np.array([np.array(f(tk)).ravel() for tk in times])


def test_figure_eight_closed_form():
    times = np.linspace(0, 4 * np.pi, 37)
    s = _signals("figure_eight", times)
    assert np.allclose(s[:, 0], np.sin(times)) and np.allclose(s[:, 1], np.sin(times / 2))
    # v_r = |(cos t, cos(t/2)/2)|, positive all along (the path never stops)
    speed = np.hypot(np.cos(times), np.cos(times / 2) / 2)
    assert np.allclose(s[:, 2], speed) and speed.min() > 0.2
    assert s[0, 8] == pytest.approx(np.arctan2(0.5, 1.0))


def test_derivatives_match_finite_differences():
    times = np.linspace(0.3, 12, 9)
    h = 1e-5
    plus, minus = _signals("figure_eight", times + h), _signals("figure_eight", times - h)
    mid = _signals("figure_eight", times)
    index = {n: i for i, n in enumerate(SIGNAL_NAMES)}
    for value, rate in (("v_r", "v_r_dot"), ("omega_r", "omega_r_dot"),
                        ("v_r_dot", "v_r_ddot"), ("omega_r_dot", "omega_r_ddot")):
        fd = (plus[:, index[value]] - minus[:, index[value]]) / (2 * h)
        assert np.allclose(mid[:, index[rate]], fd, atol=1e-6), rate


def test_omega_r_is_the_rate_of_the_unwrapped_heading():
    times = np.linspace(0, 4 * np.pi, 4001)
    s = _signals("figure_eight", times)
    heading = np.unwrap(s[:, 8])
    assert np.allclose(np.gradient(heading, times)[1:-1], s[1:-1, 3], atol=1e-4)


def test_compiled_form_equals_derived_form():
    times = np.linspace(0, 10, 11)
    for name in REFERENCES:
        assert np.allclose(_signals(name, times), _signals(name, times, False), atol=1e-13)


def test_circle():
    s = _signals("circle", [0.0, 1.0])
    assert np.allclose(s[:, 2], 0.5) and np.allclose(s[:, 3], 0.5)
