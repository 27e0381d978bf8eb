"""The robot's log: CSV and MCAP read alike, and the bad-input table (each error names
the row or the column)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dcl_sym.errors import LogError
from dcl_sym.sim.robot_log import (
    COLUMNS,
    MIN_SAMPLES,
    RobotLog,
    read_csv,
    read_log,
    validate,
    write_csv,
)
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides

TICKS = 2048


@pytest.fixture(scope="module")
def scenario():
    return with_overrides(paper_scenario(), [
        f"sensors.encoder_ticks={TICKS}", "sensors.q_noise=[0.001, 0.001, 0.002]",
        "simulation.controller_rate=100"])


def _log(n: int = 200, dt: float = 0.01) -> RobotLog:
    """A robot driving an arc at v = 0.3 m/s, omega = 0.5 rad/s, measured exactly."""
    t = np.arange(n) * dt
    R, r = 0.25, 0.3
    v, omega = 0.3, 0.5
    theta = omega * t
    x = v / omega * np.sin(theta)
    y = v / omega * (1 - np.cos(theta))
    phi = np.column_stack([(v - R * omega) * t / r, (v + R * omega) * t / r])
    counts = np.floor(phi * TICKS / (2 * math.pi))
    return RobotLog(t=t, tau=np.ones((n, 2)), counts=counts,
                    pose=np.column_stack([x, y, theta]))


def _with(log: RobotLog, **changes) -> RobotLog:
    return RobotLog(**{**log.__dict__, **changes})


def test_csv_round_trip_and_validation_passes(tmp_path, scenario):
    log = _log()
    path = write_csv(tmp_path / "log.csv", log)
    back = read_log(path)
    assert np.array_equal(back.table, log.table)
    checked = validate(back, scenario)
    assert np.array_equal(checked.counts, log.counts)


def test_csv_columns_in_any_order(tmp_path):
    log = _log()
    order = list(reversed(COLUMNS))
    lines = [",".join(order)] + [",".join(repr(float(row[COLUMNS.index(c)])) for c in order)
                                 for row in log.table]
    (tmp_path / "log.csv").write_text("\n".join(lines) + "\n")
    assert np.array_equal(read_csv(tmp_path / "log.csv").table, log.table)


@pytest.mark.parametrize("header, match", [
    ("t,tau_l,tau_r,enc_l,enc_r,x,y", "missing column\\(s\\) theta"),
    ("t,tau_l,tau_r,enc_l,enc_r,x,y,theta,z", "extra column\\(s\\) z"),
])
def test_missing_or_extra_columns(tmp_path, header, match):
    (tmp_path / "log.csv").write_text(header + "\n" + ",".join(["0"] * len(header.split(",")))
                                      + "\n")
    with pytest.raises(LogError, match=match):
        read_csv(tmp_path / "log.csv")


def test_not_a_number_names_row_and_column(tmp_path):
    (tmp_path / "log.csv").write_text(",".join(COLUMNS) + "\n0,1,1,0,0,0,0,0\n0.1,1,x,0,0,0,0,0\n")
    with pytest.raises(LogError, match="row 2, column `tau_r`: not a number"):
        read_csv(tmp_path / "log.csv")


def _bad(table_edit):
    log = _log()
    table = log.table.copy()
    table_edit(table)
    return RobotLog(t=table[:, 0], tau=table[:, 1:3], counts=table[:, 3:5], pose=table[:, 5:8])


@pytest.mark.parametrize("edit, match", [
    (lambda a: a.__setitem__((50, 6), np.nan), "row 51, column `y`: must be finite, got nan"),
    (lambda a: a.__setitem__((7, 1), np.inf), "row 8, column `tau_l`: must be finite"),
    (lambda a: a.__setitem__((30, 0), a[29, 0]), "row 31: `t` must increase"),
    (lambda a: a.__setitem__((120, 4), a[120, 4] + TICKS), "row 121, column `enc_r`: the "
     "count jumps"),
    (lambda a: a.__setitem__((slice(100, None), 5), a[100:, 5] + 0.5), "rows .*: the pose "
     "moves .* the pose contradicts the encoders"),
    (lambda a: a.__setitem__((slice(None), 3), a[:, 4].copy()), "the pose turns .* the pose "
     "contradicts the encoders"),
])
def test_bad_input_table(scenario, edit, match):
    with pytest.raises(LogError, match=match):
        validate(_bad(edit), scenario)


def test_too_short(scenario):
    log = _log(n=MIN_SAMPLES - 1)
    with pytest.raises(LogError, match=f"too short .* {MIN_SAMPLES - 1} rows, at least "
                       f"{MIN_SAMPLES}"):
        validate(log, scenario)


def test_encoder_ticks_required():
    with pytest.raises(LogError, match="`sensors.encoder_ticks` must be > 0"):
        validate(_log(), paper_scenario())


def test_unknown_suffix_and_missing_file(tmp_path):
    (tmp_path / "log.txt").write_text("")
    with pytest.raises(LogError, match="must end in .csv or .mcap"):
        read_log(tmp_path / "log.txt")
    with pytest.raises(LogError, match="no such file"):
        read_log(tmp_path / "nothing.csv")
