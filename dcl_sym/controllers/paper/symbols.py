"""The symbols of the paper's controller: its gains, the rate of omega_c its outer loop
is written in, and its inner-loop state; with the shared symbols of
:mod:`dcl_sym.core.symbols` re-exported, since the paper's laws are written in both.

Gains and robot parameters are symbols: what is proven holds for all admissible values,
and numbers enter only as function inputs (the vector :data:`p`).
"""

from __future__ import annotations

from casadi import SX, vertcat

from ...core import symbols as _shared
from ...core.symbols import *  # noqa: F403  (re-exported: the laws use both sets)
from .gains import PARAM_NAMES

__all__ = [
    *_shared.__all__,
    "p", "BOX", "PARAM_SYMBOLS", "POSITIVE",
    "delta", "k1", "k2", "k3", "k4", "sigma1", "sigma2", "c1", "c2", "kappa", "mu",
    "omega_c_dot",
    "int_e_v", "int_e_omega", "int_e", "s_v", "s_omega", "s",
    "tau_hat_l", "tau_hat_r", "tau_hat_d", "tau_tilde_l", "tau_tilde_r", "tau_tilde_d",
]

# Gains, in the order of the parameter vector p after the robot's fields.
delta, k1, k2, k3, k4 = (SX.sym(n) for n in ("delta", "k1", "k2", "k3", "k4"))
sigma1, sigma2, c1, c2 = (SX.sym(n) for n in ("sigma1", "sigma2", "c1", "c2"))
kappa, mu = SX.sym("kappa"), SX.sym("mu")

PARAM_SYMBOLS: dict[str, SX] = {
    **_shared.ROBOT_SYMBOLS,
    **{n: globals()[n] for n in PARAM_NAMES if n not in _shared.ROBOT_SYMBOLS},
}
#: Parameter vector, layout :data:`dcl_sym.controllers.paper.gains.PARAM_NAMES`.
p = vertcat(*PARAM_SYMBOLS.values())
#: Names of the symbols that are positive by the theorems' conditions (all but d).
POSITIVE: frozenset[str] = frozenset(n for n in PARAM_NAMES if n != "d")

#: The rate of omega_c as a free symbol [rad/s^2] (the printed v_c (10) is written in it).
omega_c_dot = SX.sym("omega_c_dot")

# Inner loop: integral of the velocity error [m, rad], sliding variable (11) [m/s, rad/s]
# and the disturbance estimate [N m] of the observer (15).
int_e_v, int_e_omega = SX.sym("int_e_v"), SX.sym("int_e_omega")
int_e = vertcat(int_e_v, int_e_omega)
s_v, s_omega = SX.sym("s_v"), SX.sym("s_omega")
s = vertcat(s_v, s_omega)
tau_hat_l, tau_hat_r = SX.sym("tau_hat_l"), SX.sym("tau_hat_r")
tau_hat_d = vertcat(tau_hat_l, tau_hat_r)

# Observer estimation error tau_tilde_d = tau_hat_d - tau_d [N m] (Theorem 3).
tau_tilde_l, tau_tilde_r = SX.sym("tau_tilde_l"), SX.sym("tau_tilde_r")
tau_tilde_d = vertcat(tau_tilde_l, tau_tilde_r)

#: The verifier's search box of the paper's own symbols, by name: (low, high) in SI
#: units (the descriptor's ``box``).  Gains over positive values; the inner loop's
#: state, the sliding variables and the estimation error over a neighbourhood of the
#: paper's scenario; ``z_0``, ``z_1`` the test vector of the definiteness claims.
BOX: dict[str, tuple[float, float]] = {
    **{n: (0.1, 10.0) for n in ("delta", "k1", "k2", "k3", "k4", "sigma1", "sigma2", "c1", "c2")},
    "kappa": (0.1, 20.0),
    "mu": (1.0, 5000.0),
    "omega_c_dot": (-3.0, 3.0),
    **{n: (-2.0, 2.0) for n in ("int_e_v", "int_e_omega", "s_v", "s_omega", "z_0", "z_1")},
    **{n: (-60.0, 60.0) for n in ("tau_hat_l", "tau_hat_r", "tau_tilde_l", "tau_tilde_r")},
}
