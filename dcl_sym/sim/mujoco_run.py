"""A sampled run on the MuJoCo plant (``[plant] engine = "mujoco"``): the controller
step, as on hardware, at each sample k / rate, given what the sensors measure (the
posture from the chassis joints, the velocity or the wheel encoders from MuJoCo's wheel
angles), the torque held while MuJoCo steps the robot to the next sample.

The result has the usual arrays and metrics; its solution is every MuJoCo step.  The
reference heading theta_r is the reference's heading unwrapped along the samples (the
model's loop integrates it from omega_r: the same continuous angle).  Two outputs are
the engine's own: ``phi`` (N, 2), the wheel angles [rad], and ``slip`` (N, 3), each
wheel's rim speed less its hub's ground speed and the axle midpoint's sideways speed
[m/s] (all 0 for wheels that roll without slipping).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..controllers.closed_loop import plant_state, reference_function, reference_input
from ..controllers.layout import MUJOCO_ROW, PLANT_STATE, SIGNALS
from ..core import symbols as sym
from ..core.reference import REFERENCES
from ..core.tracking import error_transform
from .actuators import ActuatorModel
from .mujoco_plant import MujocoPlant
from .results import MEASUREMENT_UNITS, SimulationResult
from .scenario import Scenario
from .sensors import SensorModel
from .timeline import disturbance, record_times, sample_times, segments
from .timing import skipped

__all__ = ["run_mujoco"]

_error_fun = ca.Function("q_e", [sym.q, sym.q_r], [error_transform(sym.q, sym.q_r)])


def _wrap(angle: float) -> float:
    return float(np.arctan2(np.sin(angle), np.cos(angle)))


def run_mujoco(scenario: Scenario, step, X0: np.ndarray, record: bool,
               actuators: ActuatorModel, sensors: SensorModel | None = None
               ) -> tuple[SimulationResult, SimulationResult | None]:
    """(solution, record or None) of ``scenario`` on MuJoCo.

    ``step`` is the sampled controller step ``(t, q, nu, ref, xc, dt) -> (tau, xc_new,
    nu_c, extras)`` (:meth:`dcl_sym.sim.simulator.Simulator._sampled_step`), ``X0`` the
    closed-loop state at t = 0 (posture, velocity, controller state, theta_r),
    ``actuators`` the actuator stage, ``sensors`` the model of the scenario's sensors
    (None: they measure the truth).  The timing stage's instants and overruns
    (:mod:`dcl_sym.sim.timing`) as in the compiled loop."""
    plant = MujocoPlant(scenario.plant_params, scenario.physics,
                        radii=scenario.plant_wheels.radii(scenario.plant_params.r))
    Y, xc = plant_state(scenario.descriptor, X0)
    plant.reset(Y[PLANT_STATE["q"]], Y[PLANT_STATE["nu"]])
    reference = reference_function(REFERENCES[scenario.reference])
    samples = sample_times(scenario)
    overran = skipped(scenario.timing, len(samples) - 1)
    theta_r, last = float(Y[PLANT_STATE["theta_r"]]), 0.0
    heading = theta_r  # the reference's principal heading at the last sample
    blocks, held = [], []
    for k in range(len(samples) - 1):
        t0, t1 = samples[k], samples[k + 1]
        signals = np.array(reference(t0)).ravel()
        principal = float(signals[SIGNALS["theta_r0"]])
        theta_r += _wrap(principal - heading)
        heading = principal
        now = plant.state()
        if k == 0 or overran is None or not overran[k]:  # else the step overran: all held
            Y = np.concatenate([now[MUJOCO_ROW.through("q", "nu")], [theta_r]])
            dt = t0 - last
            if sensors is None:
                q, nu = Y[PLANT_STATE["q"]], Y[PLANT_STATE["nu"]]
            else:
                sensors.set_wheel_angles(now[MUJOCO_ROW["phi"]])
                q, nu, elapsed = sensors.measure(t0, Y)
                dt = elapsed if sensors.state.timed else dt
            command, xc, nu_c, extra = step(t0, q, nu, reference_input(signals, theta_r), xc,
                                            dt)
            last = t0
        applied = actuators.apply(t0 - samples[k - 1] if k else 0.0, t1 - t0, command)
        breaks, tau_d = segments(scenario, t0, t1)
        rows = [now, *(plant.advance(b, applied, d)
                       for b, d in zip(breaks[1:], tau_d, strict=True))]
        block = np.vstack(rows)
        # the interval's start (the new torque) and its steps; its end is the next start
        blocks.append(block if k == len(samples) - 2 else block[:-1])
        measured = () if sensors is None else (np.array(q), np.array(nu))
        held.append((applied, xc, nu_c, *extra, *measured))
    states = np.vstack(blocks)
    counts = [len(b) for b in blocks]
    columns = [np.array(column) for column in zip(*held, strict=True)]
    values = [np.repeat(column, counts, axis=0) for column in columns]
    solution = _result(scenario, states, values, len(states) - 1)
    if not record or scenario.record_dt <= 0:
        return solution, None
    t_rec = record_times(scenario)
    index = np.clip(np.searchsorted(samples, t_rec, side="right") - 1, 0, len(held) - 1)
    rows = np.column_stack([np.interp(t_rec, states[:, 0], states[:, j])
                            for j in range(states.shape[1])])
    rec_values = [column[index] for column in columns]
    return solution, _result(scenario, rows, rec_values, solution.steps)


def _result(scenario: Scenario, states: np.ndarray, values: list, steps: int
            ) -> SimulationResult:
    """The run's arrays from MuJoCo's states (rows of :meth:`MujocoPlant.state`) and the
    held controller outputs (tau, xc, nu_c, *outputs, *measurements) at each row."""
    t, q, nu = (states[:, MUJOCO_ROW[name]] for name in ("t", "q", "nu"))
    signals = np.array(reference_function(REFERENCES[scenario.reference]).map(len(t))(t)).T
    principal = signals[:, SIGNALS["theta_r0"]]
    theta_r = principal[0] + np.unwrap(principal - principal[0])
    q_r = np.column_stack([signals[:, SIGNALS["p_r"]], theta_r])
    q_e = np.array(_error_fun.map(len(t))(q.T, q_r.T)).T
    tau, xc, nu_c, *extra = values
    names = list(scenario.descriptor.built.outputs)
    if not scenario.sensors.ideal:
        names += list(MEASUREMENT_UNITS)
    outputs = {**dict(zip(names, extra, strict=True)), "phi": states[:, MUJOCO_ROW["phi"]],
               "slip": states[:, MUJOCO_ROW["slip"]]}
    return SimulationResult(scenario, t, q, q_r, q_e, nu, nu_c, tau, disturbance(scenario, t),
                            xc, outputs, steps)
