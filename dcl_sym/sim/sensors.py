"""The sensors of a sampled run: what the controller step is given at each sample.

The model itself is C (``dcl_sensors`` of ``dcl_sym/codegen/csrc/dcl_sampled.c``), so
that the compiled sampled loop measures in C what a Python loop (the MuJoCo plant's)
measures through :class:`SensorModel`; the noise is drawn here, with NumPy."""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from ..codegen.build import load_library
from ..errors import SimulationError
from .scenario import Scenario

__all__ = ["SensorModel"]

_D, _I = ctypes.c_double, ctypes.c_int


class _SensorState(ctypes.Structure):
    """``dcl_sensors`` of ``dcl_sampled.c``."""

    _fields_ = [("q_noise", _D * 3), ("nu_noise", _D * 2), ("noisy", _I), ("ticks", _I),
                ("delay", _I), ("R", _D), ("r", _D), ("plant_R", _D), ("plant_r", _D),
                ("phi", _D * 2), ("counts", _D * 2), ("t_last", _D), ("has_last", _I),
                ("n", ctypes.c_long), ("capacity", ctypes.c_long), ("history", ctypes.c_void_p)]


class SensorModel:
    """What the sensors of :class:`dcl_sym.sim.scenario.Sensors` measure at each sample.

    :meth:`measure` is called at each sample with the true plant state Y (in order) and
    returns the measured (q, nu) the step is given: that of sample max(k - delay, 0).
    Noise: 5 standard normal draws per sample from ``numpy.random.default_rng(seed)``
    (:meth:`draws` gives them all at once, the same stream).  Encoders: the wheel angles
    are the plant's (:meth:`set_wheel_angles`) or, in the compiled loop, integrated from
    the plant's solution over each interval: the turn of the wheels exact (the change of
    theta), their mean travel the trapezoid of v over the integrator's steps.

    Parameters
    ----------
    scenario : Scenario
        Its sensors, the controller's robot model and the plant's wheels.
    library : path
        A compiled simulation library (it holds the sensor model's C).
    samples : int
        How many samples the run takes (the length of the measurement history).
    """

    def __init__(self, scenario: Scenario, library: str | Path, samples: int) -> None:
        sensors = scenario.sensors
        self.noisy = bool(any(sensors.q_noise) or any(sensors.nu_noise))
        self.rng = np.random.default_rng(sensors.seed)
        self.history = np.zeros((samples, 5))
        plant, robot = scenario.plant_params, scenario.robot
        self.state = _SensorState(
            q_noise=(_D * 3)(*sensors.q_noise), nu_noise=(_D * 2)(*sensors.nu_noise),
            noisy=self.noisy, ticks=sensors.encoder_ticks, delay=sensors.delay, R=robot.R,
            r=robot.r, plant_R=plant.R, plant_r=plant.r, capacity=samples,
            history=self.history.ctypes.data)
        self._measure = load_library(library).dcl_sensors_measure
        self._measure.restype = ctypes.c_int

    def draws(self, samples: int) -> np.ndarray | None:
        """The noise of ``samples`` samples, (samples, 5) standard normals (None without
        noise)."""
        return self.rng.standard_normal((samples, 5)) if self.noisy else None

    def measure(self, t: float, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = self.draws(1)
        Y = np.ascontiguousarray(Y, dtype=float)
        given = np.zeros(5)
        if self._measure(ctypes.byref(self.state), _D(t), _ptr(Y),
                         None if z is None else _ptr(z), _ptr(given)):
            raise SimulationError(f"the sensor model was made for {len(self.history)} "
                                  f"samples; sample {self.state.n + 1} at t = {t:.6g} s is "
                                  "one more")
        return given[0:3], given[3:5]

    def set_wheel_angles(self, phi: np.ndarray) -> None:
        """The true wheel angles [rad] (left, right), from a plant that has them (MuJoCo)."""
        self.state.phi[:] = [float(phi[0]), float(phi[1])]


def _ptr(a: np.ndarray) -> ctypes.c_void_p:
    return ctypes.c_void_p(a.ctypes.data)
