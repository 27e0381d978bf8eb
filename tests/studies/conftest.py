"""Scenarios shared by the comparison tests."""

from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides

#: The paper's scenario shortened to 3 s, its disturbance steps moved inside.
SHORT = ["simulation.T=3.0", "disturbance.left.steps=[[1.0, 2.0, 40.0]]",
         "disturbance.right.steps=[[0.5, 1.5, 55.0]]"]
TRANSIENT = 1.0


def short(*extra: str):
    return with_overrides(paper_scenario(), [*SHORT, *extra])
