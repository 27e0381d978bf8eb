import casadi as ca

from dcl_sym import symbols as sym
from dcl_sym.params import PARAM_NAMES


def test_python_names_equal_casadi_names():
    for name in sym.__all__:
        value = getattr(sym, name)
        if isinstance(value, ca.SX) and value.is_scalar() and value.is_symbolic():
            assert value.name() == name


def test_parameter_vector_follows_the_documented_layout():
    assert [s.name() for s in ca.vertsplit(sym.p)] == list(PARAM_NAMES)
    assert sym.POSITIVE == frozenset(PARAM_NAMES) - {"d"}


def test_vectors_stack_their_components():
    assert [s.name() for s in ca.vertsplit(sym.q_e)] == ["x_e", "y_e", "theta_e"]
    assert [s.name() for s in ca.vertsplit(sym.tau)] == ["tau_l", "tau_r"]
