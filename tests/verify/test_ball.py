"""The ball-arithmetic evaluator: enclosures at random points and boxes, known constants,
if_else with an undecided condition, and the refusal of an operation it cannot enclose."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

flint = pytest.importorskip("flint", reason="pip install 'python-flint==0.9.0'")

from dcl_sym.verify.ball import BallFunction, EnclosureError, interval, lower, upper  # noqa: E402

x, y = ca.SX.sym("x"), ca.SX.sym("y")
#: Every operation the models use, on x in [0.2, 2] and y in [-2, 2] (log, sqrt and the
#: non-integer power need x > 0).
EXPRESSIONS = [x + y, x - y, x * y, y / x, x ** 3, x ** y, ca.sqrt(x), ca.sin(y), ca.cos(y),
               ca.tan(0.5 * y), ca.atan(y), ca.atan2(y, x), ca.atan2(x, y), ca.tanh(3 * y),
               ca.exp(y), ca.log(x), ca.fabs(y), ca.sign(y), ca.fmin(x, y), ca.fmax(x, y),
               ca.if_else(y > 0.5, ca.sin(x), x * y), ca.sinh(y), ca.cosh(y), -y, 1 / x,
               ca.fmin(ca.fmax(y, -1.0), 1.0),  # a saturation's piecewise parts
               ca.if_else(ca.logic_and(y > -1, x < 1.5), y, 2 * x),
               ca.if_else(ca.logic_or(y <= -1, x >= 1.5), y, 2 * x)]
FUNCTION = ca.Function("every_op", [x, y], [ca.vertcat(*EXPRESSIONS)])


def _inside(ball, value: float) -> bool:
    return lower(ball) <= value <= upper(ball)


def test_the_value_at_random_points_lies_in_the_ball_of_a_small_box_about_them():
    balls = BallFunction(FUNCTION)
    rng = np.random.default_rng(1)
    for xv, yv in zip(rng.uniform(0.2, 2, 60), rng.uniform(-2, 2, 60), strict=True):
        values = np.array(FUNCTION(xv, yv)).ravel()
        (out,) = balls([interval(xv * (1 - 1e-9), xv * (1 + 1e-9))],
                       [interval(yv - 1e-9, yv + 1e-9)])
        for k, (ball, value) in enumerate(zip(out, values, strict=True)):
            assert _inside(ball, value), (k, EXPRESSIONS[k], xv, yv, ball, value)
            assert upper(ball) - lower(ball) < 1e-6 or k in (15, 25), (k, ball)


def test_a_box_encloses_the_values_at_every_point_sampled_inside_it():
    balls = BallFunction(FUNCTION)
    (out,) = balls([interval(0.7, 0.9)], [interval(0.3, 0.8)])
    grid = np.array(FUNCTION.map(400)(np.linspace(0.7, 0.9, 400),
                                      np.random.default_rng(2).uniform(0.3, 0.8, 400)))
    for k, ball in enumerate(out):
        assert lower(ball) <= grid[k].min() and grid[k].max() <= upper(ball), (k, ball)


def test_a_monotone_function_of_a_wide_ball_is_enclosed_by_its_ends():
    # Arb's own tanh of [-1.7, 1.7] is [-29.3, 29.3] and its sqrt of [0.5, 1.5] holds
    # -1.2: from the ends the enclosures are the exact ranges, rounded outward
    cases = [(ca.tanh(x), -1.7, 1.7, np.tanh), (ca.sqrt(x), 0.5, 1.5, np.sqrt),
             (ca.exp(x), -1.7, 1.7, np.exp), (ca.log(x), 0.5, 1.5, np.log),
             (ca.atan(x), -3.0, 3.0, np.arctan), (ca.sinh(x), -1.7, 1.7, np.sinh)]
    for expr, lo, hi, exact in cases:
        (out,) = BallFunction(ca.Function("f", [x], [expr]))([interval(lo, hi)])
        assert lower(out[0]) <= exact(lo) and exact(hi) <= upper(out[0]), expr
        # (a ball's radius has a 30-bit mantissa: the ends widen by about 1e-9 of it)
        slack = 1e-8 * (exact(hi) - exact(lo))
        assert exact(lo) - lower(out[0]) < slack and upper(out[0]) - exact(hi) < slack, (
            expr, out[0])


def test_the_bounds_of_a_ball_are_doubles_on_its_outer_side():
    # at 200 bits a ball's ends are exact to 200 bits, and the double nearest an end of
    # 1/3 lies inside the ball: the bounds are stepped outward until proven outside
    saved, flint.ctx.prec = flint.ctx.prec, 200
    try:
        third = flint.arb(1) / 3
        assert not flint.arb(float(third.upper())) >= third  # the nearest double
        for ball in (third, flint.arb(2) / 3, -flint.arb(1) / 7, flint.arb(1, 0.5)):
            assert flint.arb(lower(ball)) <= ball and flint.arb(upper(ball)) >= ball, ball
            assert upper(ball) - lower(ball) <= 2 * float(ball.rad()) + 4e-16
    finally:
        flint.ctx.prec = saved


def test_known_constants_are_enclosed_tightly():
    one = ca.SX.sym("one")
    f = ca.Function("k", [one], [ca.vertcat(4 * ca.atan2(one, one), ca.sin(one),
                                            ca.exp(one), ca.tanh(one))])
    (out,) = BallFunction(f)([1.0])
    known = ["3.14159265358979323846264338328", "0.841470984807896506652502321630",
             "2.71828182845904523536028747135", "0.761594155955764888119458282605"]
    saved, flint.ctx.prec = flint.ctx.prec, 200  # the 30 digits as a ball of their own
    try:
        for ball, digits in zip(out, known, strict=True):
            assert ball.contains(flint.arb(digits)), (ball, digits)
            assert ball.rad() < 1e-17
        # and the next double up is not contained: the balls are tight, not just wide
        assert not out[0].contains(flint.arb(np.nextafter(np.pi, 4)))
    finally:
        flint.ctx.prec = saved


def test_if_else_with_an_undecided_condition_gives_the_union_of_its_branches():
    f = ca.Function("s", [x], [ca.if_else(x < 0, -10 + x, 10 + x)])
    balls = BallFunction(f)
    (decided,) = balls([interval(0.5, 1.0)])
    # (a radius carries 30 bits: a box of width 0.5 widens by a few 1e-10)
    assert lower(decided[0]) >= 10.5 - 1e-8 and upper(decided[0]) <= 11 + 1e-8
    (undecided,) = balls([interval(-1.0, 1.0)])
    assert lower(undecided[0]) <= -11 + 1e-9 and upper(undecided[0]) >= 11 - 1e-9
    # the union of the branches, not the sum of their hulls with 0: nothing below -11
    assert lower(undecided[0]) > -11.001 and upper(undecided[0]) < 11.001


def test_a_division_by_a_ball_holding_zero_is_not_finite_and_bounds_nothing():
    f = ca.Function("d", [x], [1 / x])
    (out,) = BallFunction(f)([interval(-1.0, 1.0)])
    assert upper(out[0]) == np.inf and lower(out[0]) == -np.inf


def test_an_operation_it_cannot_enclose_is_refused_by_name():
    f = ca.Function("rounding", [x], [ca.floor(x) + x])
    with pytest.raises(EnclosureError, match="`rounding` uses OP_FLOOR"):
        BallFunction(f)


def test_bad_arguments_are_refused_with_the_parameter_named():
    with pytest.raises(EnclosureError, match="`precision` must be an integer >= 16"):
        BallFunction(FUNCTION, precision=4)
    with pytest.raises(EnclosureError, match="input 0 of `every_op` takes 1 values, got 2"):
        BallFunction(FUNCTION)([1.0, 2.0], [0.0])
    with pytest.raises(EnclosureError, match="needs `low` <= `high`"):
        interval(1.0, 0.0)
    with pytest.raises(EnclosureError, match="must be an SX function"):
        BallFunction(ca.Function("m", [ca.MX.sym("u")], [ca.MX.sym("u") * 0]))


def test_the_jumps_are_counted_where_an_if_else_or_a_sign_is_undecided():
    f = ca.Function("j", [x], [ca.if_else(x > 0, 1.0, -1.0) + ca.sign(x - 5) + ca.fabs(x)])
    balls = BallFunction(f)
    assert balls.evaluate([interval(0.5, 1.0)])[1] == 0  # decided: continuous there
    assert balls.evaluate([interval(-0.5, 1.0)])[1] > 0  # the if_else may jump
    assert balls.evaluate([interval(4.0, 6.0)])[1] > 0  # the sign may jump
    assert balls.evaluate([interval(-1.0, -0.5)])[1] == 0  # fabs has a kink, no jump
