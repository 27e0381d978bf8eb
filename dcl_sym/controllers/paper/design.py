"""The toolkit's own laws, synthesized from the theorems' printed Lyapunov derivatives.

- :func:`synthesized_v_c`: the linear velocity that makes V1_dot equal the V1_dot printed
  under Theorem 1 (V1_dot is affine in v_c: solved for it, exactly).
- The inner-loop torque and observer come from :mod:`dcl_sym.controllers.paper.force`.
- :func:`close_outer_loop`: substitute the outer-loop laws into an expression.
"""

from __future__ import annotations

import casadi as ca

from ...core.calculus import divide_polynomial
from . import symbols as sym
from .lyapunov import V1_dot
from .motion import omega_c_law, omega_c_rate, omega_r_given_omega_c, stabilizer, x_bar_e
from .printed import V1_dot_printed

__all__ = ["synthesized_v_c", "close_outer_loop", "omega_c_dot_design"]

_x_bar = ca.SX.sym("x_bar_e")


def omega_c_dot_design() -> ca.SX:
    """omega_c_dot of the outer-loop design: eq. (9) differentiated by AD along (5) with
    the robot at nu = nu_c (Theorem 1's assumption); a function of q_e, omega_c, nu_r,
    nu_r_dot and the gains."""
    return omega_c_rate(sym.q_e, sym.nu_c, sym.nu_r, sym.nu_r_dot)


def synthesized_v_c() -> ca.SX:
    """The v_c for which V1_dot equals the printed V1_dot of Theorem 1, for all states.

    V1_dot - V1_dot_printed is affine in v_c with coefficient -x_bar_e.  In coordinates
    (x_bar_e, y_e, theta_e) with omega_r eliminated through (9), the rest is polynomial in
    x_bar_e and vanishes with it, so the quotient is exact (no division by x_bar_e in the
    result).  Returns an expression in q_e, omega_c, omega_c_dot, v_r and the gains.
    """
    mismatch = V1_dot() - V1_dot_printed(sym.q_e, sym.omega_c)
    omega_r = omega_r_given_omega_c(sym.q_e, sym.v_r, sym.omega_c)
    # x_e = x_bar_e + k1 2 delta omega_c / (1 + omega_c^2) y_e, from (6)
    x_e = _x_bar + stabilizer(sym.omega_c) * sym.y_e
    mismatch = ca.substitute([mismatch], [sym.omega_r, sym.x_e], [omega_r, x_e])[0]
    coefficient = ca.jacobian(mismatch, sym.v_c)
    rest = ca.substitute(mismatch, sym.v_c, ca.SX(0))
    # coefficient = beta x_bar_e: divide both by x_bar_e, then v_c = -(rest/x)/(coef/x)
    v_c = -divide_polynomial(rest, _x_bar) / divide_polynomial(coefficient, _x_bar)
    return ca.substitute(v_c, _x_bar, x_bar_e(sym.q_e, sym.omega_c))


def close_outer_loop(expr: ca.SX, v_c_law: ca.SX, omega_c_dot: ca.SX | None = None) -> ca.SX:
    """Substitute the outer-loop laws into ``expr``, innermost last: v_c by ``v_c_law``,
    omega_c_dot by ``omega_c_dot`` (default: :func:`omega_c_dot_design`), omega_c by (9).
    The result depends on q_e, nu_r, nu_r_dot and the gains (and whatever else ``expr``
    has)."""
    rate = omega_c_dot_design() if omega_c_dot is None else omega_c_dot
    expr = ca.substitute(expr, sym.v_c, v_c_law)
    expr = ca.substitute(expr, sym.omega_c_dot, rate)
    return ca.substitute(expr, sym.omega_c, omega_c_law(sym.q_e, sym.nu_r))
