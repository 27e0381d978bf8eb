"""The result of a run and its files: :class:`SimulationResult`, saved as ``.npz`` (the
arrays, the metrics with their units and the scenario) or ``.csv`` (one row per record
time, a header with units, the metrics beside it)."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import OutputPathError
from ..fileio import atomic_write_files, check_output_file, output_target
from .metrics import METRIC_UNITS
from .scenario import Scenario

__all__ = ["ENGINE_UNITS", "MEASUREMENT_UNITS", "OUTPUT_FORMATS", "SimulationResult",
           "check_record_path", "record_files"]

#: File formats of :meth:`SimulationResult.save`, by extension (in any case: ``.NPZ``).
OUTPUT_FORMATS = (".npz", ".csv")
#: The side file of a ``.csv`` record: ``PATH.metrics.json``.
METRICS_SUFFIX = ".metrics.json"


def record_files(path: str | Path) -> tuple[Path, ...]:
    """The files a record at ``path`` is written as: the ``.npz`` alone, or the ``.csv``
    and its side file ``PATH.metrics.json`` (that one first)."""
    path = Path(path)
    if path.suffix.lower() not in OUTPUT_FORMATS:
        raise OutputPathError(f"`{path}` must end in {' or '.join(OUTPUT_FORMATS)}, got "
                              f"{path.suffix or 'no suffix'}")
    if path.suffix.lower() == ".npz":
        return (path,)
    return path.with_name(path.name + METRICS_SUFFIX), path


def check_record_path(path: str | Path) -> tuple[Path, ...]:
    """Check, before the run, that every file of a record at ``path`` can be written
    (:func:`dcl_sym.fileio.check_output_file`); returns them."""
    check_output_file(path, OUTPUT_FORMATS)
    files = record_files(output_target(path))
    for side in files[:-1]:
        if side.exists() and not side.is_file():
            raise OutputPathError(f"`{side}`, where the metrics of `{path}` go, is not a "
                                  "file; remove it or choose another name")
    return files
#: The measurements a sampled run with non-ideal sensors records (held over each
#: sample interval, like the torque): what the controller step was given.
MEASUREMENT_UNITS = {"q_meas": ("m", "m", "rad"), "nu_meas": ("m/s", "rad/s")}
#: What a run on MuJoCo records besides (:mod:`dcl_sym.sim.mujoco_run`): the wheel
#: angles and the slip (left wheel, right wheel, sideways).
ENGINE_UNITS = {"phi": ("rad", "rad"), "slip": ("m/s", "m/s", "m/s")}


#: Columns of the CSV record that every run has: (array, component names, units).
_CSV_COLUMNS = (
    ("q", ("x", "y", "theta"), ("m", "m", "rad")),
    ("q_r", ("x_r", "y_r", "theta_r"), ("m", "m", "rad")),
    ("q_e", ("x_e", "y_e", "theta_e"), ("m", "m", "rad")),
    ("nu", ("v", "omega"), ("m/s", "rad/s")),
    ("nu_c", ("v_c", "omega_c"), ("m/s", "rad/s")),
    ("tau", ("tau_l", "tau_r"), ("N m", "N m")),
    ("tau_d", ("tau_dl", "tau_dr"), ("N m", "N m")),
)


@dataclass
class SimulationResult:
    """A run: the record (the arrays below) and its metrics.

    Arrays: ``t`` (N,) [s], ``q`` (N, 3) [x m, y m, theta rad], ``q_r`` (N, 3),
    ``q_e`` (N, 3), ``nu`` (N, 2) [v m/s, omega rad/s], ``nu_c`` (N, 2), ``tau`` (N, 2)
    [N m], ``tau_d`` (N, 2) [N m], ``xc`` (N, n) the controller state (its names and
    units in ``scenario.descriptor.state``), and ``outputs``, the controller's own
    recorded signals by name (e.g. the paper's sliding variable ``s``, (N, 2)).
    ``solution`` is the same at the integrator's own resolution (every accepted step),
    from which ``metrics`` are computed; None for a record read back from a file.

    Parameters
    ----------
    scenario : Scenario
        The scenario that was run.
    t : numpy.ndarray, shape (N,)
        Record times [s].
    q : numpy.ndarray, shape (N, 3)
        Robot posture (x [m], y [m], theta [rad]).
    q_r : numpy.ndarray, shape (N, 3)
        Reference posture (x_r [m], y_r [m], theta_r [rad]).
    q_e : numpy.ndarray, shape (N, 3)
        Posture error (x_e [m], y_e [m], theta_e [rad]).
    nu : numpy.ndarray, shape (N, 2)
        Robot velocity (v [m/s], omega [rad/s]).
    nu_c : numpy.ndarray, shape (N, 2)
        Commanded velocity of the outer loop (v_c [m/s], omega_c [rad/s]).
    tau : numpy.ndarray, shape (N, 2)
        Wheel torques applied to the plant (left, right) [N m].
    tau_d : numpy.ndarray, shape (N, 2)
        Wheel disturbance torques (left, right) [N m].
    xc : numpy.ndarray, shape (N, n)
        The controller's state; names and units in ``scenario.descriptor.state``.
    outputs : dict of str to numpy.ndarray
        The controller's own recorded signals by name, each with N rows.
    steps : int
        Number of accepted integrator steps of the run.
    metrics : dict
        Metrics computed from the solution, by name (units in
        :data:`dcl_sym.sim.metrics.METRIC_UNITS`).
    solution : SimulationResult or None
        The same arrays at every accepted step; None for a record read back from a file.

    Examples
    --------
    >>> from dcl_sym import Simulator, paper_scenario, with_overrides
    >>> scenario = with_overrides(paper_scenario(), ["simulation.T=2", "disturbance.left.steps=[]",
    ...                                              "disturbance.right.steps=[]"])
    >>> result = Simulator().run(scenario)
    >>> float(result.t[-1]), result.q.shape[1], result.tau_hat.shape[1]
    (2.0, 3, 2)
    """

    scenario: Scenario
    t: np.ndarray
    q: np.ndarray
    q_r: np.ndarray
    q_e: np.ndarray
    nu: np.ndarray
    nu_c: np.ndarray
    tau: np.ndarray
    tau_d: np.ndarray
    xc: np.ndarray
    outputs: dict = field(default_factory=dict)
    steps: int = 0
    metrics: dict = field(default_factory=dict)
    solution: SimulationResult | None = None

    #: The arrays every run has, besides ``xc`` and ``outputs``.
    ARRAYS = ("t", "q", "q_r", "q_e", "nu", "nu_c", "tau", "tau_d")

    @property
    def tau_hat(self) -> np.ndarray | None:
        """The controller's disturbance estimate (N, 2) [N m], or None if it has none."""
        estimate = self.scenario.descriptor.estimate
        if not estimate:
            return None
        names = self.scenario.descriptor.state_names
        return self.xc[:, [names.index(n) for n in estimate]]

    def arrays(self) -> dict[str, np.ndarray]:
        """Every recorded array by name: :attr:`ARRAYS`, ``xc`` and the outputs."""
        return {**{name: getattr(self, name) for name in self.ARRAYS}, "xc": self.xc,
                **self.outputs}

    def save(self, path: str | Path) -> Path:
        """Write the record atomically: ``.npz`` (the arrays, the controller state's
        names, the metrics with their units and the scenario) or ``.csv`` (one row per
        record time, a header with units; the metrics and the scenario go beside it, in
        ``PATH.metrics.json``, written together with it: both or neither).  The suffix
        is compared in any case; through a symbolic link the record (and its side file)
        goes beside the link's target."""
        files = record_files(output_target(path))
        if len(files) == 2:
            side = json.dumps({"metrics": self.metrics, "units": METRIC_UNITS,
                               "scenario": self.scenario.as_toml_dict()}, indent=2,
                              sort_keys=True) + "\n"
            atomic_write_files({files[0]: side.encode(), files[1]: self._csv().encode()})
            return files[1]
        buffer = io.BytesIO()
        np.savez(
            buffer,
            **self.arrays(),
            xc_names=np.array(self.scenario.descriptor.state_names, dtype=str),
            metrics=json.dumps(self.metrics, sort_keys=True),
            metric_units=json.dumps(METRIC_UNITS, sort_keys=True),
            scenario=json.dumps(self.scenario.as_toml_dict(), sort_keys=True),
        )
        return atomic_write_files({files[0]: buffer.getvalue()})[0]

    def _columns(self) -> list[tuple[np.ndarray, tuple[str, ...], tuple[str, ...]]]:
        laws = self.scenario.descriptor.built
        columns = [(getattr(self, a), names, units) for a, names, units in _CSV_COLUMNS]
        state = self.scenario.descriptor.state
        if state:
            columns.append((self.xc, tuple(n for n, _ in state), tuple(u for _, u in state)))
        units_of = {**MEASUREMENT_UNITS, **ENGINE_UNITS, **laws.units}
        for name, values in self.outputs.items():
            units = units_of.get(name, ("",) * values.shape[1])
            columns.append((values, tuple(f"{name}_{k}" for k in range(values.shape[1])),
                            units))
        return columns

    def _csv(self) -> str:
        text = io.StringIO()
        writer = csv.writer(text, lineterminator="\n")
        columns = self._columns()
        writer.writerow(["t [s]"] + [f"{name} [{unit}]" if unit else name
                                     for _, names, units in columns
                                     for name, unit in zip(names, units, strict=True)])
        table = np.column_stack([self.t, *(values for values, _, _ in columns)])
        writer.writerows([repr(float(v)) for v in row] for row in table)
        return text.getvalue()
