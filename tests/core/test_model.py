import casadi as ca
import numpy as np
import pytest

from dcl_sym.core import model
from dcl_sym.core import symbols as sym
from tests.conftest import numeric


def test_inertia_matrix_is_the_offset_mass_form(rng):
    # Reference: mass centre at distance d ahead of the axle midpoint gives
    # M = [[m, 0, -m d sin], [0, m, m d cos], [-m d sin, m d cos, I]] (I about the axle).
    theta = 0.83
    M = numeric(model.inertia_matrix(sym.q), theta=theta, x=0, y=0)
    m, d, I = 3.0, 0.1, 0.1
    s, c = np.sin(theta), np.cos(theta)
    ref = np.array([[m, 0, -m * d * s], [0, m, m * d * c], [-m * d * s, m * d * c, I]])
    assert np.allclose(M, ref, atol=1e-14)
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_coriolis_gives_the_velocity_product_terms():
    # d/dt(M q_dot) - dT/dq for the offset mass: x row -m d cos(theta) theta_dot^2,
    # y row -m d sin(theta) theta_dot^2, theta row 0
    theta, q_dot = 0.4, np.array([0.3, -0.2, 1.7])
    V = numeric(model.coriolis_matrix(sym.q, ca.DM(q_dot)), theta=theta, x=0, y=0)
    m, d = 3.0, 0.1
    expected = [-m * d * np.cos(theta) * q_dot[2] ** 2, -m * d * np.sin(theta) * q_dot[2] ** 2, 0]
    assert np.allclose(V @ q_dot, expected, atol=1e-14)


def test_null_space_and_input_matrix():
    theta = -1.1
    A = numeric(model.constraint_matrix(sym.q), theta=theta, x=0, y=0)
    S = numeric(model.velocity_matrix(sym.q), theta=theta, x=0, y=0)
    assert np.allclose(A @ S, 0)
    B = numeric(model.input_matrix(sym.q), theta=theta, x=0, y=0)
    # equal torques push forward, opposite torques turn (right wheel forward: ccw)
    assert np.allclose(B @ [1, 1], np.array([np.cos(theta), np.sin(theta), 0]) * 2 / 0.3)
    assert np.allclose(B @ [-1, 1], [0, 0, 2 * 0.25 / 0.3])


def test_reduced_inertia_at_paper_values_is_not_symmetric():
    # Hand computation: S^T M S = diag(m, I), (S^T B)^-1 = r/(2R) [[R, -1], [R, 1]],
    # so M_bar = r/(2R) [[m R, -I], [m R, I]] = [[0.45, -0.06], [0.45, 0.06]].
    M_bar = numeric(model.reduced_inertia(sym.q), theta=0.3, x=1, y=2)
    assert np.allclose(M_bar, [[0.45, -0.06], [0.45, 0.06]], atol=1e-14)


def test_reduced_dynamics_satisfy_the_constrained_lagrangian(rng):
    # q_ddot = S_dot nu + S nu_dot from (4) must satisfy (1) up to a constraint force:
    # S^T (M q_ddot + V_m q_dot - B tau) = 0.
    q, nu, tau = sym.q, sym.nu, sym.tau
    nu_dot = model.plant_acceleration(q, nu, tau, ca.SX.zeros(2))
    S = model.velocity_matrix(q)
    q_dot = S @ nu
    S_dot = ca.reshape(ca.jacobian(ca.vec(S), q) @ q_dot, 3, 2)
    q_ddot = S_dot @ nu + S @ nu_dot
    residual = S.T @ (model.inertia_matrix(q) @ q_ddot + model.coriolis_matrix(q, q_dot) @ q_dot
                      - model.input_matrix(q) @ tau)
    for _ in range(10):
        vals = dict(zip(["x", "y", "theta"], rng.normal(size=3), strict=True))
        vals.update(v=rng.normal(), omega=rng.normal(), tau_l=rng.normal(), tau_r=rng.normal())
        assert np.allclose(numeric(residual, **vals), 0, atol=1e-12)


def test_kinetic_energy_of_pure_rotation():
    # spinning in place about the axle midpoint: T = I/2 theta_dot^2
    value = numeric(model.kinetic_energy(sym.q, ca.DM([0, 0, 2.0])), x=0, y=0, theta=0.5)
    assert value == pytest.approx(0.1 / 2 * 4)


def test_plant_accepts_expressions_for_the_posture():
    # the compiled laws evaluate the model at q = 0 (body frame)
    M_bar = model.reduced_inertia(ca.SX.zeros(3))
    assert not ca.depends_on(M_bar, sym.theta)


def _acceleration(radii, I_w, tau, nu=(0.4, 0.9), tau_d=(0.2, -0.1)):
    """nu_dot of the paper's robot at nu under tau and tau_d [N m], wheels of radius
    0.306 m (left) and 0.297 m (right) if ``radii`` are the symbols."""
    nu_dot = model.plant_acceleration(model.BODY_FRAME, ca.DM(nu), ca.DM(tau),
                                      ca.DM(tau_d), I_w, radii)
    return numeric(nu_dot, r_left=0.306, r_right=0.297)


def test_default_radii_are_the_single_r_expression_for_expression():
    """The controllers' models (and so their generated code) are the single-r model."""
    nu_dot = model.plant_acceleration(sym.q, sym.nu, sym.tau, sym.tau_d, sym.I_w)
    both = model.plant_acceleration(sym.q, sym.nu, sym.tau, sym.tau_d, sym.I_w, None)
    assert str(nu_dot) == str(both)
    equal = model.plant_acceleration(sym.q, sym.nu, sym.tau, sym.tau_d, sym.I_w,
                                     (sym.r, sym.r))
    at = {"x": 0.3, "y": -0.2, "theta": 1.1, "v": 0.5, "omega": 0.7, "tau_l": 1.0,
          "tau_r": -2.0, "tau_dl": 0.1, "tau_dr": 0.3, "I_w": 0.01}
    assert np.abs(numeric(nu_dot - equal, **at)).max() < 1e-12
    assert np.abs(numeric(nu_dot, **at)).max() > 1


def test_unequal_massless_wheels_are_the_model_under_scaled_torques():
    """With I_w = 0 a wheel of radius r_i under tau_i is the model's wheel of radius r
    under tau_i r / r_i; with spinning wheels that rule is not exact, so the radii enter
    the model itself."""
    radii, tau, tau_d = (sym.r_left, sym.r_right), np.array([1.5, -0.7]), np.array([0.2, -0.1])
    scale = 0.3 / np.array([0.306, 0.297])  # r / r_i
    exact = _acceleration(radii, 0, tau)
    np.testing.assert_allclose(exact, _acceleration(None, 0, tau * scale, tau_d=tau_d * scale),
                               rtol=1e-13)
    assert np.abs(exact - _acceleration(None, 0, tau)).max() > 1e-2  # the radii matter
    spinning = _acceleration(radii, 0.02, tau)
    assert np.abs(spinning - _acceleration(None, 0.02, tau * scale,
                                           tau_d=tau_d * scale)).max() > 1e-4


def test_equal_torques_turn_the_robot_away_from_its_smaller_wheel():
    """From rest, equal torques: the smaller (right) wheel pushes the ground harder
    (tau / r_i), so the robot turns counter-clockwise, toward the larger wheel."""
    radii = (sym.r_left, sym.r_right)
    for I_w in (0, 0.02):
        nu_dot = _acceleration(radii, I_w, [1.0, 1.0], nu=(0, 0), tau_d=(0, 0))
        assert nu_dot[1] > 0 and nu_dot[0] > 0
    assert _acceleration(None, 0.02, [1.0, 1.0], nu=(0, 0), tau_d=(0, 0))[1] == 0
