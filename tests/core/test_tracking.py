import casadi as ca
import numpy as np

from dcl_sym.core import symbols as sym
from dcl_sym.core.tracking import (
    error_dynamics,
    error_transform,
    inverse_error_transform,
    posture_error_rate,
)
from tests.conftest import numeric


def test_inverse_transform_round_trip(rng):
    for _ in range(10):
        q_r, q_e = rng.normal(size=3), rng.normal(size=3)
        q = numeric(inverse_error_transform(ca.DM(q_r), ca.DM(q_e)))
        back = numeric(error_transform(ca.DM(q), ca.DM(q_r)))
        assert np.allclose(back, q_e, atol=1e-14)


def test_error_is_zero_iff_postures_agree():
    q = ca.DM([0.4, -1.0, 2.5])
    assert np.allclose(numeric(error_transform(q, q)), 0)


def _unicycle(q, nu, dt):
    # exact flow of q_dot = S(q) nu for constant nu over dt
    x, y, th = q
    v, w = nu
    return np.array([x + v * dt * np.cos(th + w * dt / 2) * np.sinc(w * dt / 2 / np.pi),
                     y + v * dt * np.sin(th + w * dt / 2) * np.sinc(w * dt / 2 / np.pi),
                     th + w * dt])


def test_error_dynamics_match_a_finite_difference_of_real_motion(rng):
    # independent of the symbolic derivation: move robot and reference, difference q_e
    for _ in range(5):
        q, q_r = rng.normal(size=3), rng.normal(size=3)
        nu, nu_r = rng.normal(size=2), rng.normal(size=2)
        h = 1e-6
        e = [numeric(error_transform(ca.DM(_unicycle(q, nu, s * h)),
                                     ca.DM(_unicycle(q_r, nu_r, s * h))))
             for s in (-1, 1)]
        fd = (e[1] - e[0]) / (2 * h)
        q_e = numeric(error_transform(ca.DM(q), ca.DM(q_r)))
        body = numeric(error_dynamics(ca.DM(q_e), ca.DM(nu), ca.DM(nu_r)))
        general = numeric(posture_error_rate(sym.q, sym.q_r, sym.nu, sym.nu_r),
                          **dict(zip(["x", "y", "theta"], q, strict=True)),
                          **dict(zip(["x_r", "y_r", "theta_r"], q_r, strict=True)),
                          v=nu[0], omega=nu[1], v_r=nu_r[0], omega_r=nu_r[1])
        assert np.allclose(fd, body, atol=1e-7)
        assert np.allclose(general, body, atol=1e-12)


def test_body_frame_form_is_clean():
    # derived at the identity pose: no spurious dependence on the absolute posture
    rate = error_dynamics(sym.q_e, sym.nu_c, sym.nu_r)
    for s in (sym.x, sym.y, sym.theta, sym.x_r, sym.y_r, sym.theta_r):
        assert not ca.depends_on(rate, s)
