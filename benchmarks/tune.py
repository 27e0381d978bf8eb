"""The figures of a tuned design: ``dcl-sym tune`` on real_robot, then the
tuned gains on the failing case and on plants of the uncertainty set that the
tuning did not use, beside the scenario's own gains.

    .venv/bin/python benchmarks/tune.py --out build/tune_bench.json
    .venv/bin/python benchmarks/tune.py --tuned build/tune/real_robot_tuned.toml ...
    .venv/bin/python benchmarks/tune.py --set requirements.margin_factor=1.6 ...

- **tuning**: the wall time of ``dcl-sym tune --controller paper_robust --config
  real_robot.toml`` (``--controller NAME``: another) with its default budget (one
  run, measured: it is minutes, not a timing of microseconds), its exit and log; when
  it ends infeasible its message (the binding requirement) is the result and nothing
  else is run; skipped when ``--tuned`` gives a tuned scenario already made.
- **the failing case**: the shipped mujoco_slip robot (MuJoCo, 3 N m, mu =
  0.8) with the sensor chain of encoder_lag, the tuned file's controller with its default
  gains and with the tuned ones: RMS position error after 5 s [mm] and the share of
  time a motor is at its limit; targets <= 5 mm and <= 5 %.
- **unseen plants**: the same on real_robot's plant with other noise seeds, radii,
  masses, inertias, offsets, delays, motor lags, jitters and overrun periods within its
  [uncertainty] (drawn with another seed than the tuning's), on MuJoCo.

"At the limit" is what ``limit_fraction`` bounds (:func:`dcl_sym.studies.tune.at_limit`):
the torque the wheels get at the limit or the command beyond it holding the integrators.

Each figure is one run (MuJoCo is deterministic for a given scenario and seed).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from dcl_sym.fileio import atomic_write_text
from dcl_sym.sim.scenario_toml import load_scenario, with_overrides
from dcl_sym.sim.simulator import Simulator
from dcl_sym.studies.compare_rows import run_row, shipped_scenario
from dcl_sym.studies.tune import at_limit

ROOT = Path(__file__).resolve().parent.parent
REAL_ROBOT = ROOT / "dcl_sym" / "sim" / "scenarios" / "real_robot.toml"
#: The sensor chain of encoder_lag, as set on mujoco_slip for the failing case.
ENCODER_LAG = ["sensors.encoder_ticks=1024", "sensors.delay=1",
               "sensors.q_noise=[0.001,0.001,0.002]", "sensors.nu_noise=[0.01,0.02]"]
TRANSIENT = 5.0
#: The unseen plants: each a set of changes within real_robot's [uncertainty].
UNSEEN = 4


def _tune(out: Path, controller: str, settings: list[str]) -> dict:
    """Run ``dcl-sym tune`` on real_robot: its wall time [s], exit code and, when it ends
    infeasible (exit 1), its message naming the binding requirement."""
    began = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", "import sys; from dcl_sym.cli import main; "
                           "sys.exit(main())", "tune", "--controller", controller,
                           "--config", str(REAL_ROBOT), "--out", str(out),
                           *(f"--set={setting}" for setting in settings)],
                          capture_output=True, text=True)
    seconds = time.perf_counter() - began
    if done.returncode not in (0, 1):
        raise RuntimeError(f"dcl-sym tune failed (exit {done.returncode}): {done.stderr}")
    return {"seconds": seconds, "exit": done.returncode, "log": done.stdout.splitlines(),
            "error": done.stderr.strip() or None}


def _figures(simulator, scenario) -> dict:
    row, _ = run_row(simulator, scenario, TRANSIENT, record=False)
    return {"status": row["status"], "rms_position_error_mm": 1e3 * row["rms_position_error"],
            "limit_fraction": row["limit_fraction"], "held_fraction": row["held_fraction"],
            "at_limit": at_limit(row), "torque_variation": row["torque_variation"],
            "peak_torque": row["peak_torque"]}


def _unseen(base, rng, stages) -> list[list[str]]:
    """The unseen plants: the robot and sensors drawn by ``rng``, the chain's stages by
    ``stages`` (its own generator, so the robots drawn stay those of the earlier runs)."""
    plants = []
    for _ in range(UNSEEN):
        m, I, d, r = (1 + rng.uniform(low, high) for low, high in
                      ((-0.2, 0.2), (-0.2, 0.2), (-0.3, 0.3), (-0.03, 0.03)))
        plants.append([f"plant.m={base.robot.m * m!r}", f"plant.I={base.robot.I * I!r}",
                       f"plant.d={base.robot.d * d!r}", f"plant.r={base.robot.r * r!r}",
                       f"sensors.delay={int(rng.integers(1, 3))}",
                       f"sensors.seed={int(rng.integers(1, 10_000))}",
                       f"actuators.lag={stages.uniform(0.0, 0.005)!r}",
                       f"timing.jitter={stages.uniform(0.0, 0.1)!r}",
                       f"timing.overrun_every={int(stages.integers(50, 201))}",
                       f"timing.seed={int(stages.integers(1, 10_000))}"])
    # and the chain's worst corner of the set on the nominal robot, other noise seeds
    plants.append(["sensors.delay=2", "actuators.lag=0.005", "timing.jitter=0.1",
                   "timing.overrun_every=50", f"sensors.seed={int(rng.integers(1, 10_000))}",
                   f"timing.seed={int(stages.integers(1, 10_000))}"])
    return plants


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tuned", help="a tuned real_robot scenario (default: tune it)")
    parser.add_argument("--controller", default="paper_robust",
                        help="the controller tuned (default: paper_robust)")
    parser.add_argument("--out", default="build/tune_bench.json")
    parser.add_argument("--cache", default="build/cache")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="a setting of the tuning, e.g. requirements.margin_factor=1.6")
    args = parser.parse_args()
    report: dict = {}
    tuned_path = Path(args.tuned) if args.tuned else Path(args.out).with_suffix(".toml")
    if not args.tuned:
        report["tune"] = _tune(tuned_path, args.controller, args.set)
        if report["tune"]["exit"]:  # infeasible: its message is the result
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(args.out, json.dumps(report, indent=2) + "\n")
            print(json.dumps(report, indent=2))
            return 0
    tuned = load_scenario(tuned_path)
    report["controller"] = tuned.controller
    simulator = Simulator(args.cache)
    failing = with_overrides(shipped_scenario("mujoco_slip"),
                             [f'controller.name="{tuned.controller}"', *ENCODER_LAG])
    default_gains = failing.descriptor.default_gains()
    report["failing_case"] = {
        "default": _figures(simulator, replace(failing, gains=default_gains)),
        "tuned": _figures(simulator, replace(failing, gains=tuned.gains)),
    }
    base = shipped_scenario("real_robot").with_controller(tuned.controller)
    report["real_robot"] = {"default": _figures(simulator, replace(base, gains=default_gains)),
                            "tuned": _figures(simulator, replace(base, gains=tuned.gains))}
    report["unseen"] = []
    for settings in _unseen(base, np.random.default_rng(2026), np.random.default_rng(2027)):
        plant = with_overrides(base, settings)
        report["unseen"].append({"settings": settings,
                                 "tuned": _figures(simulator, replace(plant,
                                                                      gains=tuned.gains))})
    report["targets"] = {"rms_position_error_mm": 5.0, "limit_fraction": 0.05}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
