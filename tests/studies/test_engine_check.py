"""The independent check of the model (M, V_m with the offset d, B and its sign) by
MuJoCo: with friction that no wheel overcomes, the two engines agree open loop and in
the paper's closed loop; a robot built with its wheels swapped or its offset reversed
does not, so the check can fail."""

import numpy as np
import pytest

from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides

pytest.importorskip("mujoco")

from dcl_sym.studies.compare_rows import (  # noqa: E402
    SCENARIOS,
    compare_rows,
    resolve_scenarios,
)
from dcl_sym.studies.engine_check import (  # noqa: E402
    closed_loop_check,
    open_loop_check,
    wrong_robots,
)

#: Wheels with mass and spin inertia, known to both engines.
WHEELS = with_overrides(paper_scenario(), ["plant.I_w=0.01", "plant.m_w=0.2"])
#: Seconds of open-loop driving: the demo torques' first 2 s (7 m of path, speeding up
#: and turning; the wrong robots miss by 7 % to 100 % of it, as they do over 5 s).
T_OPEN = 2.0


@pytest.fixture(scope="module")
def agreed():
    return open_loop_check(WHEELS, T=T_OPEN)


def test_open_loop_the_engines_agree_without_slip(agreed):
    assert agreed["path"] > 5  # m in 2 s
    assert agreed["position_pct"] < 0.5
    assert agreed["heading"] < 2e-3
    assert agreed["peak_wheel_slip"] < 1e-5 and agreed["peak_side_slip"] < 1e-3


def test_halving_mujocos_step_changes_nothing_that_matters(agreed):
    halved = open_loop_check(with_overrides(WHEELS, ["plant.timestep=5e-5"]), T=T_OPEN)
    gap = np.max(np.hypot(*(halved["mujoco"][:, 1:3] - agreed["mujoco"][:, 1:3]).T))
    assert gap < 1e-3 * agreed["position"] + 1e-4


@pytest.mark.parametrize("wrong", list(wrong_robots(WHEELS)))
def test_a_wrong_robot_fails_the_open_loop_check(wrong):
    scenario, xml = wrong_robots(WHEELS)[wrong]
    assert open_loop_check(scenario, xml=xml, T=T_OPEN)["position_pct"] > 5


@pytest.mark.slow
def test_the_papers_closed_loop_agrees_on_both_engines(simulator):
    scenario = with_overrides(paper_scenario(), ["simulation.controller_rate=1000"])
    model = simulator.run(scenario, record=False)
    engine = simulator.run(with_overrides(scenario, ["plant.engine=mujoco"]), record=False)
    check = closed_loop_check(model, engine)
    assert check["position"] < 1e-3
    assert check["torque_pct"] < 1.0


def test_mujoco_slip_is_a_comparison_scenario_with_the_slip_in_its_rows(simulator):
    assert "mujoco_slip" not in SCENARIOS  # `all` needs no extra
    [(label, scenario)] = resolve_scenarios("mujoco_slip")
    assert scenario.physics.engine == "mujoco" and scenario.physics.friction == 0.8
    rows, _ = compare_rows(simulator, ["kanayama_pi"], [(label, scenario)], record=False)
    [row] = rows
    assert row["status"] == "ok"
    assert row["peak_wheel_slip"] > 0.1 and row["slip_time"] > 0.05  # the PI loop spins them
    assert row["rms_position_error"] < 5e-3  # and recovers
