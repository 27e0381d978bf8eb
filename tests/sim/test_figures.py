import numpy as np

from dcl_sym.sim.figures import FIGURES, draw_figures, full_resolution
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides


def test_draws_the_five_figures_at_full_resolution(simulator, tmp_path):
    result = simulator.run(with_overrides(paper_scenario(), [
        "simulation.T=2", "disturbance.left.steps=[[1, 1.5, 40]]",
        "disturbance.right.steps=[[0.5, 1.5, 55]]"]))
    run = full_resolution(result)
    # the record and every step of the solution, in time order
    assert set(result.t) | set(result.solution.t) == set(run["t"])
    assert np.all(np.diff(run["t"]) > 0) and len(run["tau"]) == len(run["t"])
    paths = draw_figures(result, tmp_path)
    assert [p.name for p in paths] == list(FIGURES)
    for path in paths:
        data = path.read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 10_000
