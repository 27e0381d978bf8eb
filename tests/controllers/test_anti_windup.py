import math

import casadi as ca
import pytest

from dcl_sym.controllers.anti_windup import excess, excess_function

INF = math.inf


@pytest.mark.parametrize(("tau", "tau_max", "expected"), [
    ([90.0, -70.0], [80.0, 80.0], 10.0),     # left beyond by 10 N m
    ([90.0, -100.0], [80.0, 80.0], 30.0),    # both beyond: the sum
    ([-80.0, 80.0], [80.0, 80.0], 0.0),      # at the limits: no excess
    ([1e6, -1e6], [INF, INF], 0.0),          # no limits
    ([math.nan, 0.0], [80.0, 80.0], 0.0),    # a NaN torque adds nothing (as in the C)
])
def test_excess_over_the_limits(tau, tau_max, expected):
    assert float(excess_function()(tau, tau_max)) == expected
    assert float(ca.evalf(excess(ca.DM(tau), ca.DM(tau_max)))) == expected
