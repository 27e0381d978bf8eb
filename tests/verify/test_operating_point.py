"""The nominal run of the margins (dcl_sym/verify/operating_point.py): the sampled run is
the simulator's, and at gains whose runs track only because the motors saturate the
margins say so with a finite spectral radius instead of an overflow."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dcl_sym import CONTROLLERS
from dcl_sym.errors import MarginError
from dcl_sym.sim.scenario_toml import load_scenario, with_overrides
from dcl_sym.verify.margins import sampled_loop, worst_radius
from dcl_sym.verify.operating_point import MarginOptions, nominal_run

#: A candidate of `dcl-sym tune` on real_robot (its exploration, seed 0) whose runs on
#: the model track (about 47 mm RMS with the sensors' noise, 3.8 % at the limit) while
#: the margins' continuous run, without the motors' limit, diverged in 0.6 s.
GAINS = {"k1": 1.8682805315723694, "k2": 4.7491514523641465, "k3": 3.8519764988574456,
         "k4": 5.385050505244495, "sigma1": 2.0386110051695328,
         "sigma2": 18.125895122102925, "c1": 72.42671501262392, "c2": 6.241009007449926,
         "kappa": 18.217165023507818, "l_v": 195.52196684315098,
         "l_omega": 1125.6158303287432, "mu_v": 8453.194878078468,
         "mu_omega": 8663.793440744788}
RATE, DELAY, LAG, LIMIT = 1000.0, 1, 0.002, 3.0
CONTROLLER = CONTROLLERS["paper_robust"]


@pytest.fixture(scope="module")
def scenario():
    """real_robot with those gains on the model plant (model = plant), from the
    reference at rest, without noise, quantization, jitter or disturbance."""
    base = with_overrides(load_scenario("dcl_sym/sim/scenarios/real_robot.toml"), [
        'plant.engine="model"', 'controller.firmware=""', "plant.I_w=0", "plant.m_w=0",
        "robot.r_left=0.3", "robot.r_right=0.3", "initial.q_e=[0, 0, 0]",
        "sensors.q_noise=[0, 0, 0]", "sensors.nu_noise=[0, 0]", "sensors.encoder_ticks=0",
        "timing.jitter=0", "timing.overrun_every=0", "disturbance.left.base=0",
        "disturbance.right.base=0", "disturbance.left.steps=[]",
        "disturbance.right.steps=[]", "simulation.T=1.0"])
    return replace(base, gains=replace(base.gains, **GAINS))


def _options(scenario, **changes) -> MarginOptions:
    return MarginOptions(reference=scenario.reference, robot=scenario.robot,
                         gains=scenario.gains, points=2, settle=0.6, span=0.4, substeps=2,
                         actuator_lag=LAG, **changes)


@pytest.fixture(scope="module")
def sampled(scenario):
    return _options(scenario, nominal_rate=RATE, nominal_delay=DELAY, torque_limit=LIMIT)


def test_the_sampled_nominal_run_is_the_simulators_run(scenario, sampled, simulator):
    nominal = nominal_run(CONTROLLER, sampled)
    v0, omega0 = (float(x) for x in nominal.X[0][3:5])
    run = simulator.run(with_overrides(scenario, [f"initial.nu=[{v0!r}, {omega0!r}]"]))
    assert np.abs(run.tau).max() > 0.99 * LIMIT  # the start saturates the motors
    times = np.linspace(0.05, 0.95, 10)
    ours = np.array([nominal.at(t)[0:3] for t in times])
    theirs = np.column_stack([np.interp(times, run.t, run.q_e[:, k]) for k in range(3)])
    # the same loop to a tenth of its error's scale (mm): the simulator's first step
    # advances the controller state by dt = 0 and integrates by dopri5, the map by RK4,
    # and the torque's chatter at the limit amplifies such differences
    assert np.abs(theirs).max() > 1e-3
    np.testing.assert_allclose(ours, theirs, atol=3e-4)


def test_saturated_gains_get_a_finite_radius_not_an_overflow(scenario, sampled):
    continuous = nominal_run(CONTROLLER, _options(scenario))
    assert not np.all(np.isfinite(continuous.X))  # no limit: the oscillation grows
    found = sampled_loop(CONTROLLER, RATE, DELAY, "both", sampled)
    assert np.isfinite(found["spectral_radius"]) and found["spectral_radius"] > 1
    assert not found["stable"]  # a limit cycle the motors' limit holds, not a margin


@pytest.mark.parametrize(("changes", "match"), [
    ({"nominal_rate": -1.0}, "`nominal_rate` must be a finite number >= 0"),
    ({"nominal_delay": 1.5}, "`nominal_delay` must be a whole number"),
    ({"torque_limit": 0.0}, "`torque_limit` must be a torque"),
])
def test_bad_nominal_options_are_refused(changes, match):
    with pytest.raises(MarginError, match=match):
        MarginOptions(**changes)


@pytest.mark.parametrize(("changes", "match"), [
    ({"I_w": -1.0}, "`I_w` must be a finite number >= 0 kg m"),
    ({"radii": (0.3,)}, "`radii` must be two wheel radii"),
    ({"odometry": (0.3, 0.0)}, r"`odometry\[1\]` must be a finite number > 0 m"),
])
def test_bad_plants_are_refused(changes, match):
    from dcl_sym import MarginPlant, RobotParams

    with pytest.raises(MarginError, match=match):
        MarginPlant(RobotParams(), **changes)
    with pytest.raises(MarginError, match="`plant` .* needs the sampled nominal run"):
        MarginOptions(plant=MarginPlant(RobotParams()))


def test_the_model_as_the_plant_gives_the_models_margins(scenario, sampled):
    """The plant's own step map with the model's parameters is the model's, bit for bit
    in the radius; a plant that differs changes it."""
    from dcl_sym import MarginPlant

    lags = (DELAY, DELAY)
    model = worst_radius(CONTROLLER, sampled, RATE, lags)[0]
    same = replace(sampled, plant=MarginPlant(scenario.robot))
    assert worst_radius(CONTROLLER, same, RATE, lags)[0] == model
    other = replace(sampled, plant=MarginPlant(replace(scenario.robot, m=3.6),
                                               radii=(0.306, 0.3), odometry=(0.3, 0.3)))
    assert worst_radius(CONTROLLER, other, RATE, lags)[0] != model


def test_the_sampled_run_on_another_plant_is_the_simulators(scenario, simulator):
    """The nominal run on a plant of other mass, offset and left wheel follows the
    simulator's run on that plant, twenty times closer than the model's run does (the
    simulator's dopri5 against RK4, the torque chattering at the limit: 1 mm)."""
    from dcl_sym import MarginPlant

    plant = with_overrides(scenario, ["plant.m=3.6", "plant.d=0.07", "plant.r_left=0.309",
                                      "plant.r_right=0.3"])
    options = _options(plant, nominal_rate=RATE, nominal_delay=DELAY, torque_limit=LIMIT,
                       plant=MarginPlant(plant.plant_params, radii=(0.309, 0.3)))
    nominal = nominal_run(CONTROLLER, options)
    v0, omega0 = (float(x) for x in nominal.X[0][3:5])
    run = simulator.run(with_overrides(plant, [f"initial.nu=[{v0!r}, {omega0!r}]"]))
    times = np.linspace(0.05, 0.95, 10)
    ours = np.array([nominal.at(t)[0:3] for t in times])
    theirs = np.column_stack([np.interp(times, run.t, run.q_e[:, k]) for k in range(3)])
    model = nominal_run(CONTROLLER, replace(options, plant=None))
    other = np.array([model.at(t)[0:3] for t in times])
    assert np.abs(other - theirs).max() > 20 * np.abs(ours - theirs).max()
    np.testing.assert_allclose(ours, theirs, atol=1e-3)


def test_the_encoders_map_is_the_sensors_count():
    """S_nu of each wheel's turn counted with the model's radii (as dcl_sampled.c's
    encoders): a straight run on a left wheel 3 % large reads each rim at r_model /
    r_plant, so slower and turning right; the model's own wheels read true."""
    from dcl_sym import MarginPlant, RobotParams

    robot = RobotParams()
    S = MarginPlant(robot, radii=(0.309, 0.3), odometry=(0.3, 0.3)).encoder_map(robot)
    rim = 0.3 / 0.309  # the left rim read for a true 1 m/s
    np.testing.assert_allclose(S @ [1.0, 0.0], [(rim + 1) / 2, (1 - rim) / (2 * robot.R)])
    np.testing.assert_allclose(S @ [0.0, 1.0], [robot.R * (1 - rim) / 2, (1 + rim) / 2])
    same = MarginPlant(robot, radii=(0.303, 0.297), odometry=(0.303, 0.297))
    np.testing.assert_allclose(same.encoder_map(robot), np.eye(2), atol=1e-15)
    assert (MarginPlant(robot).encoder_map(robot) == np.eye(2)).all()  # measured true


def test_held_entries_leave_the_sampled_loop(sampled):
    """A held entry of the controller state (an adaptive estimate, frozen) takes its row
    and column out of the step map's Jacobian; a name not in the state is refused."""
    from dcl_sym.verify.margins import _step_jacobians

    [(_, J)] = _step_jacobians(CONTROLLER, replace(sampled, points=1), RATE, (0, 0), 2)
    [(_, K)] = _step_jacobians(CONTROLLER, replace(sampled, points=1, held=("int_e_v",)),
                               RATE, (0, 0), 2)
    k = 5 + CONTROLLER.state_names.index("int_e_v")  # after q_e and nu
    kept = [i for i in range(len(J)) if i != k]
    np.testing.assert_array_equal(K, J[np.ix_(kept, kept)])
    with pytest.raises(MarginError, match=r"`held` names \['eps_hat_l'\], not in the state"):
        _step_jacobians(CONTROLLER, replace(sampled, held=("eps_hat_l",)), RATE, (0, 0), 2)
