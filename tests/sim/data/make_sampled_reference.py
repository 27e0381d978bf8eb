"""Write ``sampled_reference.npz``: every array (solution and record), the steps and the
metrics (JSON) of the runs of :func:`tests.sim.sampled_cases.cases`, and the error
message of each run of :func:`tests.sim.sampled_cases.failing`, as the simulator of this
checkout makes them.
Run from the repository root: ``python tests/sim/data/make_sampled_reference.py``."""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parents[3]))

from dcl_sym.sim.simulator import Simulator  # noqa: E402
from tests.sim.sampled_cases import REFERENCE, cases, failing  # noqa: E402

simulator, arrays = Simulator(), {}
for name, scenario in cases().items():
    result = simulator.run(scenario)
    views = {"record": result, "solution": result.solution or result}
    for view, run in views.items():
        arrays.update({f"{name}/{view}/{key}": a for key, a in run.arrays().items()})
    arrays[f"{name}/steps"] = np.array(result.steps)
    arrays[f"{name}/metrics"] = np.array(json.dumps(result.metrics))
for name, scenario in failing().items():
    try:
        simulator.run(scenario)
    except Exception as err:  # noqa: BLE001 - the message is the reference
        arrays[f"{name}/error"] = np.array(f"{type(err).__name__}: {err}")
np.savez_compressed(REFERENCE, **arrays)
print(f"{REFERENCE}: {len(arrays)} arrays")
