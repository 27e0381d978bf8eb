"""Scenarios shared by the simulation tests."""

from dataclasses import replace

from dcl_sym.sim.scenario import Disturbance
from dcl_sym.sim.scenario_toml import paper_scenario

# 3 s of the paper's scenario, the left step moved inside the horizon
SHORT = replace(paper_scenario(), T=3.0, left=Disturbance(20.0, ((1.0, 2.0, 40.0),)))

# 1 s of the paper's scenario at 1 kHz, constant disturbances, every step recorded
SAMPLED = replace(paper_scenario(), T=1.0, left=Disturbance(20.0), right=Disturbance(25.0),
                  controller_rate=1000.0, record_dt=0.0)
