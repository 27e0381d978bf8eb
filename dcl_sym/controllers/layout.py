"""The named layouts of the closed-loop vectors: each vector's blocks by name, their
slices and units, stated once.  Nothing else reads these vectors by a number (a test
scans the package); the C header of the compiled loops (``dcl_layout.h``) and the
widths the ctypes structures use come from here too.

- :data:`PLANT_STATE` Y: the plant's state [x, y, theta, v, omega, theta_r];
- :func:`closed_loop_state` X: [q, nu, xc (the controller's state), theta_r];
- :data:`REFERENCE` ref: the reference sample a controller is given;
- :data:`PLANT_PARAMS` p_plant: the simulated robot, its wheels' spin inertia, its
  torque limits; :data:`PLANT_WHEEL_PARAMS` the same and each wheel's radius;
- :data:`SIGNALS`: the reference generator's output (``dcl_reference_<name>``);
- :data:`PLANT_OUTPUTS`: what the plant alone records (q_e, q_r);
- :data:`MUJOCO_ROW`: a row of the MuJoCo plant's state;
- :data:`MEASUREMENT`: what the sensors measure at a sample (q, nu); its width is the
  number of noise draws per sample (:data:`NOISE_DRAWS`);
- :func:`error_loop_state`: the loop state in error coordinates [q_e, nu, xc];
- :func:`held_row`: the sampled record row the compiled loop holds per sample.

A layout's ``[name]`` is the block's slice (an index for a block of one), so
``X[layout["nu"]]`` reads for both NumPy and CasADi.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

from ..core.reference import SIGNAL_NAMES

__all__ = ["MEASUREMENT", "MUJOCO_ROW", "NOISE_DRAWS", "PLANT_OUTPUTS", "PLANT_PARAMS",
           "PLANT_STATE", "PLANT_WHEEL_PARAMS", "REFERENCE", "SIGNALS", "Block", "Layout",
           "closed_loop_state", "error_loop_state", "held_row", "layout_defines"]


@dataclass(frozen=True)
class Block:
    """One named block of a vector: its components' names and units."""

    name: str
    components: tuple[str, ...]
    units: tuple[str, ...]

    @property
    def size(self) -> int:
        return len(self.components)


@dataclass(frozen=True)
class Layout:
    """A vector's blocks in order.

    Parameters
    ----------
    name : str
        What the vector is (for messages).
    blocks : tuple of Block
        Its blocks, in order.

    Examples
    --------
    >>> from dcl_sym.controllers.layout import PLANT_STATE
    >>> PLANT_STATE["nu"], PLANT_STATE["theta_r"], PLANT_STATE.width
    (slice(3, 5, None), 5, 6)
    """

    name: str
    blocks: tuple[Block, ...]

    @cached_property
    def _starts(self) -> dict[str, int]:
        starts, at = {}, 0
        for block in self.blocks:
            starts[block.name], at = at, at + block.size
        return starts

    def block(self, name: str) -> Block:
        """The block ``name``."""
        for block in self.blocks:
            if block.name == name:
                return block
        raise KeyError(f"the {self.name} has no block {name!r}; its blocks: "
                       f"{', '.join(b.name for b in self.blocks)}")

    def __getitem__(self, name: str) -> slice | int:
        """The slice of block ``name`` (its index for a block of one)."""
        size, start = self.block(name).size, self._starts[name]
        return start if size == 1 else slice(start, start + size)

    def span(self, name: str) -> slice:
        """The slice of block ``name``, a slice even for a block of one."""
        start = self._starts[self.block(name).name]
        return slice(start, start + self.block(name).size)

    def through(self, first: str, last: str) -> slice:
        """The slice from block ``first`` to block ``last``, both included."""
        return slice(self.span(first).start, self.span(last).stop)

    def index(self, component: str) -> int:
        """The position of the component ``component`` (e.g. ``"theta"``)."""
        return self.names.index(component)

    @property
    def width(self) -> int:
        """The vector's length."""
        return sum(block.size for block in self.blocks)

    @property
    def names(self) -> tuple[str, ...]:
        """Every component's name, in order."""
        return tuple(c for block in self.blocks for c in block.components)

    @property
    def units(self) -> tuple[str, ...]:
        """Every component's unit, in order."""
        return tuple(u for block in self.blocks for u in block.units)


def _block(name: str, components: Sequence[str], units: Sequence[str] | str) -> Block:
    units = (units,) * len(components) if isinstance(units, str) else tuple(units)
    return Block(name, tuple(components), units)


_Q = _block("q", ("x", "y", "theta"), ("m", "m", "rad"))
_NU = _block("nu", ("v", "omega"), ("m/s", "rad/s"))
_THETA_R = _block("theta_r", ("theta_r",), "rad")

#: The plant's state Y (the sampled loop's): posture, velocity, reference heading.
PLANT_STATE = Layout("plant state", (_Q, _NU, _THETA_R))

#: The reference sample ``ref`` a controller is given.
REFERENCE = Layout("reference sample", (
    _block("q_r", ("x_r", "y_r", "theta_r"), ("m", "m", "rad")),
    _block("nu_r", ("v_r", "omega_r"), ("m/s", "rad/s")),
    _block("nu_r_dot", ("v_r_dot", "omega_r_dot"), ("m/s^2", "rad/s^2")),
    _block("nu_r_ddot", ("v_r_ddot", "omega_r_ddot"), ("m/s^3", "rad/s^3"))))

#: The reference generator's output (:data:`dcl_sym.core.reference.SIGNAL_NAMES`).
SIGNALS = Layout("reference signals", (
    _block("p_r", SIGNAL_NAMES[0:2], "m"),
    _block("nu_r", SIGNAL_NAMES[2:4], ("m/s", "rad/s")),
    _block("nu_r_dot", SIGNAL_NAMES[4:6], ("m/s^2", "rad/s^2")),
    _block("nu_r_ddot", SIGNAL_NAMES[6:8], ("m/s^3", "rad/s^3")),
    _block("theta_r0", SIGNAL_NAMES[8:9], "rad")))

#: The plant's parameters ``p_plant``: the simulated robot, its wheels' spin inertia,
#: each wheel's actuator torque limit (infinite: none).
PLANT_PARAMS = Layout("plant parameters", (
    _block("robot", ("m", "I", "R", "r", "d"), ("kg", "kg m^2", "m", "m", "m")),
    _block("I_w", ("I_w",), "kg m^2"),
    _block("tau_max", ("tau_max_l", "tau_max_r"), "N m")))
#: The parameters of a plant whose wheels differ: p_plant, then each wheel's radius
#: (the model's r is then unused).
PLANT_WHEEL_PARAMS = Layout("plant parameters with each wheel's radius", (
    *PLANT_PARAMS.blocks, _block("radii", ("r_left", "r_right"), "m")))

#: What the plant alone records (the sampled loop): posture error, reference posture.
PLANT_OUTPUTS = Layout("plant outputs", (
    _block("q_e", ("x_e", "y_e", "theta_e"), ("m", "m", "rad")),
    _block("q_r", ("x_r", "y_r", "theta_r"), ("m", "m", "rad"))))

#: A row of the MuJoCo plant's state (:meth:`dcl_sym.sim.mujoco_plant.MujocoPlant.state`).
MUJOCO_ROW = Layout("MuJoCo state row", (
    _block("t", ("t",), "s"), _Q, _NU, _block("phi", ("phi_l", "phi_r"), "rad"),
    _block("slip", ("slip_l", "slip_r", "slip_lateral"), "m/s")))

#: What the sensors measure at a sample: the posture and the velocity.
MEASUREMENT = Layout("measurement", (_Q, _NU))
#: Standard normal draws per sample of noisy sensors: one per measured component.
NOISE_DRAWS = MEASUREMENT.width


def closed_loop_state(names: Sequence[str], units: Sequence[str]) -> Layout:
    """The closed-loop state X under a controller whose state has the components
    ``names`` [``units``]: [q, nu, xc, theta_r]."""
    return Layout("closed-loop state", (_Q, _NU, _block("xc", names, units), _THETA_R))


def error_loop_state(names: Sequence[str], units: Sequence[str]) -> Layout:
    """The loop state in error coordinates (the verifier's loop models) under a controller
    whose state has the components ``names`` [``units``]: [q_e, nu, xc]."""
    return Layout("error-coordinate loop state", (
        _block("q_e", ("x_e", "y_e", "theta_e"), ("m", "m", "rad")), _NU,
        _block("xc", names, units)))


def held_row(xc: Sequence[str], outputs: Sequence[tuple[str, int]], measured: bool) -> Layout:
    """The row the sampled loop holds per sample: the torque the wheels get, the
    controller state ``xc`` (its components), the commanded velocity, the controller's own
    ``outputs`` ((name, size) each), and with sensors the measurement it was given."""
    blocks = [_block("tau", ("tau_l", "tau_r"), "N m"), _block("xc", xc, ""),
              _block("nu_c", ("v_c", "omega_c"), ("m/s", "rad/s")),
              *(_block(name, tuple(f"{name}[{i}]" for i in range(size)), "")
                for name, size in outputs)]
    if measured:
        blocks += [_block("q_meas", _Q.components, _Q.units),
                   _block("nu_meas", _NU.components, _NU.units)]
    return Layout("held row", tuple(blocks))


def layout_defines() -> dict[str, int]:
    """The numbers the compiled loops' C takes from these layouts (``dcl_layout.h``)."""
    rates = SIGNALS.through("nu_r", "nu_r_ddot")
    return {
        "DCL_NX": PLANT_STATE.width, "DCL_NY": PLANT_OUTPUTS.width,
        **{f"DCL_Y_{name.upper()}": PLANT_STATE.index(name)
           for name in ("theta", "v", "omega", "theta_r")},
        "DCL_Y_THETA_E": PLANT_OUTPUTS.index("theta_e"),
        "DCL_NQ": PLANT_STATE.block("q").size, "DCL_NNU": PLANT_STATE.block("nu").size,
        "DCL_N_MEASURED": MEASUREMENT.width, "DCL_MEASURED_NU": MEASUREMENT.span("nu").start,
        "DCL_NOISE_DRAWS": NOISE_DRAWS,
        "DCL_N_REF": REFERENCE.width, "DCL_REF_THETA_R": REFERENCE.index("theta_r"),
        "DCL_REF_RATES": REFERENCE.span("nu_r").start, "DCL_SIGNAL_RATES": rates.start,
        "DCL_N_RATES": rates.stop - rates.start,
        "DCL_HELD_XC": held_row((), (), measured=False).span("xc").start,
    }
