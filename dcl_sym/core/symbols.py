"""The CasADi SX symbols every model and controller shares, one per quantity, named as
in the paper: the robot's parameters, the postures, the velocities and the torques.

Every module of the symbolic layer builds its expressions from these symbols, so that
the same name always means the same quantity; the Python name equals the CasADi symbol
name.  A controller's own symbols (its gains and its state) are defined in its module
(the paper's in :mod:`dcl_sym.controllers.paper.symbols`).  Robot parameters are symbols
too: what is proven holds for all admissible values, and numbers enter only as function
inputs.
"""

from __future__ import annotations

from casadi import SX, vertcat

from .params import ROBOT_NAMES

__all__ = [
    "ROBOT_SYMBOLS",
    "m", "I", "R", "r", "d", "I_w", "r_left", "r_right",
    "x", "y", "theta", "q", "x_r", "y_r", "theta_r", "q_r", "x_e", "y_e", "theta_e", "q_e",
    "v", "omega", "nu", "v_c", "omega_c", "nu_c", "nu_c_dot", "e_v", "e_omega", "e_nu",
    "v_r", "omega_r", "nu_r", "v_r_dot", "omega_r_dot", "nu_r_dot",
    "v_r_ddot", "omega_r_ddot", "nu_r_ddot",
    "tau_l", "tau_r", "tau", "tau_dl", "tau_dr", "tau_d", "tau_dl_dot", "tau_dr_dot",
    "tau_d_dot",
]

# Robot [kg, kg m^2, m, m, m], in the order of :data:`dcl_sym.core.params.ROBOT_NAMES`.
m, I, R, r, d = (SX.sym(n) for n in ROBOT_NAMES)
ROBOT_SYMBOLS: dict[str, SX] = {"m": m, "I": I, "R": R, "r": r, "d": d}
#: Spin inertia of each wheel about its axle [kg m^2]: a parameter of the simulated plant
#: only (the controllers' models have massless wheels, as the paper's).
I_w = SX.sym("I_w")
#: Each wheel's own radius [m] (left, right): a parameter of a plant whose wheels differ
#: (:mod:`dcl_sym.core.model`'s ``radii``; by default both are ``r``).
r_left, r_right = SX.sym("r_left"), SX.sym("r_right")

# Postures [m, m, rad]: robot (axle midpoint), reference, error coordinates (§3).
x, y, theta = SX.sym("x"), SX.sym("y"), SX.sym("theta")
q = vertcat(x, y, theta)
x_r, y_r, theta_r = SX.sym("x_r"), SX.sym("y_r"), SX.sym("theta_r")
q_r = vertcat(x_r, y_r, theta_r)
x_e, y_e, theta_e = SX.sym("x_e"), SX.sym("y_e"), SX.sym("theta_e")
q_e = vertcat(x_e, y_e, theta_e)

# Velocities [m/s, rad/s]: actual, virtual (outer-loop output), reference, and the
# reference derivatives the laws need.
v, omega = SX.sym("v"), SX.sym("omega")
nu = vertcat(v, omega)
v_c, omega_c = SX.sym("v_c"), SX.sym("omega_c")
nu_c = vertcat(v_c, omega_c)
#: The rate of nu_c as a free symbol [m/s^2, rad/s^2] (the inner loop's laws are written
#: in it; the closed loop substitutes its AD derivative along the motion).
nu_c_dot = SX.sym("nu_c_dot", 2)
#: The velocity error e_nu = nu_c - nu [m/s, rad/s]: a Lyapunov variable of the claims
#: about the inner loops (the closed loop computes it from nu_c and nu).
e_v, e_omega = SX.sym("e_v"), SX.sym("e_omega")
e_nu = vertcat(e_v, e_omega)
v_r, omega_r = SX.sym("v_r"), SX.sym("omega_r")
nu_r = vertcat(v_r, omega_r)
v_r_dot, omega_r_dot = SX.sym("v_r_dot"), SX.sym("omega_r_dot")
nu_r_dot = vertcat(v_r_dot, omega_r_dot)
v_r_ddot, omega_r_ddot = SX.sym("v_r_ddot"), SX.sym("omega_r_ddot")
nu_r_ddot = vertcat(v_r_ddot, omega_r_ddot)

# Wheel torques [N m]: applied, the disturbance and its rate.
tau_l, tau_r = SX.sym("tau_l"), SX.sym("tau_r")
tau = vertcat(tau_l, tau_r)
tau_dl, tau_dr = SX.sym("tau_dl"), SX.sym("tau_dr")
tau_d = vertcat(tau_dl, tau_dr)
tau_dl_dot, tau_dr_dot = SX.sym("tau_dl_dot"), SX.sym("tau_dr_dot")
tau_d_dot = vertcat(tau_dl_dot, tau_dr_dot)
