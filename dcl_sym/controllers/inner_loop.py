"""The inner loop of the paper's derived controller in its error coordinates: a
constant-coefficient linear system up to the tanh of the reaching law.

In z = (S, int_e, tau_hat_d) — the sliding variable (11), the integral of the velocity
error e = nu_c - nu, the disturbance estimate — the derived torque makes the closed loop
(plant = the controller's model, wheels without spin inertia)

    S_dot       = -sigma2 S - sigma1 tanh(kappa S) + G (tau_d - tau_hat_d)
    int_e_dot   = S - c int_e
    tau_hat_dot = mu G^T S,

with G = dS_dot/dtau_d by AD: a matrix of the model's parameters alone (M_bar is
posture-independent in the body frame).  So z_dot = L z + B tau_d - sigma1 tanh(kappa S)
with L, B constant: the rate neither depends on the posture, the velocity nor the time,
and the inner loop is autonomous between the disturbance switches.  The lightly damped
pair of L (the observer ringing, near sqrt(mu)) is what bounds an explicit method's step;
an integrator that takes L exactly is freed of it.  :func:`z_of_state` maps the
closed-loop state to z, :func:`inner_loop_matrices` gives L and B, and
:func:`z_system` the closed loop in (q, z, theta_r), where the exponential method
``"lawson5"`` takes L exactly.

The structure holds for the ``paper`` controller (the derived laws) on a plant equal to
its model; :func:`check_structure` refuses the others, naming why.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np

from ..core.model import BODY_FRAME, velocity_matrix
from ..core.reference import Reference, reference_signals
from ..errors import ParameterError
from . import Controller
from .closed_loop import (
    ClosedLoop,
    controller_function,
    reference_input,
    state_layout,
    state_names,
)
from .layout import PLANT_PARAMS, SIGNALS
from .paper import symbols as sym
from .paper.force import integral_gain, sliding_rate

__all__ = ["check_structure", "inner_loop_matrices", "z_of_state", "z_system"]

#: Model parameters (robot and gains) of the controller's p the plant must equal.
_ROBOT = ("m", "I", "R", "r", "d")


@cache
def _gradient() -> ca.SX:
    """G = dS_dot/dtau_d by AD along the plant (4), as an SX in every symbol it could
    depend on (the tests check that it depends on the model's parameters alone)."""
    rate = sliding_rate(BODY_FRAME, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e, sym.tau,
                        sym.tau_d)
    return ca.jacobian(rate, sym.tau_d)


@cache
def inner_loop_matrices() -> ca.Function:
    """(p) -> (L [6x6], B [6x2]) of z_dot = L z + B tau_d - sigma1 tanh(kappa S) [0;0;0],
    z = (S, int_e, tau_hat_d), p the paper controller's parameter vector."""
    G = _gradient()
    c = integral_gain()
    zero, eye = ca.SX.zeros(2, 2), ca.SX.eye(2)
    L = ca.vertcat(ca.horzcat(-sym.sigma2 * eye, zero, -G),
                   ca.horzcat(eye, -c, zero),
                   ca.horzcat(sym.mu * G.T, zero, zero))
    B = ca.vertcat(G, zero, zero)
    return ca.Function("inner_loop_matrices", [sym.p], [L, B], ["p"], ["L", "B"])


@cache
def z_system(reference: Reference,
             controller: Controller) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The closed loop in w = (q, z, theta_r), z = (S, int_e, tau_hat_d) — the layout of
    the closed-loop state X with nu replaced by S, so z is the block w[3:9] — for a plant
    equal to the model (p_plant is not used): three functions of (t, w, tau_d, p,
    p_plant), the rate w_dot (q_dot = R(theta) nu with nu = nu_c + c int_e - S, nu_c
    independent of nu; z_dot = L z + B tau_d - sigma1 tanh(kappa S); theta_r_dot =
    omega_r), [X, y]: the closed-loop state and its recorded outputs (layout
    :func:`~dcl_sym.controllers.closed_loop.output_layout`), and X alone (for the samples
    that need no outputs).  The rate needs neither the torque nor nu_c's rate: less than
    half the operations of the closed loop's; X alone needs a third of [X, y]'s."""
    check_structure(controller)
    t, signals = reference_signals(reference)
    w = ca.SX.sym("w", len(state_names(controller)))
    tau_d, p = ca.SX.sym("tau_d", 2), ca.SX.sym("p", len(controller.param_names))
    p_plant = ca.SX.sym("p_plant", PLANT_PARAMS.width)
    q, z, theta_r = w[0:3], w[3:9], w[9]
    surface, int_e, xc = z[0:2], z[2:4], z[4:6]
    ref = reference_input(signals, theta_r)
    nu_c = controller_function(controller)(q, ca.SX.zeros(2), ref, w[5:9], p)[3]
    gains = ca.substitute(integral_gain(), sym.p, p)
    nu = nu_c + gains @ int_e - surface
    L, B = inner_loop_matrices()(p)
    sigma1, kappa = (p[controller.param_names.index(n)] for n in ("sigma1", "kappa"))
    z_dot = L @ z + B @ tau_d - sigma1 * ca.vertcat(ca.tanh(kappa * surface), ca.SX.zeros(4))
    X = ca.vertcat(q, nu, int_e, xc, theta_r)
    y = ClosedLoop(reference, controller).outputs()(t, X, p)
    inputs, names = [t, w, tau_d, p, p_plant], ["t", "w", "tau_d", "p", "p_plant"]
    name = f"{reference.name}_{controller.name}"
    rate = ca.vertcat(velocity_matrix(q) @ nu, z_dot, signals[SIGNALS.index("omega_r")])
    return (ca.Function(f"dcl_zrate_{name}", inputs, [ca.cse(rate)], names, ["w_dot"]),
            ca.Function(f"dcl_zout_{name}", inputs, [ca.cse(ca.vertcat(X, *y))], names,
                        ["Xy"]),
            ca.Function(f"dcl_zstate_{name}", inputs, [ca.cse(X)], names, ["X"]))


def z_of_state(reference: Reference, controller: Controller) -> ca.Function:
    """(t, X, p) -> z = (S, int_e, tau_hat_d) of the closed-loop state X (layout
    :func:`~dcl_sym.controllers.closed_loop.state_names`)."""
    check_structure(controller)
    t, signals = reference_signals(reference)
    layout = state_layout(controller)
    X = ca.SX.sym("X", layout.width)
    p = ca.SX.sym("p", len(controller.param_names))
    q, nu, xc, theta_r = (X[layout[name]] for name in ("q", "nu", "xc", "theta_r"))
    *_, surface = controller_function(controller)(q, nu, reference_input(signals, theta_r),
                                                  xc, p)
    return ca.Function("z_of_state", [t, X, p], [ca.vertcat(surface, xc)], ["t", "X", "p"],
                       ["z"])


def check_structure(controller: Controller, p: np.ndarray | None = None,
                    p_plant: np.ndarray | None = None) -> None:
    """Raise :class:`ParameterError` unless the inner loop of ``controller``, run on the
    plant ``p_plant`` (layout :data:`~dcl_sym.controllers.closed_loop.PLANT_PARAM_NAMES`)
    with parameters ``p``, is the constant-coefficient system of this module: the
    ``paper`` controller, the plant its model, wheels without spin inertia."""
    if not controller.structured_inner_loop:
        raise ParameterError(
            f"the inner loop of `{controller.name}` is not known to be linear with constant "
            "coefficients up to its tanh (its descriptor's `structured_inner_loop` is "
            "False); use method 'dopri5' or 'rk4'")
    if p is None or p_plant is None:
        return
    names = controller.param_names
    for name in _ROBOT:
        model, plant = float(p[names.index(name)]), float(p_plant[PLANT_PARAMS.index(name)])
        if model != plant:
            raise ParameterError(
                f"the plant's `{name}` ({plant:g}) differs from the controller's model "
                f"({model:g}): the inner loop is then not the constant-coefficient system "
                "the method integrates exactly; use method 'dopri5' or 'rk4'")
    I_w = float(p_plant[PLANT_PARAMS["I_w"]])
    if I_w != 0.0:
        raise ParameterError(
            f"the plant's wheel spin inertia `I_w` must be 0 (the controller's model), got "
            f"{I_w:g}; use method 'dopri5' or 'rk4'")
