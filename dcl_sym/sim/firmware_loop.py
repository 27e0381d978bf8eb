"""The shipped firmware step in a simple sampled closed loop: the step called at a fixed
rate on a simulated robot, the torque held over each sample (one RK4 step of the plant).
The tests and ``make firmware`` (its measurement samples) use it; a full sampled
simulation with sensors is :class:`dcl_sym.sim.simulator.Simulator`'s.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..controllers.closed_loop import plant_state, reference_input
from ..controllers.layout import PLANT_STATE, REFERENCE
from ..runtime.firmware import FirmwareController
from .limits import scenario_params
from .simulator import initial_state
from .timeline import disturbance

__all__ = ["first_output", "principal_angle", "run_firmware_loop"]


def principal_angle(angle: float) -> float:
    """The angle wrapped to (-pi, pi], as an IMU reports it."""
    return math.pi - (math.pi - angle) % (2 * math.pi)


def first_output(out) -> np.ndarray:
    """The first output of a CompiledFunction (list of arrays) or a casadi.Function (DM)
    as a flat array."""
    value = out[0] if isinstance(out, (list, tuple)) else out
    return np.array(value.full() if isinstance(value, ca.DM) else value, dtype=float).ravel()


def run_firmware_loop(controller: FirmwareController, scenario, plant, reference, *,
                      rate: float = 1000.0, wrapped: bool = False,
                      stall: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """The firmware step sampled at ``rate`` [Hz] on a simulated robot, the torque held
    over each sample (one RK4 step of ``plant`` per sample).

    Parameters
    ----------
    controller : FirmwareController
        Reset before the run.
    scenario : dcl_sym.Scenario
        Initial state, disturbance, plant parameters and horizon ``T`` [s].
    plant : callable
        ``(t, Y, tau, tau_d, p_plant, h) -> Y_next``, Y = [x, y, theta, v, omega, theta_r]
        (``dcl_plant_rk4_<reference>``, compiled or as a CasADi function).
    reference : callable
        ``t -> signals`` (``dcl_reference_<reference>``).
    wrapped : bool
        Feed theta and theta_r wrapped to (-pi, pi] (firmware style) instead of
        continuous.
    stall : (t0, t1), optional
        Hold the wheels still on [t0, t1) [s]: the robot does not move whatever the torque.

    Returns
    -------
    dict of numpy.ndarray
        ``t`` (N,), ``Y`` (N, 6) at the samples, ``tau`` (N, 2) applied, ``tau_demand``
        (N, 2), ``xc`` (N, n_state) after each step, ``theta_e`` (N,), ``status`` (N,),
        ``saturated`` (N,), ``held`` (N,).
    """

    period = 1.0 / rate
    n = math.ceil(scenario.T * rate - 1e-9)
    _, p_plant = scenario_params(scenario)
    Y, _ = plant_state(scenario.descriptor, initial_state(scenario))
    q_of, nu_of, heading = PLANT_STATE["q"], PLANT_STATE["nu"], PLANT_STATE["theta_r"]
    theta, theta_r = PLANT_STATE.index("theta"), REFERENCE.index("theta_r")
    controller.reset()
    rec: dict[str, list] = {k: [] for k in ("t", "Y", "tau", "tau_demand", "xc", "theta_e",
                                             "status", "saturated", "held")}
    for k in range(n):
        t = k * period
        signals = first_output(reference(np.array([t])))
        q, ref = Y[q_of].copy(), reference_input(signals, Y[heading])
        if wrapped:
            q[theta] = principal_angle(q[theta])
            ref[theta_r] = principal_angle(ref[theta_r])
        res = controller.step(q, Y[nu_of], ref, period if k else 0.0)
        for key, value in (("t", t), ("Y", Y.copy()), ("tau", res.tau),
                           ("tau_demand", res.tau_demand), ("xc", controller.xc),
                           ("theta_e", res.theta_e), ("status", int(res.status)),
                           ("saturated", res.saturated), ("held", res.held)):
            rec[key].append(value)
        tau_d = disturbance(scenario, np.array([t + period / 2]))[0]
        Y_next = first_output(plant(np.array([t]), Y, res.tau, tau_d, p_plant, np.array([period])))
        if stall and stall[0] <= t < stall[1]:
            Y_next[q_of], Y_next[nu_of] = Y[q_of], 0.0
        Y = Y_next
    return {k: np.array(v) for k, v in rec.items()}
