"""Reference trajectories: a planar path p_r(t) = [x_r(t), y_r(t)] given symbolically,
and every signal the laws need, derived from it by AD.

The reference moves like the robot (nonholonomic): forward, v_r = |p_r_dot|, or, for a
path driven backwards, v_r = -|p_r_dot| with the heading turned by pi; omega_r =
(x_dot y_ddot - y_dot x_ddot) / |p_r_dot|^2, and their first and second derivatives by
AD.  The heading theta_r is continuous (unwrapped): the simulation integrates
theta_r_dot = omega_r from theta_r(0) = atan2(y_dot(0), x_dot(0)) (+ pi backwards).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from .calculus import reduce_angle_trig, time_derivative

__all__ = ["REFERENCES", "Reference", "reference_signals", "SIGNAL_NAMES"]

t = ca.SX.sym("t")

#: Outputs of :func:`reference_signals`, in order.
SIGNAL_NAMES = ("x_r", "y_r", "v_r", "omega_r", "v_r_dot", "omega_r_dot", "v_r_ddot",
                "omega_r_ddot", "theta_r0")


@dataclass(frozen=True)
class Reference:
    """A named reference path; ``path(t)`` returns the SX [x_r, y_r] [m] at time t [s].
    ``reverse``: the path is driven backwards (v_r < 0, the heading opposite to the
    direction of travel)."""

    name: str
    description: str
    path: Callable[[ca.SX], ca.SX]
    reverse: bool = False


def _figure_eight(time: ca.SX) -> ca.SX:
    # x_r = sin t, y_r = sin(t/2): §5 of the paper
    return ca.vertcat(ca.sin(time), ca.sin(time / 2))


def _figure_eight_slow(time: ca.SX) -> ca.SX:
    # the paper's figure-eight at a quarter of the speed (v_r about 0.28 m/s), where
    # gains scheduled by v_r lose authority
    return ca.vertcat(ca.sin(time / 4), ca.sin(time / 8))


def _circle(time: ca.SX) -> ca.SX:
    # radius 1 m, counter-clockwise at 0.5 rad/s, starting at (1, 0)
    return ca.vertcat(ca.cos(time / 2), ca.sin(time / 2))


#: The shipped references, by name.
REFERENCES: dict[str, Reference] = {
    r.name: r
    for r in (
        Reference("figure_eight", "x_r = sin t, y_r = sin(t/2) (the paper's §5)", _figure_eight),
        Reference("circle", "x_r = cos(t/2), y_r = sin(t/2): radius 1 m, 0.5 rad/s", _circle),
        Reference("figure_eight_slow", "x_r = sin(t/4), y_r = sin(t/8): the figure-eight at "
                  "a quarter of the speed", _figure_eight_slow),
        Reference("figure_eight_reverse", "the paper's figure-eight driven backwards "
                  "(v_r < 0)", _figure_eight, reverse=True),
    )
}


def reference_signals(reference: Reference, compiled_form: bool = True
                      ) -> tuple[ca.SX, ca.SX]:
    """The time symbol and the column of :data:`SIGNAL_NAMES` as SX functions of it.

    ``theta_r0`` is atan2(y_dot, x_dot): the heading on the principal branch, used only
    to start the integrated, continuous heading.  ``compiled_form``: sin/cos of t taken
    from those of t/2 (exact, fewer calls in the C; the verifier's ``codegen_trig``
    claim proves the forms equal).
    """
    p = reference.path(t)
    p_dot = time_derivative(p, [(t, ca.SX(1))])
    p_ddot = time_derivative(p_dot, [(t, ca.SX(1))])
    speed_sq = ca.sumsqr(p_dot)
    # v_r = |p_dot| (negative when driven backwards), omega_r = (x_dot y_ddot - y_dot
    # x_ddot) / |p_dot|^2: the rate of the path's tangent angle either way
    v_r = -ca.sqrt(speed_sq) if reference.reverse else ca.sqrt(speed_sq)
    omega_r = (p_dot[0] * p_ddot[1] - p_dot[1] * p_ddot[0]) / speed_sq
    nu_r = ca.vertcat(v_r, omega_r)
    nu_r_dot = time_derivative(nu_r, [(t, ca.SX(1))])
    nu_r_ddot = time_derivative(nu_r_dot, [(t, ca.SX(1))])
    heading = ca.atan2(p_dot[1], p_dot[0])
    if reference.reverse:  # the robot faces away from the direction of travel
        heading = ca.atan2(-p_dot[1], -p_dot[0])
    signals = ca.vertcat(p, nu_r, nu_r_dot, nu_r_ddot, heading)
    return t, reduce_angle_trig([signals], t)[0] if compiled_form else signals
