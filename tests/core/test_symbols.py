import casadi as ca
import pytest

from dcl_sym.controllers.paper import symbols as paper_sym
from dcl_sym.core import symbols as sym


@pytest.mark.parametrize("module", [sym, paper_sym], ids=["core", "paper"])
def test_python_names_equal_casadi_names(module):
    for name in module.__all__:
        value = getattr(module, name)
        if isinstance(value, ca.SX) and value.is_scalar() and value.is_symbolic():
            assert value.name() == name


def test_each_shared_symbol_is_defined_once():
    # the paper's symbol set re-exports the shared symbols: the same objects, not twins
    for name in sym.__all__:
        assert getattr(paper_sym, name) is getattr(sym, name), name
    own = set(paper_sym.__all__) - set(sym.__all__)
    assert own and not own & set(vars(sym))


def test_vectors_stack_their_components():
    assert [s.name() for s in ca.vertsplit(sym.q_e)] == ["x_e", "y_e", "theta_e"]
    assert [s.name() for s in ca.vertsplit(sym.tau)] == ["tau_l", "tau_r"]
    assert list(sym.ROBOT_SYMBOLS) == ["m", "I", "R", "r", "d"]
