import math

import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.errors import ParameterError, ParameterTypeError
from dcl_sym.runtime.firmware import FirmwareController, Status

REF = [0.0, 0.0, 0.2, 1.1, 0.5, 0.0, 0.0, 0.0, 0.0]


@pytest.fixture(scope="module")
def step(tmp_path_factory):
    return FirmwareController("f64", cache_dir=tmp_path_factory.mktemp("firmware_cache"))


def test_a_parameter_vector_of_the_wrong_length_is_refused_before_the_c(step):
    p = list(CONTROLLERS["paper"].param_vector())
    assert step.init(p, [math.inf, math.inf], 1e-3) == Status.OK
    # the C reads every entry: a short p would be read past its end
    for short in (p[:1], p[:-1], [*p, 0.0]):
        with pytest.raises(ParameterError, match=f"`p` must have {len(p)} values, got "
                           f"{len(short)}"):
            step.init(short, [math.inf, math.inf], 1e-3)
    with pytest.raises(ParameterError, match="`tau_max` must have 2 values, got 1"):
        step.init(p, [10.0], 1e-3)
    with pytest.raises(ParameterTypeError, match="`p` must be a sequence of"):
        step.init(None, [10.0, 10.0], 1e-3)


@pytest.mark.parametrize("q, nu, ref, message", [
    ([0.0, 0.0], [1.0, 0.0], REF, "`q` must have 3 values, got 2"),
    ([0.0, 0.0, 0.0], [1.0], REF, "`nu` must have 2 values, got 1"),
    ([0.0, 0.0, 0.0], [1.0, 0.0], REF[:3], "`ref` must have 9 values, got 3"),
    (5.0, [1.0, 0.0], REF, "`q` must be a sequence of 3 numbers, got 5.0"),
])
def test_a_step_input_of_the_wrong_length_is_named(step, q, nu, ref, message):
    with pytest.raises(ParameterError, match=message):
        step.step(q, nu, ref, 1e-3)
