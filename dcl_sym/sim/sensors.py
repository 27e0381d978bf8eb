"""The sensors of a sampled run: what the controller step is given at each sample."""

from __future__ import annotations

import math

import numpy as np

from .scenario import Scenario

__all__ = ["SensorModel"]


class SensorModel:
    """What the sensors of :class:`dcl_sym.sim.scenario.Sensors` measure at each sample.

    :meth:`measure` is called at each sample with the true plant state Y (in order) and
    returns the measured (q, nu) the step is given: that of sample max(k - delay, 0).
    :meth:`advance` is given the plant's solution over the interval that follows, from
    which the wheel angles are integrated: the turn of the wheels is exact (the change
    of theta), their mean travel the trapezoid of v over the integrator's steps.
    """

    def __init__(self, scenario: Scenario) -> None:
        sensors = scenario.sensors
        self.q_noise, self.nu_noise = np.array(sensors.q_noise), np.array(sensors.nu_noise)
        self.noisy = bool(self.q_noise.any() or self.nu_noise.any())
        self.rng = np.random.default_rng(sensors.seed)
        self.delay = sensors.delay
        self.ticks = sensors.encoder_ticks
        plant, robot = scenario.plant_params, scenario.robot
        self.plant_R, self.plant_r = plant.R, plant.r
        self.R, self.r = robot.R, robot.r
        self.phi = np.zeros(2)        # true wheel angles (left, right) [rad], 0 at t = 0
        self.counts = np.zeros(2)     # encoder counts at the last sample
        self.t_last: float | None = None
        self.history: list[tuple[np.ndarray, np.ndarray]] = []

    def measure(self, t: float, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q, nu = Y[0:3].copy(), Y[3:5].copy()
        if self.ticks:
            nu = self._encoders(t)
        if self.noisy:
            z = self.rng.standard_normal(5)
            q += self.q_noise * z[0:3]
            nu = nu + self.nu_noise * z[3:5]
        self.history.append((q, nu))
        return self.history[max(len(self.history) - 1 - self.delay, 0)]

    def _encoders(self, t: float) -> np.ndarray:
        """nu from the change of the wheels' counts since the last sample (0 at the
        first sample: there is no earlier count)."""
        resolution = 2 * math.pi / self.ticks
        counts = np.floor(self.phi / resolution)
        if self.t_last is None:
            speeds = np.zeros(2)
        else:
            speeds = (counts - self.counts) * resolution / (t - self.t_last)
        self.counts, self.t_last = counts, t
        # phi_dot_l = (v - R omega) / r, phi_dot_r = (v + R omega) / r
        return np.array([self.r * (speeds[0] + speeds[1]) / 2,
                         self.r * (speeds[1] - speeds[0]) / (2 * self.R)])

    def set_wheel_angles(self, phi: np.ndarray) -> None:
        """The true wheel angles [rad] (left, right), from a plant that has them (MuJoCo),
        instead of integrating them with :meth:`advance`."""
        self.phi = np.array(phi, dtype=float)

    def advance(self, t: np.ndarray, Y: np.ndarray) -> None:
        """Integrate the true wheel angles over one interval of the plant's solution
        (times t, states Y, the interval's start and end included)."""
        travel = float(np.sum(np.diff(t) * (Y[1:, 3] + Y[:-1, 3]) / 2))
        turn = float(Y[-1, 2] - Y[0, 2])
        self.phi += np.array([travel - self.plant_R * turn,
                              travel + self.plant_R * turn]) / self.plant_r
