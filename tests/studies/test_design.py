"""The synthesis of paper_robust's inner loop (``dcl-sym design``)."""

from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.cli import main
from dcl_sym.controllers.paper.robust import DESIGN_BANDWIDTH, RobustGains, pole_placement
from dcl_sym.core.params import RobotParams
from dcl_sym.errors import MarginError
from dcl_sym.sim.scenario_toml import load_scenario, with_overrides
from dcl_sym.studies import design as design_module
from dcl_sym.studies.design import (
    MARGIN_FACTOR,
    Design,
    design_toml,
    lowest_bandwidth,
    synthesize,
)

_SAMPLED = {"spectral_radius": 0.9992, "stable": True}


def _design(bandwidth: float = 100.0) -> Design:
    """A design with made-up figures (for the file and the command's glue)."""
    return Design(1000.0, 1, RobotParams(), bandwidth,
                  RobustGains(**pole_placement(bandwidth)), 2e-3, 9e-3, 1e-2,
                  {"delay": _SAMPLED, "delay_plus_1": _SAMPLED})


@pytest.mark.parametrize("learning_rate", [5.0, 15.0, 40.0])
def test_lowest_bandwidth_is_where_the_saturated_loop_stops_being_hurwitz(learning_rate):
    bandwidth = lowest_bandwidth(learning_rate)
    g = pole_placement(bandwidth, learning_rate)
    sigma, l, c, mu = g["sigma2"], g["l_v"], g["c1"], g["mu_v"]  # tanh flat: sigma2 alone
    assert (sigma + l) * sigma * l == pytest.approx(mu * (l + c), rel=1e-12)
    roots = np.roots([1.0, sigma + l, sigma * l, mu * (l + c)])
    assert np.max(roots.real) == pytest.approx(0.0, abs=1e-9 * bandwidth)


@pytest.mark.slow
def test_the_synthesis_at_1khz_with_one_sample_gives_the_default_gains():
    found = synthesize(1000.0, 1)
    assert found.bandwidth == DESIGN_BANDWIDTH and found.gains == RobustGains()
    assert found.sensor_delay == pytest.approx(2e-3)
    assert min(found.delay_margin, found.delay_margin_saturated) >= MARGIN_FACTOR * 2e-3
    assert found.sampled["delay"]["stable"] and found.sampled["delay_plus_1"]["stable"]
    # one rad/s more would not keep the margin (the bandwidth is the largest, rounded)
    more = design_module._margins(RobustGains(**pole_placement(DESIGN_BANDWIDTH + 1.0)),
                                  RobotParams())
    assert min(more) < MARGIN_FACTOR * 2e-3


def test_the_gains_file_is_a_scenario_fragment(tmp_path):
    path = tmp_path / "gains.toml"
    path.write_text(design_toml(_design()))
    assert path.read_text().startswith("# paper_robust for 1000 Hz with 1 sample of lag")
    scenario = with_overrides(load_scenario(path), ["controller.name=paper_robust"])
    assert scenario.gains == RobustGains(**pole_placement(100.0))


@pytest.mark.parametrize("rate, delay, match", [
    (-5.0, 1, "`rate` must be a finite number > 0 Hz, got -5.0"),
    (1000.0, -1, "`delay` must be a whole number of samples >= 0, got -1"),
    (100.0, 1, "at 100 Hz the estimator's Euler step allows a bandwidth of at most 25"),
])
def test_impossible_designs_are_refused_with_the_fix(rate, delay, match):
    with pytest.raises(MarginError, match=match):
        synthesize(rate, delay)


def test_design_command_writes_the_gains(tmp_path, capsys, monkeypatch):
    robots = []

    def fake(rate, delay, robot, log=None):
        robots.append(robot)
        return replace(_design(), rate=rate, delay=delay, robot=robot)

    monkeypatch.setattr(design_module, "synthesize", fake)
    out = tmp_path / "g.toml"
    assert main(["design", "--rate", "1000", "--delay", "1", "--set", "robot.I=0.2",
                 "--out", str(out)]) == 0
    assert robots == [RobotParams(I=0.2)]
    printed = capsys.readouterr().out
    assert "bandwidth omega_b = 100 rad/s" in printed and f"wrote {out}" in printed
    assert "[gains.paper_robust]" in out.read_text()
    assert main(["design", "--rate", "500", "--delay", "2"]) == 0  # no --out: printed
    assert "[gains.paper_robust]\ndelta = 1.0" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--rate", "1000", "--out", "g.txt"], "must end in .toml"),
    (["--rate", "0"], "`rate` must be a finite number > 0 Hz, got 0.0"),
    (["--rate", "1000", "--delay", "-2"], "`delay` must be a whole number of samples"),
])
def test_design_command_refuses_bad_requests_first(tmp_path, capsys, argv, message,
                                                   monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(design_module, "synthesize", lambda *a, **k: pytest.fail("worked"))
    assert main(["design", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing written
