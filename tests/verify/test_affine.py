"""The affine-form evaluator: enclosures at random points of a ball times a box, the
dependency kept (x - x, (y + z) - y), the linear part bounded over the ball, x*x >= 0,
sin^2 + cos^2, if_else decided or refused, and the refusal of what it cannot enclose."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

pytest.importorskip("flint", reason="pip install 'python-flint==0.9.0'")

from dcl_sym.verify.affine import Affine, AffineFunction, UndecidedError  # noqa: E402
from dcl_sym.verify.ball import EnclosureError  # noqa: E402

#: Three coordinates in the unit ball, one time in a box.
N, BALL = 4, 3
u = ca.SX.sym("u", 3)
t = ca.SX.sym("t")
#: The operations of the torque law (and a few more) on u in the ball, t in [0.1, 0.3].
EXPRESSIONS = [
    u[0] + u[1] * t, u[0] * u[1] - t, (1 + u[2]) / (2 + t), ca.sin(u[0] + t) * ca.cos(u[1]),
    ca.tanh(3 * u[1] * t), ca.exp(u[2] - t), ca.sqrt(1.5 + u[0] * u[1]), ca.log(2 + u[2]),
    ca.atan(u[0] - u[1]), ca.asin(0.5 * u[1]), ca.fabs(u[0] - 0.2), ca.fmin(u[0], u[1]),
    ca.fmax(u[1], t), (u[0] + t) ** 3, 1 / (1 + u[0] ** 2), ca.sinh(u[1]), ca.cosh(u[2]),
    ca.tan(0.5 * u[0]), ca.if_else(t > 0, u[0] * t, u[1]), ca.sign(t + 1) * u[2],
    2 * u[0] / (1 + (u[0] + t) ** 2) * u[1]]
FUNCTION = ca.Function("ops", [t, u], [ca.vertcat(*EXPRESSIONS)])


def _forms(t_low: float = 0.1, t_high: float = 0.3) -> tuple[Affine, list[Affine]]:
    return (Affine.interval(t_low, t_high, BALL, N, BALL),
            [Affine.symbol(j, N, BALL) for j in range(BALL)])


def _points(count: int, seed: int) -> np.ndarray:
    """Points of the unit ball (some on its sphere)."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((count, BALL))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return x * np.where(rng.uniform(size=(count, 1)) < 0.2, 1.0, rng.uniform(size=(count, 1)))


def _assert_samples_enclosed(f: ca.Function, t_low: float = 0.1, t_high: float = 0.3,
                             seed: int = 1) -> None:
    """Each output's form of f (t, u) holds f at three times x 60 points of the ball."""
    time, coordinates = _forms(t_low, t_high)
    outputs = AffineFunction(f, N, BALL)([time], coordinates)[0]
    values = np.array([np.array(f(tk, x)).ravel() for tk in (t_low, (t_low + t_high) / 2,
                                                              t_high)
                       for x in _points(60, seed)])
    for k, form in enumerate(outputs):
        low, high = form.range()
        assert low <= values[:, k].min() and values[:, k].max() <= high, (k, low, high)


def test_every_sample_lies_in_its_enclosure():
    _assert_samples_enclosed(FUNCTION)


def test_the_dependency_is_kept():
    time, coordinates = _forms()
    y = ca.sin(u[0]) * u[1] + ca.tanh(u[2])
    f = ca.Function("f", [t, u], [y - y, (y + t) - y, y])
    zero, shifted, plain = (o[0] for o in AffineFunction(f, N, BALL)([time], coordinates))
    assert zero.range() == (0.0, 0.0)
    low, high = shifted.range()  # exactly t's range, up to rounding
    assert 0.1 - 1e-12 < low <= 0.1 and 0.3 <= high < 0.3 + 1e-12
    assert plain.range()[1] - plain.range()[0] > 1  # while y itself is wide


def test_the_linear_part_is_bounded_over_the_ball_not_the_box():
    _, coordinates = _forms()
    total = ca.Function("s", [t, u], [ca.sum1(u)])
    form = AffineFunction(total, N, BALL)([0.0], coordinates)[0][0]
    low, high = form.range()
    assert high == pytest.approx(np.sqrt(3), rel=1e-10) and low == pytest.approx(-np.sqrt(3))
    time_only = AffineFunction(ca.Function("b", [t, u], [3 * t]), N, BALL)
    assert time_only([_forms()[0]], coordinates)[0][0].range()[1] == pytest.approx(0.9)


def test_a_square_is_not_negative_and_sin2_plus_cos2_is_one():
    _, coordinates = _forms()
    x = 0.5 * u[0] + 0.3 * u[1]
    f = ca.Function("f", [t, u], [x * x, ca.sin(0.1 * x) ** 2 + ca.cos(0.1 * x) ** 2])
    square, one = (o[0] for o in AffineFunction(f, N, BALL)([0.0], coordinates))
    low, high = square.range()
    assert low == 0 and high >= 0.34  # the largest value is |(0.5, 0.3)|^2
    low, high = one.range()
    assert low <= 1 <= high and high - low < 0.01


def test_if_else_is_decided_on_the_range_or_refused():
    time, coordinates = _forms()
    decided = ca.Function("d", [t, u], [ca.if_else(t > 0.05, u[0], 10 + u[1])])
    form = AffineFunction(decided, N, BALL)([time], coordinates)[0][0]
    assert form.range()[1] == pytest.approx(1.0)
    straddles = ca.Function("s", [t, u], [ca.if_else(t > 0.2, u[0], 10 + u[1])])
    with pytest.raises(UndecidedError, match="undecided"):
        AffineFunction(straddles, N, BALL)([time], coordinates)


def test_what_it_cannot_enclose_is_refused():
    time, coordinates = _forms()
    with pytest.raises(EnclosureError, match="OP_ATAN2|affine arithmetic does not"):
        AffineFunction(ca.Function("a", [t, u], [ca.atan2(u[0], t)]), N, BALL)
    root = AffineFunction(ca.Function("r", [t, u], [ca.sqrt(0.5 + u[0])]), N, BALL)
    with pytest.raises(EnclosureError, match="not finite"):
        root([time], coordinates)  # 0.5 + u0 reaches -0.5 in the ball
    mx = ca.MX.sym("m")
    with pytest.raises(EnclosureError, match="SX function"):
        AffineFunction(ca.Function("m", [mx], [mx]), N, BALL)
    with pytest.raises(EnclosureError, match="`ball` must be"):
        AffineFunction(FUNCTION, N, N + 1)
    with pytest.raises(EnclosureError, match="takes 3 forms"):
        AffineFunction(FUNCTION, N, BALL)([time], coordinates[:2])


def test_an_operation_on_one_form_twice_is_not_taken_for_a_square():
    # fabs, fmin, fmax and if_else return their argument's own form where the ranges
    # decide them, so x / x, x^x and fmin(x, x) reach the node's interval bound with
    # one form twice: the bound is the node's operation, not x^2 (which on x in [2, 3]
    # is [4, 9], and excluded the true 1 of |x| / x)
    x = 2.5 + 0.5 * t + 0.1 * u[0]  # in [1.9, 3.1] on t in [-1, 1] and the ball
    f = ca.Function("same", [t, u], [ca.vertcat(
        ca.fabs(x) / x, ca.fmin(x, x + 1) / x, ca.if_else(x > 1, x, 0) / x, x ** x,
        ca.fmax(ca.fabs(x), x), ca.fmin(ca.fabs(x), x), ca.fabs(x) ** x)])
    _assert_samples_enclosed(f, -1.0, 1.0, seed=2)


def test_quotients_near_a_pole_and_bounds_narrower_than_the_form_hold_their_samples():
    # denominators whose range is wide or reaches near 0, and forms whose interval
    # bound (1 + w^2 >= 1, |x| >= 0) is narrower than their linear part's range, divided
    # and composed
    w = 3 * u[0] + t
    f = ca.Function("poles", [t, u], [ca.vertcat(
        1 / (t - 0.099), u[0] / (1.001 + u[0]), 1 / (1e-6 + u[0] ** 2 + u[1] ** 2 + t),
        (t + u[0]) / (1.05 + u[1] * t), ca.sin(1 / (1 + w ** 2)) / (1 + w ** 2),
        ca.tanh(50 * u[0]) / (1.01 + ca.sin(10 * u[1] + t)), u[2] / (0.01 + ca.fabs(w)),
        ca.sqrt(1 + w ** 2) / (1 + ca.fabs(u[1])))])
    _assert_samples_enclosed(f, seed=3)


def test_an_overflow_leaves_the_bound_never_a_nan_range():
    # 1 / (1.01 - u0) reaches 100 in the ball: the second-order form of the quotient
    # overflows, exp of it is inf - inf, and the range is then the node's bound (it was
    # NaN, which no comparison decides and no sample lies in)
    q = t / (1.01 - u[0])
    f = ca.Function("overflow", [t, u], [ca.exp(-0.18493 * (q / (q + 2)))])
    _assert_samples_enclosed(f, 0.3765844160294005, 1.3765844160294005, seed=4)


def test_a_batch_of_rows_is_each_row_evaluated_alone():
    # rows share the walk of the instructions, never their values: each row of a batch
    # of slices of t has the form (centre, coefficients, error, range) it has alone
    lows, highs = np.array([0.1, 0.15, 0.2, 0.25]), np.array([0.2, 0.3, 0.21, 0.5])
    coordinates = [Affine.symbol(j, N, BALL) for j in range(BALL)]
    f = AffineFunction(FUNCTION, N, BALL)
    together = f([Affine.interval(lows, highs, BALL, N, BALL)], coordinates)[0]
    for k, (low, high) in enumerate(zip(lows, highs, strict=True)):
        alone = f([Affine.interval(low, high, BALL, N, BALL)], coordinates)[0]
        for row, single in zip(together, alone, strict=True):
            # an output free of t is one row for the whole batch
            rows = [np.broadcast_to(v, (4, *np.shape(v)[1:]))[k] for v in
                    (row.c, row.a, row.e, *row.range())]
            for mine, its in zip(rows, (single.c, single.a, single.e, *single.range()),
                                 strict=True):
                assert np.array_equal(mine, its[0])


def test_a_row_that_fails_leaves_the_others_enclosed():
    # t > 0.2 is decided on [0.05, 0.1] and [0.3, 0.4], not on [0.15, 0.25]: that row
    # fails (evaluate names it, the call raises), the others hold their samples
    f = ca.Function("s", [t, u], [ca.if_else(t > 0.2, u[0] * t, 10 + u[1]) + ca.sqrt(t)])
    lows, highs = np.array([0.05, 0.15, 0.3]), np.array([0.1, 0.25, 0.4])
    coordinates = [Affine.symbol(j, N, BALL) for j in range(BALL)]
    time = Affine.interval(lows, highs, BALL, N, BALL)
    outputs, failed = AffineFunction(f, N, BALL).evaluate([time], coordinates)
    assert failed.tolist() == [False, True, False]
    low, high = outputs[0][0].range()
    for k in (0, 2):
        values = [float(f(tk, x)) for tk in (lows[k], highs[k]) for x in _points(40, 6)]
        assert low[k] <= min(values) and max(values) <= high[k]
    with pytest.raises(UndecidedError, match="undecided"):
        AffineFunction(f, N, BALL)([time], coordinates)
    with pytest.raises(EnclosureError, match="same number of rows"):
        AffineFunction(f, N, BALL)([time], [Affine.symbol(0, N, BALL, np.zeros(2)),
                                            *coordinates[1:]])


def _random_expression(rng: np.random.Generator, depth: int) -> ca.SX:
    """A random expression of the torque law's operations in u and t."""
    if depth == 0 or rng.uniform() < 0.2:
        return [u[0], u[1], u[2], t, ca.SX(float(rng.uniform(-2, 2)))][rng.integers(5)]
    k, a = rng.integers(14), _random_expression(rng, depth - 1)
    if k < 5:
        b = _random_expression(rng, depth - 1)
        return [a + b, a - b, a * b, a / (1.5 + ca.sin(b)), ca.fmin(a, b)][k]
    return [ca.sin(a), ca.cos(a), ca.tanh(a), ca.sqrt(1 + a * a), ca.exp(-a * a / 4),
            ca.fabs(a), 1 / (1.2 + ca.cos(a)), ca.atan(a), a * a][k - 5]


@pytest.mark.parametrize("seed", [0, 1])
def test_random_expressions_hold_their_samples_in_every_row(seed):
    # a batch of six slices of t, the ball scaled: each row that does not fail holds
    # the expression at 40 points of its own slice and the ball
    rng = np.random.default_rng(seed)
    lows = np.sort(rng.uniform(-1, 1, 6))
    highs = lows + rng.uniform(0, 0.5, 6)
    scale = rng.uniform(0.05, 1.0)
    time = Affine.interval(lows, highs, BALL, N, BALL)
    coordinates = [Affine.symbol(j, N, BALL, 0.0, scale) for j in range(BALL)]
    for _ in range(30):
        f = ca.Function("f", [t, u], [_random_expression(rng, 5)])
        outputs, failed = AffineFunction(f, N, BALL).evaluate([time], coordinates)
        low, high = (np.broadcast_to(v, (6,)) for v in outputs[0][0].range())
        for k in np.flatnonzero(~failed):
            x = scale * _points(40, seed + k).T
            values = np.array(f(rng.uniform(lows[k], highs[k], (1, 40)), x)).ravel()
            assert low[k] <= values.min() and values.max() <= high[k], (f, k)
