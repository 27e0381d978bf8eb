"""dcl-sym compare: the command, its table and figures, its errors; the metrics it adds."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from dcl_sym.cli import main
from dcl_sym.sim.metrics import control_effort, errors_after
from dcl_sym.studies.compare_rows import COLUMNS
from tests.studies.conftest import TRANSIENT

#: The short scenario of tests.studies.conftest as a scenario file.
SHORT_TOML = """\
[simulation]
T = 3.0
[disturbance.left]
steps = [[1.0, 2.0, 40.0]]
[disturbance.right]
steps = [[0.5, 1.5, 55.0]]
"""


# ------------------------------------------------------------------ metrics


def test_control_effort_of_known_signals():
    t = np.linspace(0, 2 * np.pi, 20001)
    # |tau|^2 = sin^2 + cos^2 = 1: the integral is the duration
    assert control_effort(t, np.column_stack([np.sin(t), np.cos(t)])) == \
        pytest.approx(2 * np.pi, rel=1e-12)
    s = np.linspace(0, 1, 2001)
    # integral of t^2 + (2t)^2 over [0, 1] = 5/3, trapezoid error O(h^2)
    assert control_effort(s, np.column_stack([s, 2 * s])) == pytest.approx(5 / 3, rel=1e-6)
    # non-uniform samples weigh by time, not by count
    u = np.concatenate([np.linspace(0, 0.5, 1000, endpoint=False), [1.0]])
    assert control_effort(u, np.full((len(u), 2), 3.0)) == pytest.approx(18.0)
    assert control_effort(np.array([0.0]), np.ones((1, 2))) == 0.0


def test_errors_after_a_fixed_time():
    t = np.linspace(0, 4, 4001)
    q_e = np.zeros((len(t), 3))
    q_e[:, 0] = np.where(t < 1, 1.0, 0.3)  # a large transient, then 0.3 m
    q_e[:, 1] = np.where(t < 1, 0.0, 0.4)
    q_e[:, 2] = np.where(t < 1, 2.0, -0.1)
    e = errors_after(t, q_e, 1.5)
    assert e["rms_position_error"] == pytest.approx(0.5)
    assert e["peak_position_error"] == pytest.approx(0.5)
    assert e["rms_heading_error"] == pytest.approx(0.1)
    assert math.isnan(errors_after(t, q_e, 4.0)["rms_position_error"])


# ------------------------------------------------------------------ the command


@pytest.mark.parametrize("argv, message", [
    (["--controllers", "paper,nope"], "unknown controller 'nope'; known: paper"),
    (["--scenarios", "moon"], "unknown scenario 'moon'; known: paper"),
    (["--scenarios", "paper", "--transient", "20"], "transient .20 s. must end before T"),
])
def test_cli_bad_input_is_one_line_and_exit_2(argv, message, tmp_path, capsys):
    assert main(["compare", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert __import__("re").search(message, err), err


def test_cli_output_path_is_checked_before_the_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["compare", "--controllers", "paper", "--scenarios", "paper",
                 "--out", str(blocker)]) == 2
    assert "is a file" in capsys.readouterr().err


def test_cli_writes_a_row_per_controller_and_scenario(simulator, tmp_path, capsys):
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT_TOML)
    reverse = tmp_path / "short_reverse.toml"
    reverse.write_text(SHORT_TOML + '[reference]\nname = "figure_eight_reverse"\n')
    out = tmp_path / "out"
    code = main(["compare", "--controllers", "paper,kanayama_ct", "--scenarios",
                 f"{scenario},{reverse}", "--transient", str(TRANSIENT), "--out", str(out),
                 "--cache", str(simulator.cache_dir)])
    assert code == 0, capsys.readouterr().err
    with open(out / "compare.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == [f"{n} [{u}]" if u else n for n, u in COLUMNS]
    assert {(r["scenario"], r["controller"]) for r in rows} == {
        (s, c) for s in ("short", "short_reverse") for c in ("paper", "kanayama_ct")}
    assert all(r["status"] == "ok" and r["gains"] == "default" for r in rows)
    marks = {(r["scenario"], r["controller"]): r["covered"] for r in rows}
    assert marks[("short_reverse", "kanayama_ct")] == "no"
    assert marks[("short_reverse", "paper")] == marks[("short", "kanayama_ct")] == "yes"
    paper = next(r for r in rows if r["scenario"] == "short" and r["controller"] == "paper")
    assert float(paper["observer_convergence_time [s]"]) > 0
    ct = next(r for r in rows if r["scenario"] == "short" and r["controller"] == "kanayama_ct")
    assert math.isnan(float(ct["observer_convergence_time [s]"]))  # no observer
    assert float(ct["control_effort [N^2 m^2 s]"]) > 0
    # the shares at the limit that `dcl-sym tune` bounds: no torque limit here, and no
    # integrators in kanayama_ct
    assert float(paper["limit_fraction [1]"]) == float(ct["limit_fraction [1]"]) == 0.0
    assert float(ct["held_fraction [1]"]) == 0.0
    md = (out / "compare.md").read_text()
    assert "| at limit [%] | held [%] |" in md
    assert f"on [{TRANSIENT:g} s, T]" in md and "| short_reverse | kanayama_ct † |" in md
    assert "leaves (0, inf) m/s" in md
    for name in ("metrics_default.png", "error_short.png", "error_short_reverse.png"):
        assert (out / name).stat().st_size > 10_000
