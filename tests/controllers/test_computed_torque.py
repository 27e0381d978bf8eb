"""The computed-torque inner loop shared by ``kanayama_ct`` and ``deluca_ct``."""

import math

import numpy as np
import pytest

from dcl_sym.controllers._computed_torque import backstepping_term, nu_c_rate
from dcl_sym.controllers.kanayama import kanayama_V
from dcl_sym.core import symbols as sym
from tests.conftest import numeric


def test_backstepping_term_is_the_cross_term():
    term = backstepping_term(kanayama_V(sym.q_e))
    np.testing.assert_allclose(numeric(term, x_e=0.3, y_e=-0.7, theta_e=1.2, K_y=64.0),
                               [0.3, math.sin(1.2) / 64.0])


def test_nu_c_rate_refuses_a_command_that_depends_on_nu():
    with pytest.raises(ValueError, match="must not depend on the measured velocity"):
        nu_c_rate(sym.nu * 2)
