import casadi as ca

from dcl_sym.controllers.paper import symbols as sym
from dcl_sym.controllers.paper.gains import PARAM_NAMES


def test_parameter_vector_follows_the_documented_layout():
    assert [s.name() for s in ca.vertsplit(sym.p)] == list(PARAM_NAMES)
    assert sym.POSITIVE == frozenset(PARAM_NAMES) - {"d"}
