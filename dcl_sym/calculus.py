"""Automatic differentiation helpers shared by the symbolic layer."""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

__all__ = ["time_derivative", "divide_polynomial", "solve_affine"]


def time_derivative(expr: ca.SX, rates: Sequence[tuple[ca.SX, ca.SX]]) -> ca.SX:
    """Total time derivative of ``expr`` along given motions, by AD.

    ``rates`` pairs each time-varying symbol vector with its time derivative:
    d/dt expr = sum_i (d expr / d z_i) z_i_dot.
    """
    out = ca.SX.zeros(expr.shape)
    for z, z_dot in rates:
        out += ca.reshape(ca.jtimes(ca.vec(expr), z, z_dot), expr.shape)
    return out


def divide_polynomial(g: ca.SX, z: ca.SX, max_degree: int = 8) -> ca.SX:
    """Exact quotient g / z for a scalar ``g`` polynomial in the scalar symbol ``z``
    with g(0) = 0, by Taylor expansion in z (AD): g/z = sum_{k>=1} g^(k)(0)/k! z^(k-1).

    The degree is found structurally: the first derivative that no longer depends on
    ``z`` ends the series.  Raises :class:`ValueError` when ``g`` is not polynomial in
    ``z`` up to ``max_degree``.  The caller proves g(0) = 0 (a residual that does not
    vanish makes the identity it is used for fail, which the verifier reports).
    """
    quotient = ca.SX(0)
    derivative = g
    factorial = 1.0
    for k in range(1, max_degree + 1):
        derivative = ca.jacobian(derivative, z)
        factorial *= k
        coefficient = ca.substitute(derivative, z, ca.SX(0)) / factorial
        quotient += coefficient * z ** (k - 1)
        if not ca.depends_on(derivative, z):
            return quotient
    raise ValueError(
        f"expression is not polynomial of degree <= {max_degree} in `{z.name()}`: "
        "cannot divide it out exactly"
    )


def solve_affine(expr: ca.SX, u: ca.SX, target: ca.SX) -> ca.SX:
    """The input u at which an expression affine in u takes the value ``target``.

    expr(u) = expr(0) + (d expr / d u) u, so u = (d expr / d u)^-1 (target - expr(0)).
    Raises :class:`ValueError` when ``expr`` is not affine in ``u`` or the coefficient
    is not square.
    """
    coefficient = ca.jacobian(expr, u)
    if ca.depends_on(coefficient, u):
        raise ValueError(f"expression is not affine in `{u}`: cannot solve for it")
    if coefficient.shape[0] != coefficient.shape[1]:
        raise ValueError(
            f"need as many equations as unknowns to solve for `{u}`, got "
            f"{coefficient.shape[0]} equations and {coefficient.shape[1]} unknowns"
        )
    free = ca.substitute(expr, u, ca.SX.zeros(u.shape))
    return ca.solve(coefficient, target - free)
