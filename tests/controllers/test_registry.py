"""The controller seam: the descriptor, the registry, and the guide's example of a new
controller (run as printed)."""

import math
import re

import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS, Controller, Laws, controller
from dcl_sym.controllers.closed_loop import (
    ClosedLoop,
    plant_vector,
    reference_function,
    state_names,
)
from dcl_sym.controllers.paper.gains import Gains
from dcl_sym.core import symbols as sym
from dcl_sym.core.model import reduced_coriolis, reduced_inertia
from dcl_sym.core.reference import REFERENCES
from dcl_sym.errors import ParameterError
from tests.conftest import ROOT

#: The guide page that shows how to add a controller (its example runs here).
GUIDE = ROOT / "docs" / "guide" / "controllers.md"


def test_registry_lists_the_known_names_for_an_unknown_one():
    assert list(CONTROLLERS)[:2] == ["paper", "paper_printed"]
    with pytest.raises(ParameterError, match="unknown controller 'best'; known: paper, "):
        controller("best")


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_descriptor_is_consistent(name):
    c = CONTROLLERS[name]
    assert c.name == name and c.description and c.source
    p = c.param_vector()
    assert p.shape == (5 + len(c.gain_names),) and c.param_names[:5] == ("m", "I", "R", "r", "d")
    assert c.gain_symbols.numel() == len(c.gain_names)
    assert c.state_symbols.numel() == len(c.state)
    assert set(c.integrators) <= set(c.state_names) and set(c.estimate) <= set(c.state_names)
    assert c.positive_gains <= set(c.gain_names)
    assert c.heading_period in (2 * math.pi, 4 * math.pi)
    with pytest.raises(TypeError, match=f"controller `{name}` takes"):
        c.param_vector(gains=object())


def test_descriptor_refuses_a_bad_layout():
    with pytest.raises(ValueError, match="must be an identifier, got 'a b'"):
        Controller("a b", "", "", Gains, (), lambda: None)
    with pytest.raises(ValueError, match=r"integrators \['z'\] are not in its state"):
        Controller("x", "", "", Gains, (("y", "m"),), lambda: None, integrators=("z",))
    bad = Controller("x", "", "", Gains, (), lambda: Laws(ca.SX.zeros(3), ca.SX(0, 1),
                                                          ca.SX.zeros(2)))
    with pytest.raises(ValueError, match="`tau` must have 2 entries, got 3"):
        _ = bad.built


def test_symbols_are_matched_by_their_own_names():
    k1, tau_hat_l = ca.SX.sym("k1"), ca.SX.sym("tau_hat_l")
    c = Controller("x", "", "", Gains, (("tau_hat_l", "N m"),), lambda: None,
                   symbols=(tau_hat_l, k1))
    assert ca.is_equal(c.gain_symbols[c.gain_names.index("k1")], k1)
    assert ca.is_equal(c.state_symbols[0], tau_hat_l)
    with pytest.raises(ParameterError, match=r"`symbols` must be scalar SX symbols, each "
                                             r"named as its gain or state entry"):
        Controller("x", "", "", Gains, (), lambda: None, symbols={"k1": k1})
    with pytest.raises(ParameterError, match=r"got unknown \['kk'\], repeated \['k1'\]"):
        Controller("x", "", "", Gains, (), lambda: None,
                   symbols=(k1, ca.SX.sym("k1"), ca.SX.sym("kk")))


@pytest.mark.parametrize("bounds, match", [
    ({"k9": (1.0, 2.0)}, r"`gain_bounds` names 'k9', not a gain of it"),
    ({"k1": (3.0, 5.0)}, r"`gain_bounds\['k1'\]` must be finite with 0 < low <= default "
     r"\(2.0\) <= high, got \(3.0, 5.0\)"),
    ({"k1": (0.0, 5.0)}, r"0 < low"),
    ({"k1": (1.0, math.inf)}, r"must be finite"),
])
def test_descriptor_refuses_bad_gain_bounds(bounds, match):
    with pytest.raises(ParameterError, match=match):
        Controller("x", "", "", Gains, (), lambda: None, gain_bounds=bounds)


def test_every_controller_declares_bounds_of_its_gains():
    for c in CONTROLLERS.values():
        assert c.gain_bounds and set(c.gain_bounds) <= set(c.gain_names), c.name


def _guide_example() -> dict:
    text = GUIDE.read_text()
    start = text.index("**Adding a controller**")
    code = re.search(r"```python\n(.*?)```", text[start:], re.S).group(1)
    namespace: dict = {}
    exec(compile(code, str(GUIDE), "exec"), namespace)  # noqa: S102 - our own docs
    return namespace


def test_the_guide_example_is_a_working_controller():
    example = _guide_example()["PROPORTIONAL"]
    assert example.param_names[5:] == ("k_x", "k_y", "k_tau")
    assert example.positive_gains == {"k_x", "k_y", "k_tau"}
    with pytest.raises(ValueError, match="`k_y` must be > 0 \\(positive gain\\), got -1.0"):
        example.gains(k_y=-1.0)
    # closed loop on the circle from a small error, no disturbance: the error falls
    reference = REFERENCES["circle"]
    rhs = ClosedLoop(reference, example).rate()
    assert len(state_names(example)) == 6
    t, X = ca.SX.sym("t"), ca.SX.sym("X", 6)
    plant = plant_vector([3.0, 0.1, 0.25, 0.3, 0.1])  # no wheel inertia, no limit
    ode = rhs(t, X, ca.DM.zeros(2), example.param_vector(), plant)
    integrator = ca.integrator("i", "cvodes", {"x": X, "t": t, "ode": ode}, 0, [8.0])
    r0 = np.array(reference_function(reference)(0.0)).ravel()
    X0 = np.array([r0[0] - 0.1, r0[1] + 0.1, r0[8], 0, 0, r0[8]])
    end = np.array(integrator(x0=X0)["xf"]).ravel()
    r8 = np.array(reference_function(reference)(8.0)).ravel()
    assert np.hypot(end[0] - r8[0], end[1] - r8[1]) < 0.02 < np.hypot(0.1, 0.1)


@pytest.mark.parametrize("name", ["kanayama_ct", "deluca_ct"])
def test_computed_torque_on_the_reference_is_the_feedforward(name):
    # zero posture and velocity error: tau = M_bar nu_r_dot + V_bar nu_r (body frame)
    c = CONTROLLERS[name]
    body = ca.SX.zeros(3)
    feedforward = reduced_inertia(body) @ sym.nu_r_dot + reduced_coriolis(body, sym.nu_r) @ sym.nu_r
    on_reference = ca.substitute(c.built.tau, ca.vertcat(sym.q_e, sym.nu),
                                 ca.vertcat(ca.SX.zeros(3), sym.nu_r))
    difference = ca.Function("d", [sym.nu_r, sym.nu_r_dot, sym.nu_r_ddot, c.p],
                             [on_reference - feedforward])
    rng = np.random.default_rng(1)
    for _ in range(5):
        args = [rng.uniform(-2, 2, size=2) for _ in range(3)]
        assert np.abs(np.array(difference(*args, c.param_vector()))).max() < 1e-12
