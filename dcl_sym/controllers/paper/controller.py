"""The paper's controller (Yue, Wang & Zhang): backstepping outer loop (6), (9) with an
integral-sliding-mode inner loop (11) and the adaptive disturbance observer (15).

Two entries: ``paper``, the toolkit's derived laws (the synthesized v_c that makes
Theorem 1's printed V1_dot hold, the torque solved from the reaching law on the plant,
the observer derived from V3), and ``paper_printed``, the laws as printed ((10) with
the printed omega_c_dot, (14), (15)).  Their claims are the paper's theorems
(:mod:`.claims`).
"""

from __future__ import annotations

import math
from dataclasses import fields
from functools import cache

import casadi as ca

from ...core.calculus import time_derivative
from ...core.model import BODY_FRAME
from ...core.tracking import error_dynamics
from ...errors import ParameterError
from ..base import Controller, Laws
from . import printed as paper
from . import symbols as sym
from .claims import MARGIN_CLAIMS, REGION_CLAIMS, derived_expressions, paper_claims
from .design import close_outer_loop, synthesized_v_c
from .force import observer_rate, sliding_surface, torque_law
from .gains import Gains

__all__ = ["LAWS", "PAPER", "PAPER_PRINTED", "laws_in_error_coordinates"]

#: The two forms of the paper's laws: the toolkit's derived ones and the printed ones.
LAWS = ("derived", "printed")


def _virtual_velocity(law: str) -> ca.SX:
    """nu_c = [v_c, omega_c] as a function of q_e, nu_r, nu_r_dot and the gains."""
    if law == "derived":
        v_c = synthesized_v_c()
        return close_outer_loop(ca.vertcat(v_c, sym.omega_c), v_c)
    v_c = paper.eq10_v_c(sym.q_e, sym.nu_r, sym.omega_c, sym.omega_c_dot)
    omega_c_dot = paper.omega_c_dot_printed(sym.q_e, sym.nu_r, sym.nu_r_dot, sym.omega_c)
    return close_outer_loop(ca.vertcat(v_c, sym.omega_c), v_c, omega_c_dot)


@cache
def laws_in_error_coordinates(law: str) -> tuple[ca.SX, ...]:
    """(tau, xc_dot, q_e, nu_c, S) of the paper's controller (``law`` "derived" or
    "printed") as functions of q_e, nu, the reference signals, xc and p; built once."""
    if law not in LAWS:
        raise ParameterError(f"`law` must be one of {LAWS}, got {law!r}")
    nu_c = _virtual_velocity(law)
    # nu_c_dot by AD along the robot's actual motion (nu, not nu_c) and the reference
    nu_c_dot = time_derivative(nu_c, [
        (sym.q_e, error_dynamics(sym.q_e, sym.nu, sym.nu_r)),
        (sym.nu_r, sym.nu_r_dot),
        (sym.nu_r_dot, sym.nu_r_ddot),
    ])
    if law == "derived":
        tau = torque_law(BODY_FRAME, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e, sym.tau_hat_d)
        tau_hat_dot = observer_rate(BODY_FRAME, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e)
    else:
        tau = paper.eq14_torque(BODY_FRAME, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e,
                                sym.tau_hat_d)
        tau_hat_dot = paper.eq15_observer(BODY_FRAME, sliding_surface(sym.nu_c, sym.nu, sym.int_e))
    surface = sliding_surface(sym.nu_c, sym.nu, sym.int_e)
    xc_dot = ca.vertcat(sym.nu_c - sym.nu, tau_hat_dot)
    outs = [tau, xc_dot, sym.q_e, sym.nu_c, surface]
    return tuple(ca.substitute(outs, [sym.nu_c, sym.nu_c_dot], [nu_c, nu_c_dot]))

_STATE = (("int_e_v", "m"), ("int_e_omega", "rad"), ("tau_hat_l", "N m"),
          ("tau_hat_r", "N m"))
_SYMBOLS = (*(sym.PARAM_SYMBOLS[f.name] for f in fields(Gains)), *ca.vertsplit(sym.int_e),
            *ca.vertsplit(sym.tau_hat_d))


def _laws(law: str) -> Laws:
    tau, xc_dot, _, nu_c, surface = laws_in_error_coordinates(law)
    return Laws(tau, xc_dot, nu_c, {"s": surface}, {"s": ("m/s", "rad/s")})


#: The ranges ``dcl-sym tune`` chooses the gains in (delta, the bound of (6), is kept).
GAIN_BOUNDS = {**dict.fromkeys(("k1", "k2", "k3", "k4"), (0.2, 20.0)),
               "sigma1": (0.5, 50.0), "sigma2": (0.5, 200.0), "c1": (0.4, 100.0),
               "c2": (0.4, 100.0), "kappa": (1.0, 100.0), "mu": (50.0, 2e4)}


def _entry(name: str, law: str, description: str, source: str, **extra) -> Controller:
    """One of the paper's two entries: the same gains, state and layout, ``law`` its
    form of the laws."""
    return Controller(
        name=name, description=description, source=source, gains=Gains, state=_STATE,
        laws=lambda: _laws(law), integrators=tuple(n for n, _ in _STATE),
        estimate=("tau_hat_l", "tau_hat_r"), heading_period=4 * math.pi, symbols=_SYMBOLS,
        box=sym.BOX, gain_bounds=GAIN_BOUNDS, **extra)


PAPER = _entry(
    "paper", "derived",
    "backstepping + integral sliding mode + adaptive observer, derived laws",
    "Yue, Wang & Zhang, eqs (6), (9), (11), (15), with the toolkit's synthesized v_c and "
    "derived torque (Theorems 1-3 hold for them)",
    firmware_name="dcl_controller", claims=paper_claims, margin_claims=MARGIN_CLAIMS,
    region_claims=REGION_CLAIMS, derived=derived_expressions, structured_inner_loop=True,
)
PAPER_PRINTED = _entry(
    "paper_printed", "printed", "the paper's controller with its laws as printed",
    "Yue, Wang & Zhang, eqs (9), (10), (14), (15) as printed",
)
