import math

import numpy as np
import pytest

from dcl_sym.controllers.paper.gains import PARAM_NAMES, Gains, param_vector
from dcl_sym.core.params import RobotParams


def test_defaults_are_the_papers_values():
    # §5 of the paper; I is the documented assumption 0.1 kg m^2
    assert RobotParams() == RobotParams(m=3, I=0.1, R=0.25, r=0.3, d=0.1)
    g = Gains()
    assert (g.delta, g.k1, g.k2, g.k3, g.k4) == (1, 2, 2, 2, 3)
    assert (g.sigma1, g.sigma2, g.c1, g.c2, g.kappa, g.mu) == (5, 5, 4, 4, 10, 2000)


def test_parameter_vector_layout():
    p = param_vector(RobotParams(m=7.0), Gains(mu=123.0))
    assert len(p) == len(PARAM_NAMES) == 16
    assert p[PARAM_NAMES.index("m")] == 7.0
    assert p[PARAM_NAMES.index("mu")] == 123.0
    assert PARAM_NAMES[:5] == ("m", "I", "R", "r", "d")


@pytest.mark.parametrize(
    "field, theorem",
    [("delta", "Theorem 1"), ("k1", "Theorem 1"), ("k4", "Theorem 1"),
     ("sigma1", "Theorem 2"), ("c2", "Theorem 2"), ("kappa", "Theorem 2"), ("mu", "Theorem 3")],
)
@pytest.mark.parametrize("bad", [0, -2.0])
def test_gain_conditions_name_field_condition_theorem_value(field, theorem, bad):
    with pytest.raises(ValueError, match=rf"`{field}` must be > 0 \({theorem}\), got {float(bad)}"):
        Gains(**{field: bad})


@pytest.mark.parametrize("field", ["m", "I", "R", "r"])
def test_robot_conditions(field):
    with pytest.raises(ValueError, match=rf"`{field}` must be > 0 \(physics"):
        RobotParams(**{field: 0.0})


def test_offset_d_may_have_any_sign():
    assert RobotParams(d=-0.2).d == -0.2
    assert RobotParams(d=0).d == 0.0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_rejected(bad):
    with pytest.raises(ValueError, match="`k2` must be finite"):
        Gains(k2=bad)
    with pytest.raises(ValueError, match="`d` must be finite"):
        RobotParams(d=bad)


@pytest.mark.parametrize("bad", ["2", None, True])
def test_non_numbers_rejected(bad):
    with pytest.raises(TypeError, match="`mu` must be a real number"):
        Gains(mu=bad)


def test_values_are_stored_as_float_and_frozen():
    g = Gains(k1=np.int64(3))
    assert type(g.k1) is float
    with pytest.raises(AttributeError):
        g.k1 = 5.0  # type: ignore[misc]
