"""The toolkit's model checked against MuJoCo, an independent physics engine: the same
robot, the same torques, two answers (``[plant] engine = "model" | "mujoco"``).

Closed-loop tracking alone cannot tell a wrong model (the controller cancels V_bar:
with the mass-centre offset reversed the loop still tracks within millimetres), so
there are two checks:

- :func:`open_loop_check`: the response of each engine to one torque profile, held at
  each sample, over T seconds (no controller to hide a difference): the largest
  distance between the two paths, in % of the path's length, and of the headings;
- :func:`closed_loop_check`: the sampled run of a scenario on each engine: the largest
  distance between the postures and between the torques (in % of the peak torque).

With friction high enough that no wheel slips, both agree to the numbers
docs/guide/mujoco.md gives; a robot with its wheels swapped (the sign of the turn) or its
offset reversed does not.  :func:`engine_figure` draws the two runs' paths, torques and slip.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..controllers.closed_loop import plant_rk4_step
from ..controllers.layout import PLANT_STATE
from ..core.reference import REFERENCES
from ..fileio import atomic_write_bytes, atomic_write_text
from ..sim.limits import scenario_params
from ..sim.mujoco_plant import MujocoPlant, mjcf
from ..sim.scenario import Scenario
from ..sim.scenario_toml import paper_scenario

__all__ = ["closed_loop_check", "crosscheck", "demo_torque", "engine_figure",
           "open_loop_check", "wrong_robots"]


def demo_torque(t: float) -> np.ndarray:
    """A torque profile [N m] (left, right) that drives and turns both ways: about
    1-1.8 N m per wheel, well inside what friction holds at mu = 100."""
    return np.array([1.4 + 0.4 * math.sin(1.3 * t), 1.4 + 0.4 * math.sin(0.7 * t + 1.0)])


def _model_open_loop(scenario: Scenario, torque, T: float, dt: float) -> np.ndarray:
    """[t, x, y, theta, v, omega] of the model (RK4 at dt) from rest at q = 0."""
    step = plant_rk4_step(REFERENCES[scenario.reference])
    _, p_plant = scenario_params(scenario)
    Y = np.zeros(PLANT_STATE.width)
    motion = PLANT_STATE.through("q", "nu")
    rows = [np.concatenate([[0.0], Y[motion]])]
    for k in range(round(T / dt)):
        t = k * dt
        Y = np.array(step(t, Y, torque(t), np.zeros(2), p_plant, dt)).ravel()
        rows.append(np.concatenate([[(k + 1) * dt], Y[motion]]))
    return np.array(rows)


def _mujoco_open_loop(scenario: Scenario, torque, T: float, dt: float,
                      xml: str | None) -> np.ndarray:
    """MuJoCo's states (:meth:`MujocoPlant.state`) at each sample, from rest at q = 0."""
    plant = MujocoPlant(scenario.plant_params, scenario.physics, xml=xml)
    plant.reset(np.zeros(3), np.zeros(2))
    rows = [plant.state()]
    for k in range(round(T / dt)):
        rows.append(plant.advance((k + 1) * dt, torque(k * dt), np.zeros(2))[-1])
    return np.array(rows)


def open_loop_check(scenario: Scenario, torque: Callable[[float], np.ndarray] = demo_torque,
                    T: float = 5.0, dt: float = 1e-3, xml: str | None = None) -> dict:
    """The model and MuJoCo driven by ``torque(t)`` [N m], held over each dt [s], for
    T [s], from rest at q = 0, both with the scenario's plant (and its ``I_w``).

    ``xml``: an MJCF to give MuJoCo instead of the scenario's robot (a robot built
    wrongly on purpose).  Returns ``path`` [m] (the model's path length),
    ``position`` [m] and ``heading`` [rad] (the largest differences), ``position_pct``
    (position in % of path), ``peak_wheel_slip`` and ``peak_side_slip`` [m/s]
    (MuJoCo's), and the two trajectories ``model`` and ``mujoco``.
    """
    model = _model_open_loop(scenario, torque, T, dt)
    engine = _mujoco_open_loop(scenario, torque, T, dt, xml)
    path = float(np.sum(np.hypot(*np.diff(model[:, 1:3], axis=0).T)))
    position = float(np.max(np.hypot(*(model[:, 1:3] - engine[:, 1:3]).T)))
    return {"path": path, "position": position, "position_pct": 100 * position / path,
            "heading": float(np.max(np.abs(model[:, 3] - engine[:, 3]))),
            "peak_wheel_slip": float(np.max(np.abs(engine[:, 8:10]))),
            "peak_side_slip": float(np.max(np.abs(engine[:, 10]))),
            "model": model, "mujoco": engine}


def _at(result, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` of ``result``'s solution at times t (linear between its rows)."""
    return np.column_stack([np.interp(t, result.t, values[:, i])
                            for i in range(values.shape[1])])


def closed_loop_check(model_result, mujoco_result) -> dict:
    """The largest differences between a sampled run on the model and the same run on
    MuJoCo (their solutions, compared at the model's times): ``position`` [m],
    ``heading`` [rad], ``torque`` [N m] and ``torque_pct`` (in % of the model's peak
    torque)."""
    model, engine = model_result.solution or model_result, mujoco_result.solution or mujoco_result
    t = model.t
    position = np.hypot(*(model.q[:, 0:2] - _at(engine, t, engine.q[:, 0:2])).T)
    torque = np.abs(model.tau - _at(engine, t, engine.tau))
    heading = np.abs(model.q[:, 2] - _at(engine, t, engine.q[:, 2:3])[:, 0])
    peak = float(np.max(np.abs(model.tau)))
    return {"position": float(position.max()), "heading": float(heading.max()),
            "torque": float(torque.max()), "torque_pct": 100 * float(torque.max()) / peak}


def engine_figure(model_result, mujoco_result, path: str | Path, title: str = "") -> Path:
    """Model vs MuJoCo: the paths [m], the torques [N m] and MuJoCo's slip [m/s] of two
    runs of one scenario, drawn from their solutions, as a PNG at ``path``."""
    model, engine = model_result.solution or model_result, mujoco_result.solution or mujoco_result
    figure = Figure(figsize=(11, 8), layout="constrained")
    top, right = figure.add_subplot(2, 2, 1), figure.add_subplot(2, 2, 2)
    torques, slip = figure.add_subplot(2, 2, 3), figure.add_subplot(2, 2, 4)
    top.plot(model.q_r[:, 0], model.q_r[:, 1], color="0.7", lw=3, label="reference")
    top.plot(model.q[:, 0], model.q[:, 1], label="model")
    top.plot(engine.q[:, 0], engine.q[:, 1], "--", label="MuJoCo")
    top.set(xlabel="x [m]", ylabel="y [m]", title="path", aspect="equal")
    top.legend()
    for result, style, name in ((model, "-", "model"), (engine, "--", "MuJoCo")):
        error = np.hypot(result.q_e[:, 0], result.q_e[:, 1])
        right.semilogy(result.t, np.maximum(error, 1e-6), style, label=name)
        for k, wheel in enumerate(("left", "right")):
            torques.plot(result.t, result.tau[:, k], style, lw=0.8, label=f"{name} τ_{wheel[0]}")
    right.set(xlabel="t [s]", ylabel="position error [m]", title="tracking error")
    right.legend()
    torques.set(xlabel="t [s]", ylabel="wheel torque [N m]", title="torques")
    torques.legend(fontsize="small", ncol=2)
    names = ("left wheel", "right wheel", "sideways (axle)")
    for k, name in enumerate(names):
        slip.plot(engine.t, engine.outputs["slip"][:, k], lw=0.8, label=name)
    slip.set(xlabel="t [s]", ylabel="slip speed [m/s]", title="MuJoCo: slip")
    slip.legend()
    if title:
        figure.suptitle(title)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return atomic_write_bytes(Path(path), buffer.getvalue())


def _swapped_wheels(xml: str) -> str:
    """The MJCF with the left motor on the right wheel and the right motor on the left:
    the turn's sign convention reversed."""
    return (xml.replace('joint="phi_l"', 'joint="SWAP"').replace('joint="phi_r"', 'joint="phi_l"')
            .replace('joint="SWAP"', 'joint="phi_r"'))


def wrong_robots(scenario: Scenario) -> dict[str, tuple[Scenario, str]]:
    """Robots built wrongly on purpose, each (the model's scenario, MuJoCo's MJCF), that
    the open-loop check must fail: the wheels swapped, the offset reversed, and wheel
    inertia that the model does not know."""
    plant, physics = scenario.plant_params, scenario.physics
    right = mjcf(plant, physics)
    return {
        "wheels swapped": (scenario, _swapped_wheels(right)),
        "offset reversed": (scenario, mjcf(replace(plant, d=-plant.d), physics)),
        "wheel inertia unknown to the model": (replace(scenario, physics=replace(
            physics, I_w=0.0)), right),
    }


def crosscheck(simulator, out: str | Path) -> dict:
    """The whole check, as ``dcl-sym crosscheck`` runs it: open loop with wheels of 0.2 kg
    and 0.01 kg m^2 (and MuJoCo's step halved, and the wrong robots), then the paper's
    scenario at 1 kHz on both engines; writes ``OUT/crosscheck.json`` and
    ``OUT/model_vs_mujoco.png``, returns the numbers."""
    out = Path(out)
    base = paper_scenario()
    wheels = replace(base, physics=replace(base.physics, I_w=0.01, m_w=0.2))
    numbers = {"open_loop": _trimmed(open_loop_check(wheels)),
               "open_loop_halved_step": _trimmed(open_loop_check(replace(
                   wheels, physics=replace(wheels.physics, timestep=wheels.physics.timestep / 2))))}
    numbers["wrong_robots"] = {name: _trimmed(open_loop_check(scenario, xml=xml))
                               for name, (scenario, xml) in wrong_robots(wheels).items()}
    sampled = replace(base, controller_rate=1000.0)
    model = simulator.run(sampled)
    engine = simulator.run(replace(sampled, physics=replace(base.physics, engine="mujoco")))
    numbers["closed_loop"] = closed_loop_check(model, engine)
    engine_figure(model, engine, out / "model_vs_mujoco.png",
                  "the paper's scenario at 1 kHz: the model and MuJoCo (friction 100)")
    atomic_write_text(out / "crosscheck.json", json.dumps(numbers, indent=2) + "\n")
    return numbers


def _trimmed(check: dict) -> dict:
    return {k: v for k, v in check.items() if k not in ("model", "mujoco")}
