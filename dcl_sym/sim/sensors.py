"""The sensors of a sampled run: what the controller step is given at each sample.

The model itself is C (``dcl_sensors`` of ``dcl_sym/codegen/csrc/dcl_sampled.c``), so
that the compiled sampled loop measures in C what a Python loop (the MuJoCo plant's)
measures through :class:`SensorModel`; the noise is drawn here, with NumPy."""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from ..codegen.build import load_library
from ..controllers.layout import MEASUREMENT, NOISE_DRAWS
from ..errors import SimulationError
from ..runtime.compiled import check_layout
from .scenario import Scenario

__all__ = ["SensorModel"]

_D, _I = ctypes.c_double, ctypes.c_int
#: A measurement as the C keeps it: q, nu, and its elapsed time [s].
_HISTORY = MEASUREMENT.width + 1
_NQ, _NNU = MEASUREMENT.block("q").size, MEASUREMENT.block("nu").size


class _SensorState(ctypes.Structure):
    """``dcl_sensors`` of ``dcl_sampled.c``."""

    _fields_ = [("q_noise", _D * _NQ), ("nu_noise", _D * _NNU), ("noisy", _I), ("ticks", _I),
                ("delay", _I), ("timed", _I), ("R", _D), ("r", _D), ("r_wheel", _D * 2),
                ("plant_R", _D), ("plant_r_wheel", _D * 2), ("phi", _D * 2),
                ("counts", _D * 2), ("t_last", _D), ("has_last", _I), ("n", ctypes.c_long),
                ("capacity", ctypes.c_long), ("history", ctypes.c_void_p)]


class SensorModel:
    """What the sensors of :class:`dcl_sym.sim.scenario.Sensors` measure at each sample.

    :meth:`measure` is called at each sample with the true plant state Y (in order) and
    returns the measured (q, nu) the step is given: that of sample max(k - delay, 0),
    and the time elapsed before that measurement (the step's dt under non-nominal timing:
    the counts' own interval; see ``dcl_sensors_measure``).
    Noise: :data:`~dcl_sym.controllers.layout.NOISE_DRAWS` standard normal draws per
    sample from ``numpy.random.default_rng(seed)``
    (:meth:`draws` gives them all at once, the same stream).  Encoders: the wheel angles
    are the plant's (:meth:`set_wheel_angles`) or, in the compiled loop, integrated from
    the plant's solution over each interval: the turn of the wheels exact (the change of
    theta), their mean travel the trapezoid of v over the integrator's steps.

    Parameters
    ----------
    scenario : Scenario
        Its sensors, the controller's robot model and wheels, the plant's wheels and its
        timing.
    library : path
        A compiled simulation library (it holds the sensor model's C).
    samples : int
        How many samples the run takes (the length of the measurement history).
    """

    def __init__(self, scenario: Scenario, library: str | Path, samples: int) -> None:
        sensors = scenario.sensors
        self.noisy = bool(any(sensors.q_noise) or any(sensors.nu_noise))
        self.rng = np.random.default_rng(sensors.seed)
        self.history = np.zeros((samples, _HISTORY))
        plant, robot = scenario.plant_params, scenario.robot
        self.state = _SensorState(
            q_noise=(_D * _NQ)(*sensors.q_noise), nu_noise=(_D * _NNU)(*sensors.nu_noise),
            noisy=self.noisy, ticks=sensors.encoder_ticks, delay=sensors.delay,
            # under nominal timing every elapsed time is the period (to rounding): the
            # step keeps the current one, and today's results bit for bit
            timed=not scenario.timing.nominal, R=robot.R, r=robot.r,
            r_wheel=(_D * 2)(*scenario.robot_wheels.radii(robot.r)), plant_R=plant.R,
            plant_r_wheel=(_D * 2)(*scenario.plant_wheels.radii(plant.r)),
            capacity=samples, history=self.history.ctypes.data)
        lib = load_library(library)
        check_layout(lib, "dcl_sensors", _SensorState)
        self._measure = lib.dcl_sensors_measure
        self._measure.restype = ctypes.c_int

    def draws(self, samples: int) -> np.ndarray | None:
        """The noise of ``samples`` samples, (samples, NOISE_DRAWS) standard normals (None
        without noise)."""
        return self.rng.standard_normal((samples, NOISE_DRAWS)) if self.noisy else None

    def measure(self, t: float, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        z = self.draws(1)
        Y = np.ascontiguousarray(Y, dtype=float)
        given = np.zeros(_HISTORY)
        if self._measure(ctypes.byref(self.state), _D(t), _ptr(Y),
                         None if z is None else _ptr(z), _ptr(given)):
            raise SimulationError(f"the sensor model was made for {len(self.history)} "
                                  f"samples; sample {self.state.n + 1} at t = {t:.6g} s is "
                                  "one more")
        return (given[MEASUREMENT["q"]], given[MEASUREMENT["nu"]],
                float(given[MEASUREMENT.width]))

    def set_wheel_angles(self, phi: np.ndarray) -> None:
        """The true wheel angles [rad] (left, right), from a plant that has them (MuJoCo)."""
        self.state.phi[:] = [float(phi[0]), float(phi[1])]


def _ptr(a: np.ndarray) -> ctypes.c_void_p:
    return ctypes.c_void_p(a.ctypes.data)
