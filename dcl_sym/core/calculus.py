"""Automatic differentiation helpers shared by the symbolic layer."""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

__all__ = ["time_derivative", "divide_polynomial", "solve_affine", "reduce_angle_trig"]


def time_derivative(expr: ca.SX, rates: Sequence[tuple[ca.SX, ca.SX]]) -> ca.SX:
    """Total time derivative of ``expr`` along given motions, by AD.

    ``rates`` pairs each time-varying symbol vector with its time derivative:
    d/dt expr = sum_i (d expr / d z_i) z_i_dot, in one forward sweep with the rates of
    all the symbols as its seed (a sweep per pair would repeat the propagation through
    every node the symbols share).
    """
    if not rates:
        return ca.SX.zeros(expr.shape)
    z = ca.vertcat(*(ca.vec(z) for z, _ in rates))
    z_dot = ca.vertcat(*(ca.vec(z_dot) for _, z_dot in rates))
    names = [z.nz[i].name() for i in range(z.numel())]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"`rates` must pair each symbol with its rate once, got "
                         f"{', '.join(repeated)} more than once")
    return ca.reshape(ca.jtimes(ca.vec(expr), z, z_dot), expr.shape)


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


def _multiple_of(arg: ca.SX, angle: ca.SX) -> float | None:
    """k if ``arg`` is k * angle (k constant), else None."""
    syms = ca.symvar(arg)
    if len(syms) != 1 or not ca.is_equal(syms[0], angle):
        return None
    slope = ca.jacobian(arg, angle)
    if ca.depends_on(slope, angle):
        return None
    offset = ca.substitute(arg, angle, ca.SX(0))
    if not (offset.is_constant() and float(ca.evalf(offset)) == 0.0):
        return None
    return float(ca.evalf(slope))


def reduce_angle_trig(exprs: Sequence[ca.SX], angle: ca.SX) -> list[ca.SX]:
    """The same expressions with sin and cos of ``angle`` and of ``angle/2`` computed from
    one pair s = sin(angle/2), c = cos(angle/2): sin(angle) = 2 s c, cos(angle) =
    1 - 2 s^2.  An exact identity that saves two transcendental calls per evaluation in
    the generated code (the tests check the values are unchanged)."""
    inputs = ca.symvar(ca.vertcat(*[ca.vec(e) for e in exprs]))
    f = ca.Function("f", inputs, list(exprs))
    s, c = ca.sin(angle / 2), ca.cos(angle / 2)
    replacement = {
        (ca.OP_SIN, 0.5): s, (ca.OP_COS, 0.5): c,
        (ca.OP_SIN, 1.0): 2 * s * c, (ca.OP_COS, 1.0): 1 - 2 * s * s,
    }
    work: dict[int, ca.SX] = {}
    outputs = [ca.SX.zeros(f.sparsity_out(i)) for i in range(f.n_out())]
    for k in range(f.n_instructions()):
        op, i, o = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            work[o[0]] = inputs[i[0]]
        elif op == ca.OP_OUTPUT:
            outputs[o[0]].nz[o[1]] = work[i[0]]
        elif op == ca.OP_CONST:
            work[o[0]] = ca.SX(f.instruction_constant(k))
        else:
            args = [work[a] for a in i]
            if op in (ca.OP_SIN, ca.OP_COS):
                key = (op, _multiple_of(args[0], angle))
                if key in replacement:
                    work[o[0]] = replacement[key]
                    continue
            work[o[0]] = ca.SX.unary(op, *args) if len(args) == 1 else ca.SX.binary(op, *args)
    return outputs


def op_name(code: int) -> str:
    """The ``OP_*`` name of a numeric CasADi operation code (for error messages)."""
    names = [name for name in dir(ca) if name.startswith("OP_") and getattr(ca, name) == code]
    return names[0] if names else f"<unknown op {code}>"
