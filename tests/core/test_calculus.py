import casadi as ca
import numpy as np
import pytest

from dcl_sym.core.calculus import divide_polynomial, solve_affine, time_derivative

x, y, t = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("t")


def test_divide_polynomial_is_exact_quotient(rng):
    g = x * ca.sin(y) + 3 * x**3 * y - x**2 / (1 + y**2)
    quotient = divide_polynomial(g, x)
    f = ca.Function("f", [x, y], [quotient - (ca.sin(y) + 3 * x**2 * y - x / (1 + y**2))])
    for a, b in rng.normal(size=(20, 2)):
        assert abs(float(f(a, b))) < 1e-12
    # no division by x remains: defined at x = 0
    assert np.isfinite(float(ca.Function("q", [x, y], [quotient])(0.0, 0.7)))


def test_divide_polynomial_rejects_non_polynomial():
    with pytest.raises(ValueError, match="not polynomial of degree <= 8 in `x`"):
        divide_polynomial(ca.sin(x), x)


def test_solve_affine_vector():
    u = ca.SX.sym("u", 2)
    A = ca.vertcat(ca.horzcat(2, y), ca.horzcat(0, 3))
    expr = A @ u + ca.vertcat(x, 1)
    target = ca.vertcat(5, 7)
    sol = solve_affine(expr, u, target)
    check = ca.Function("c", [x, y], [ca.substitute(expr, u, sol) - target])
    assert np.allclose(np.array(check(0.3, -1.2)), 0)


def test_solve_affine_errors():
    u = ca.SX.sym("u")
    with pytest.raises(ValueError, match="not affine in `u`"):
        solve_affine(u**2, u, ca.SX(1))
    w = ca.SX.sym("w", 2)
    with pytest.raises(ValueError, match="2 equations and 1 unknowns"):
        solve_affine(ca.vertcat(u, 2 * u), u, ca.SX.zeros(2))
    with pytest.raises(ValueError, match="1 equations and 2 unknowns"):
        solve_affine(w[0] + w[1], w, ca.SX(0))


def test_time_derivative_matches_finite_difference():
    # expr(x(t), y(t)) with x = cos t, y = t^2
    expr = ca.sin(x) * y**2
    rate = time_derivative(expr, [(x, -ca.sin(t)), (y, 2 * t)])
    along = ca.Function("a", [t], [ca.substitute([rate], [x, y], [ca.cos(t), t**2])[0]])
    value = ca.Function("v", [t], [ca.substitute([expr], [x, y], [ca.cos(t), t**2])[0]])
    h = 1e-6
    fd = (float(value(0.7 + h)) - float(value(0.7 - h))) / (2 * h)
    assert float(along(0.7)) == pytest.approx(fd, rel=1e-7)


def test_time_derivative_sums_the_motions_and_refuses_a_symbol_twice():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    rate = time_derivative(ca.sin(x) * y, [(x, ca.SX(3.0)), (y, ca.SX(2.0))])
    value = ca.Function("f", [x, y], [rate])(0.5, 1.5)
    assert float(value) == pytest.approx(3.0 * np.cos(0.5) * 1.5 + 2.0 * np.sin(0.5))
    with pytest.raises(ValueError, match="`rates` must pair each symbol .* got x more"):
        time_derivative(ca.sin(x), [(x, ca.SX(1.0)), (ca.vertcat(y, x), ca.SX.ones(2))])
