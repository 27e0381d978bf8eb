"""``dcl-sym margins``' sample-chain stages (dcl_sym.cli.design): the actuator lag and
the timing jitter from a scenario's [actuators] and [timing] or from flags, checked
before any work."""

from __future__ import annotations

import argparse

import pytest

from dcl_sym.cli import main
from dcl_sym.cli.design import _margin_stages


def _args(**given) -> argparse.Namespace:
    return argparse.Namespace(**{"config": None, "lag": None, "jitter": None, **given})


def test_the_stages_come_from_the_scenario_and_the_flags_win(tmp_path):
    config = tmp_path / "s.toml"
    config.write_text("[simulation]\ncontroller_rate = 1000.0\n"
                      "[actuators]\nlag = 0.004\n[timing]\njitter = 0.1\n")
    assert _margin_stages(_args()) == (0.0, 0.0)
    assert _margin_stages(_args(config=str(config))) == (0.004, 0.1)
    assert _margin_stages(_args(config=str(config), lag=0.002)) == (0.002, 0.1)
    assert _margin_stages(_args(config=str(config), jitter=0.0)) == (0.004, 0.0)


@pytest.mark.parametrize("argv, message", [
    (["--lag", "-0.002"], "`actuator_lag` must be a finite number >= 0 s (0: no lag), "
                          "got -0.002"),
    (["--lag", "nan"], "`actuator_lag` must be a finite number >= 0 s"),
    (["--jitter", "1.5"], "`jitter` must be a fraction of the period in [0, 1), got 1.5"),
])
def test_bad_stages_are_refused_before_any_work(tmp_path, capsys, argv, message):
    out = tmp_path / "m.json"
    assert main(["margins", "--rate", "1000", *argv, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err and not out.exists()


def test_a_bad_scenario_is_refused_before_any_work(tmp_path, capsys):
    config = tmp_path / "s.toml"
    config.write_text("[simulation]\ncontroller_rate = 1000.0\n[timing]\njitter = 2.0\n")
    out = tmp_path / "m.json"
    assert main(["margins", "--rate", "1000", "--config", str(config), "--out",
                 str(out)]) == 2
    assert "`timing.jitter` must be a fraction of the period" in capsys.readouterr().err
    assert not out.exists()
