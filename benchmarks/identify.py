"""The identification's target: a 20 s log at 1 kHz identifies in <= 60 s on 2 cores.

The log is made once from the MuJoCo plant (the excitation plan of `dcl-sym excite`,
20 s at 1 kHz, the right wheel 1 % larger, viscous friction), then `identify` is timed
``--rounds`` times (wall clock, the machine's load printed beside it).  Run:
``.venv/bin/python benchmarks/identify.py [--seconds 20 --rate 1000 --rounds 1]``.
"""

from __future__ import annotations

import argparse
import os
import time

from dcl_sym.sim.robot_log import mujoco_log, validate
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides
from dcl_sym.studies.identify import excitation_plan, identify


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args()
    scenario = with_overrides(paper_scenario(), [
        "sensors.encoder_ticks=4096", "sensors.q_noise=[0.001, 0.001, 0.002]",
        "robot.d=0.05", "actuators.tau_max=20", f"simulation.controller_rate={args.rate}",
        "plant.timestep=0.00025"])
    plan = excitation_plan(scenario, duration=args.seconds, rate=args.rate)
    start = time.perf_counter()
    log = validate(mujoco_log(scenario, plan, r_right=0.303, damping=(0.02, 0.03)), scenario)
    print(f"log: {len(log.t)} samples from MuJoCo in {time.perf_counter() - start:.1f} s")
    for k in range(args.rounds):
        load = os.getloadavg()[0]
        start, cpu = time.perf_counter(), time.process_time()
        result = identify(log, scenario)
        print(f"round {k + 1}: identified in {time.perf_counter() - start:.1f} s wall clock, "
              f"{time.process_time() - cpu:.1f} s CPU ({result.iterations} IPOPT iterations; "
              f"load {load:.1f} on {os.cpu_count()} cores; the compiled model cached in "
              "build/cache)")
    print(result.summary())


if __name__ == "__main__":
    main()
