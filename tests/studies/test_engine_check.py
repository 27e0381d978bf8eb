"""The independent check of the model (M, V_m with the offset d, B and its sign) by
MuJoCo: with friction that no wheel overcomes, the two engines agree open loop and in
the paper's closed loop; a robot built with its wheels swapped or its offset reversed
does not, so the check can fail."""

from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides

pytest.importorskip("mujoco")

from dcl_sym.sim.mujoco_plant import mjcf  # noqa: E402
from dcl_sym.studies.engine_check import closed_loop_check, open_loop_check  # noqa: E402

#: Wheels with mass and spin inertia, known to both engines.
WHEELS = with_overrides(paper_scenario(), ["plant.I_w=0.01", "plant.m_w=0.2"])


def _swapped_wheels(xml: str) -> str:
    """The left motor on the right wheel and the right motor on the left one: the turn's
    sign convention reversed."""
    return (xml.replace('joint="phi_l"', 'joint="SWAP"').replace('joint="phi_r"', 'joint="phi_l"')
            .replace('joint="SWAP"', 'joint="phi_r"'))


@pytest.fixture(scope="module")
def agreed():
    return open_loop_check(WHEELS)


def test_open_loop_the_engines_agree_without_slip(agreed):
    assert agreed["path"] > 30  # m in 5 s
    assert agreed["position_pct"] < 0.5
    assert agreed["heading"] < 2e-3
    assert agreed["peak_wheel_slip"] < 1e-5 and agreed["peak_side_slip"] < 1e-3


def test_halving_mujocos_step_changes_nothing_that_matters(agreed):
    halved = open_loop_check(with_overrides(WHEELS, ["plant.timestep=5e-5"]))
    gap = np.max(np.hypot(*(halved["mujoco"][:, 1:3] - agreed["mujoco"][:, 1:3]).T))
    assert gap < 1e-3 * agreed["position"] + 1e-4


@pytest.mark.parametrize("wrong", ["wheels swapped", "offset reversed", "wheel inertia"])
def test_a_wrong_robot_fails_the_open_loop_check(wrong):
    plant, physics = WHEELS.plant_params, WHEELS.physics
    scenario, xml = WHEELS, None
    if wrong == "wheels swapped":
        xml = _swapped_wheels(mjcf(plant, physics))
    elif wrong == "offset reversed":
        xml = mjcf(replace(plant, d=-plant.d), physics)
    else:  # the model without the wheels' spin inertia that MuJoCo has
        xml, scenario = mjcf(plant, physics), with_overrides(WHEELS, ["plant.I_w=0"])
    assert open_loop_check(scenario, xml=xml)["position_pct"] > 5


@pytest.mark.slow
def test_the_papers_closed_loop_agrees_on_both_engines(simulator):
    scenario = with_overrides(paper_scenario(), ["simulation.controller_rate=1000"])
    model = simulator.run(scenario, record=False)
    engine = simulator.run(with_overrides(scenario, ["plant.engine=mujoco"]), record=False)
    check = closed_loop_check(model, engine)
    assert check["position"] < 1e-3
    assert check["torque_pct"] < 1.0
