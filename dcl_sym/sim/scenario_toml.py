"""Scenarios from TOML: the shipped paper's scenario, scenario files and ``--set``
overrides, each validated by :class:`dcl_sym.sim.scenario.Scenario`.

A scenario file has the sections ``[controller]`` (``name``, a key of
:data:`dcl_sym.controllers.CONTROLLERS`), ``[robot]`` (the controller's model),
``[plant]`` (the simulated robot; defaults to the robot; also ``engine``, ``I_w``,
``m_w``, ``friction``, ``timestep``: how it is simulated, :class:`PlantPhysics`; both
also take each wheel's radius ``r_left``, ``r_right``, :class:`~dcl_sym.sim.wheels.Wheels`),
``[gains]`` (the gains of the named controller; a table ``[gains.NAME]`` gives those of
controller NAME, used when the scenario switches to it), ``[reference]`` (``name``),
``[initial]`` (``q_e``, ``nu``),
``[disturbance.left]`` / ``[disturbance.right]`` (``base`` and ``steps`` = list of
``[start, end, value]``), ``[actuators]`` (``tau_max``, ``lag``, ``deadband``,
``rate_max``: :class:`~dcl_sym.sim.actuators.Actuators`), ``[sensors]`` (``q_noise``,
``nu_noise``, ``seed``, ``encoder_ticks``, ``delay``: what a sampled controller measures,
:class:`Sensors`), ``[timing]`` (``jitter``, ``overrun_every``, ``seed``:
:class:`~dcl_sym.sim.timing.Timing`) and ``[simulation]`` (``T``, ``controller_rate``, ``method``,
``rtol``, ``atol``, ``h_max``, ``h``, ``record_dt``).  ``[controller]`` also takes
``firmware`` (``"f32"`` or ``"f64"``: a sampled run steps the shipped firmware step).
``[initial]`` also takes the components ``x_e``, ``y_e``, ``theta_e``, ``v``, ``omega``
one by one, and a disturbance ``step``
(the value of its first step).  :func:`with_overrides` applies ``section.key=value``
settings (the value in TOML syntax), as ``dcl-sym simulate --set`` and ``sweep --vary``.
"""

from __future__ import annotations

import stat
import tomllib
from dataclasses import fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from ..controllers import CONTROLLERS
from ..core.params import RobotParams
from ..errors import ParameterTypeError, ScenarioError
from .actuators import Actuators
from .physics import PlantPhysics
from .scenario import SIMULATION_KEYS, Disturbance, Scenario, Sensors, finite
from .timing import Timing
from .wheels import WHEEL_KEYS

__all__ = ["MAX_SCENARIO_BYTES", "TUNE_SECTIONS", "load_scenario", "paper_scenario",
           "with_overrides"]

#: The sections ``dcl-sym tune`` reads (:mod:`dcl_sym.studies.tune_spec`); a scenario
#: ignores them, so a tuned scenario runs as it is.
TUNE_SECTIONS = ("requirements", "uncertainty", "tuning")

_SECTIONS = {"robot": RobotParams, "plant": RobotParams}
#: ``[initial]`` keys: the vectors, and their components by name.
_INITIAL = {"q_e": ("q_e0", 3), "nu": ("nu0", 2)}
_INITIAL_COMPONENTS = {
    "x_e": ("q_e0", 0), "y_e": ("q_e0", 1), "theta_e": ("q_e0", 2),
    "v": ("nu0", 0), "omega": ("nu0", 1),
}
#: ``[disturbance.SIDE]`` keys; ``step`` is the value of the first step.
_DISTURBANCE_KEYS = {"base", "steps", "step"}


def _unknown(section: str, key: str, known) -> ScenarioError:
    return ScenarioError(f"unknown key `{section}.{key}`; known: "
                         + ", ".join(f"{section}.{k}" for k in sorted(known)))


def _table(name: str, content: Any, what: str) -> dict:
    if not isinstance(content, dict):
        raise ScenarioError(f"`{name}` must be a table ({what}), got {content!r}")
    return content


def _list(name: str, value: Any, what: str) -> list:
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"`{name}` must be a list ({what}), got {value!r}")
    return list(value)


def _initial(content: dict, base: Scenario) -> dict[str, tuple]:
    changes = {}
    for key in content:
        if key not in _INITIAL and key not in _INITIAL_COMPONENTS:
            raise _unknown("initial", key, {*_INITIAL, *_INITIAL_COMPONENTS})
    for key, (attr, size) in _INITIAL.items():
        if key in content:
            changes[attr] = tuple(_list(f"initial.{key}", content[key], f"{size} numbers"))
    for key, (attr, index) in _INITIAL_COMPONENTS.items():
        if key in content:
            vector = list(changes.get(attr, getattr(base, attr)))
            if index >= len(vector):
                raise ScenarioError(f"`initial.{key}`: `{attr}` has {len(vector)} values")
            vector[index] = finite(f"initial.{key}", content[key])
            changes[attr] = tuple(vector)
    return changes


def _disturbance(side: str, profile: Any, current: Disturbance) -> Disturbance:
    name = f"disturbance.{side}"
    profile = _table(name, profile, "base, steps")
    for key in profile:
        if key not in _DISTURBANCE_KEYS:
            raise _unknown(name, key, _DISTURBANCE_KEYS)
    steps = _list(f"{name}.steps", profile.get("steps", current.steps),
                  "of [start, end, value]")
    if "step" in profile:
        if not steps:
            raise ScenarioError(f"`{name}.step` sets the value of the first step, but the "
                                f"{side} disturbance has no step")
        if isinstance(steps[0], (list, tuple)):
            steps[0] = (*steps[0][:2], profile["step"])
    try:
        return Disturbance(profile.get("base", current.base),
                           tuple(tuple(s) if isinstance(s, list) else s for s in steps))
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"`{name}`: {err}") from err


def _from_dict(data: dict, base: Scenario) -> Scenario:
    try:
        data = dict(data)
        later = {}
        if "controller" in data:
            base, later = _controller(_table("controller", data.pop("controller"),
                                             "a section"), base)
        if "gains" in data:
            base = _gains(_table("gains", data.pop("gains"), "a section"), base)
        changes = {**_changes(data, base), **later}
        # a scenario is validated when made: one without changes is not made again (a
        # sweep of gains plans a scenario per run)
        return replace(base, **changes) if changes else base
    except ScenarioError:
        raise
    except (TypeError, ValueError) as err:
        raise ScenarioError(str(err)) from err


def _controller(content: dict, base: Scenario) -> tuple[Scenario, dict]:
    """``[controller]``: ``name`` switches the scenario to that controller; ``firmware``
    is returned as a change to apply with the others (it is checked against the
    controller rate, which may be set in the same settings)."""
    for key in content:
        if key not in ("name", "firmware"):
            raise _unknown("controller", key, {"name", "firmware"})
    name = content.get("name", base.controller)
    if name not in CONTROLLERS:
        raise ScenarioError(f"unknown controller {name!r} (`controller.name`); known: "
                            f"{', '.join(CONTROLLERS)}")
    later = {"firmware": content["firmware"]} if "firmware" in content else {}
    return base.with_controller(name), later


def _gains(content: dict, base: Scenario) -> Scenario:
    """``[gains]``: keys are gains of the scenario's controller; a table ``[gains.NAME]``
    gives the gains of controller NAME (validated against its own dataclass).  A gain of
    the scenario's controller given both ways is refused: which one holds is not
    obvious."""
    own = {k: v for k, v in content.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in content.items() if isinstance(v, dict)}
    twice = sorted(set(own) & set(tables.get(base.controller, {})))
    if twice:
        key, name = twice[0], base.controller
        raise ScenarioError(
            f"`gains.{key}` ({own[key]!r}) and `gains.{name}.{key}` "
            f"({tables[name][key]!r}) both give `{key}` of the scenario's controller "
            f"`{name}`" + (f" (and so do {', '.join(twice[1:])})" if twice[1:] else "")
            + "; give each gain once")
    given = dict(base.other_gains)
    given[base.controller] = base.gains
    for name, values in [(base.controller, own), *tables.items()]:
        if name not in CONTROLLERS:
            raise ScenarioError(f"`gains.{name}`: unknown controller {name!r}; known: "
                                f"{', '.join(CONTROLLERS)}")
        descriptor = CONTROLLERS[name]
        where = "gains" if name == base.controller and values is own else f"gains.{name}"
        for key in values:
            if key not in descriptor.gain_names:
                raise ScenarioError(
                    f"unknown key `{where}.{key}`: not a gain of controller `{name}`; "
                    f"known: {', '.join(descriptor.gain_names)}")
        current = given[name] if name in given else descriptor.default_gains()
        try:
            given[name] = replace(current, **values)
        except (TypeError, ValueError) as err:
            raise ScenarioError(f"[{where}] (controller `{name}`) {err}") from err
    gains = given.pop(base.controller)
    return replace(base, gains=gains, other_gains=tuple(sorted(given.items())))


_PHYSICS = {f.name for f in fields(PlantPhysics)}


def _plant_physics(content: dict, base: Scenario, changes: dict) -> dict:
    """``[plant]``'s physics keys (:class:`PlantPhysics`) into ``changes``; the robot's
    keys are returned."""
    physics = {k: v for k, v in content.items() if k in _PHYSICS}
    if physics:
        changes["physics"] = replace(base.physics, **physics)
    return {k: v for k, v in content.items() if k not in _PHYSICS}


def _known(section: str, content: dict, names: set[str]) -> None:
    """Raise for the first key of ``content`` that is not one of ``names``."""
    for key in content:
        if key not in names:
            raise _unknown(section, key, names)


def _changes(data: dict, base: Scenario) -> dict[str, Any]:
    """The Scenario fields set by the TOML layout ``data``."""
    changes: dict[str, Any] = {}
    for section, content in data.items():
        content = _table(section, content, "a section")
        if section in TUNE_SECTIONS:
            continue
        if section in _SECTIONS:
            cls = _SECTIONS[section]
            names = {f.name for f in fields(cls)}
            wheels = {k: v for k, v in content.items() if k in WHEEL_KEYS}
            content = {k: v for k, v in content.items() if k not in WHEEL_KEYS}
            if wheels:
                current_wheels = getattr(base, f"{section}_wheels")
                changes[f"{section}_wheels"] = replace(current_wheels, **wheels)
            if section == "plant":
                content = _plant_physics(content, base, changes)
            if not content:  # physics or wheels alone: the plant stays the robot
                continue
            for key in content:
                if key not in names:
                    raise _unknown(section, key, names | set(WHEEL_KEYS) | (
                        _PHYSICS if section == "plant" else set()))
            current = getattr(base, "plant_params" if section == "plant" else section)
            try:
                changes[section] = replace(current, **content)
            except (TypeError, ValueError) as err:
                raise ScenarioError(f"[{section}] {err}") from err
        elif section == "reference":
            for key in content:
                if key != "name":
                    raise _unknown(section, key, {"name"})
            changes["reference"] = content.get("name", base.reference)
        elif section == "initial":
            changes.update(_initial(content, base))
        elif section == "disturbance":
            for side, profile in content.items():
                if side not in ("left", "right"):
                    raise _unknown(section, side, {"left", "right"})
                changes[side] = _disturbance(side, profile, getattr(base, side))
        elif section == "actuators":
            _known(section, content, {f.name for f in fields(Actuators)} | {"tau_max"})
            if "tau_max" in content:  # a number or [left, right]: Scenario checks it
                changes["tau_max"] = content["tau_max"]
            dynamics = {k: v for k, v in content.items() if k != "tau_max"}
            if dynamics:
                changes["actuators"] = replace(base.actuators, **dynamics)
        elif section == "timing":
            _known(section, content, {f.name for f in fields(Timing)})
            changes["timing"] = replace(base.timing, **content)
        elif section == "sensors":
            _known(section, content, {f.name for f in fields(Sensors)})
            values = {k: tuple(v) if isinstance(v, list) else v for k, v in content.items()}
            changes["sensors"] = replace(base.sensors, **values)
        elif section == "simulation":
            for key, value in content.items():
                if key not in SIMULATION_KEYS:
                    raise _unknown(section, key, SIMULATION_KEYS)
                changes[key] = value
        else:
            raise ScenarioError(f"unknown section `{section}`; known: controller, robot, "
                                "plant, actuators, sensors, timing, gains, reference, "
                                "initial, disturbance, simulation")
    return changes


def paper_scenario() -> Scenario:
    """The paper's scenario (§5), from the shipped ``paper.toml``.

    Returns
    -------
    Scenario
        The paper's robot, gains, reference, initial error, disturbances and horizon.

    Examples
    --------
    >>> from dcl_sym import paper_scenario
    >>> s = paper_scenario()
    >>> s.reference, round(s.T, 4), s.controller
    ('figure_eight', 12.5664, 'paper')
    """
    text = resources.files("dcl_sym.sim").joinpath("scenarios/paper.toml").read_text()
    return _from_dict(tomllib.loads(text), Scenario())


def load_scenario(path: str | Path | None = None) -> Scenario:
    """A scenario from a TOML file; keys it leaves out keep the paper's values.

    Parameters
    ----------
    path : str or pathlib.Path or None
        The TOML scenario file (layout in the module docstring); None: the paper's
        scenario.

    Returns
    -------
    Scenario
        The validated scenario.

    Raises
    ------
    ScenarioError
        The file cannot be read, is not a regular file of at most
        :data:`MAX_SCENARIO_BYTES` (checked before it is read: a device or a pipe is
        never read from), is not valid TOML, or holds an unknown or invalid key.

    Examples
    --------
    >>> from importlib import resources
    >>> from dcl_sym import load_scenario
    >>> with resources.as_file(resources.files("dcl_sym.sim") / "scenarios/circle.toml") as path:
    ...     s = load_scenario(path)
    >>> s.reference
    'circle'
    """
    if path is None:
        return paper_scenario()
    try:
        data = tomllib.loads(_read_scenario(Path(path)))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ScenarioError(f"{path}: not valid TOML: {err}") from err
    except RecursionError:  # tomllib recurses once per level of nesting
        raise ScenarioError(f"{path}: its tables or lists are nested too deep to read; a "
                            "scenario needs at most a few levels") from None
    return _from_dict(data, paper_scenario())


#: The largest scenario file read [B]; the shipped ones are about 2 kB.
MAX_SCENARIO_BYTES = 1 << 20
#: What a file that is not a regular one is, by the test of :mod:`stat`.
_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a pipe (FIFO)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def _read_scenario(path: Path) -> str:
    """The text of a scenario file, refused before it is opened unless it is a regular
    file of at most :data:`MAX_SCENARIO_BYTES` (``/dev/zero`` would be read forever, a
    pipe with no writer would block), and read no further than that."""
    try:
        mode, size = (info := path.stat()).st_mode, info.st_size
    except OSError as err:
        raise ScenarioError(f"cannot read the scenario {path}: {err.strerror or err}") from err
    if not stat.S_ISREG(mode):
        kind = next((what for test, what in _KINDS if test(mode)), "not a regular file")
        raise ScenarioError(f"the scenario {path} is {kind}, not a regular file; give a TOML "
                            "file")
    limit = f"larger than the {MAX_SCENARIO_BYTES // 1024} kB a scenario may have"
    if size > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"the scenario {path} ({size:,} bytes) is {limit}; give a TOML "
                            "scenario file (the shipped ones are about 2 kB)")
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_SCENARIO_BYTES + 1)
    except OSError as err:
        raise ScenarioError(f"cannot read the scenario {path}: {err.strerror or err}") from err
    if len(data) > MAX_SCENARIO_BYTES:  # it grew since
        raise ScenarioError(f"the scenario {path} is {limit}")
    return data.decode("utf-8")


def with_overrides(scenario: Scenario, settings: list[str]) -> Scenario:
    """Apply ``section.key=value`` settings (value in TOML syntax, e.g. ``gains.mu=500``,
    ``initial.q_e=[0.1, 0, 0]``, ``initial.theta_e=0.5``, ``disturbance.left.base=0``,
    ``disturbance.left.step=60``), as ``dcl-sym simulate --set`` and the fields of
    ``dcl-sym sweep --vary``.

    Parameters
    ----------
    scenario : Scenario
        The scenario the settings change (it is not modified).
    settings : list of str
        ``section.key=value`` settings; values in the unit of their field (SI: m, rad,
        s, N m, kg, ...).

    Returns
    -------
    Scenario
        A new, validated scenario with the settings applied.

    Raises
    ------
    ScenarioError
        A malformed, conflicting, unknown or invalid setting.
    ParameterTypeError
        ``scenario`` is not a Scenario, or ``settings`` not a list of strings.

    Examples
    --------
    >>> from dcl_sym import paper_scenario, with_overrides
    >>> s = with_overrides(paper_scenario(), ["gains.mu=500", "simulation.T=6"])
    >>> s.gains.mu, s.T
    (500.0, 6.0)
    """
    if not isinstance(scenario, Scenario):
        raise ParameterTypeError(f"`scenario` must be a Scenario, got {type(scenario).__name__}")
    if isinstance(settings, str) or not all(isinstance(s, str) for s in settings):
        raise ParameterTypeError(f"`settings` must be a list of 'section.key=value' strings, "
                                 f"got {settings!r}")
    data: dict = {}
    for setting in settings:
        if "=" not in setting:
            raise ScenarioError(f"a setting must be section.key=value, got {setting!r}")
        path, value_text = setting.split("=", 1)
        parts = path.strip().split(".")
        if len(parts) < 2 or not all(parts):
            raise ScenarioError(f"a setting must name section.key, got {path!r}")
        try:
            value = tomllib.loads(f"v = {value_text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = value_text.strip()  # a bare word, e.g. law=printed
        except RecursionError:
            raise ScenarioError(f"`{path.strip()}`: the value is nested too deep") from None
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ScenarioError(f"`{path.strip()}` conflicts with another setting of "
                                    f"`{part}`")
        if isinstance(node.get(parts[-1]), dict):
            raise ScenarioError(f"`{path.strip()}` conflicts with another setting inside it")
        node[parts[-1]] = value
    return _from_dict(data, scenario)
