"""``dcl-sym margins``' sample-chain stages (dcl_sym.cli.design): the actuator lag and
the timing jitter from a scenario's [actuators] and [timing] or from flags, checked
before any work."""

from __future__ import annotations

import argparse

import pytest

from dcl_sym.cli import main
from dcl_sym.cli.design import _margin_problem, _margin_stages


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


def _problem_args(**given) -> argparse.Namespace:
    return argparse.Namespace(**{"controller": None, "rate": None, "delay": None,
                                 "reference": None, "config": None, **given})


def test_a_tuned_scenario_gives_its_controller_gains_rate_delay_and_run(tmp_path, capsys):
    config = tmp_path / "tuned.toml"
    config.write_text('[controller]\nname = "kanayama_ct"\n[gains.kanayama_ct]\nK_x = 3.5\n'
                      "[robot]\nm = 3.3\n[simulation]\ncontroller_rate = 500.0\n"
                      "[sensors]\ndelay = 2\n[actuators]\ntau_max = 4.0\n")
    name, rate, delay, fields = _margin_problem(_problem_args(config=str(config)))
    assert (name, rate, delay) == ("kanayama_ct", 500.0, 2)
    assert fields["gains"].K_x == 3.5 and fields["robot"].m == 3.3
    assert (fields["nominal_rate"], fields["nominal_delay"], fields["torque_limit"]) == \
        (500.0, 2, 4.0)
    # the flags win; another controller than the scenario's gets its own defaults
    name, rate, delay, fields = _margin_problem(_problem_args(
        config=str(config), controller="paper", rate=1000.0, delay=0))
    assert (name, rate, delay, "gains" in fields) == ("paper", 1000.0, 0, False)
    assert fields["nominal_rate"] == 1000.0
    assert _margin_problem(_problem_args(rate=100.0)) == ("paper", 100.0, 0,
                                                          {"reference": "figure_eight"})
    out = tmp_path / "m.json"
    assert main(["margins", "--out", str(out)]) == 2
    assert "`--rate` must be given" in capsys.readouterr().err and not out.exists()


def test_firmware_of_a_tuned_scenario_is_made_for_its_gains(tmp_path, capsys, monkeypatch):
    from dcl_sym.runtime import firmware
    from dcl_sym.studies import firmware as measuring
    from dcl_sym.studies.firmware import ToolchainMissing

    asked = []

    def rates(controller, robot, gains):  # the stable-rate analysis is tested apart
        asked.append((controller.name, robot.m, gains.K_x))
        return (50.0, 100.0, 200.0)

    def no_toolchain(**kwargs):
        raise ToolchainMissing("no arm-none-eabi-gcc (test)")

    monkeypatch.setattr(firmware, "stable_rates", rates)
    monkeypatch.setattr(measuring, "measurement_samples", no_toolchain)
    config = tmp_path / "tuned.toml"
    config.write_text('[controller]\nname = "kanayama_ct"\n[gains.kanayama_ct]\nK_x = 3.5\n'
                      "[robot]\nm = 3.3\n")
    sources = tmp_path / "src"
    assert main(["firmware", "--config", str(config), "--sources", str(sources),
                 "--out", str(tmp_path / "f.json")]) == 2
    assert asked == [("kanayama_ct", 3.3, 3.5)]
    assert "no arm-none-eabi-gcc" in capsys.readouterr().err
    written = sorted(p.name for p in sources.iterdir())
    assert len(written) == 4 and all(n.startswith("dcl_") for n in written)
    source = next(sources.glob("*f32.c")).read_text()
    assert "of p = {3.2999999999999998, 0.10000000000000001, 0.25, 0.29999999999999999, " \
        "0.10000000000000001, 3.5," in source  # init refuses any other p
    # its table: 1 / (1.5 x the stable rate) per lag, the safety factor 1.5
    assert "dt_stable[DCL_KANAYAMA_CT_F32_N_LAGS] = {0.013333334f, 0.006666667f, " \
        "0.0033333334f}" in source
