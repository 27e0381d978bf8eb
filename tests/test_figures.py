from dataclasses import replace

from dcl_sym.figures import FIGURES, draw_figures
from dcl_sym.scenario import paper_scenario


def test_draws_the_four_figures(simulator, tmp_path):
    result = simulator.run(replace(paper_scenario(), T=2.0))
    paths = draw_figures(result, tmp_path)
    assert [p.name for p in paths] == list(FIGURES)
    for path in paths:
        data = path.read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 10_000
