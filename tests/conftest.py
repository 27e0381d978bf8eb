"""Shared fixtures: numeric evaluation of SX expressions at named values."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers.paper.gains import PARAM_NAMES, param_vector

#: The repository's root (the tests mirror the package below ``tests/``).
ROOT = Path(__file__).resolve().parent.parent
#: The cache the package's defaults use (compiled libraries; ``verify/``: decided claims),
#: shared by every worker and test (builds and entries are locked and atomic).
BUILD_CACHE = ROOT / "build" / "cache"


def casadi_writes_cut_short(monkeypatch, keep: int) -> None:
    """CasADi writing into a full temporary folder: each C file it generates cut to its
    first ``keep`` characters and every other file emptied, with no error raised."""
    real = ca.CodeGenerator.generate

    def cut(self, prefix=""):
        real(self, prefix)
        for path in Path(prefix).iterdir():
            path.write_text(path.read_text()[:keep] if path.suffix == ".c" else "")

    monkeypatch.setattr(ca.CodeGenerator, "generate", cut)


def record_stable_periods(monkeypatch, controller, folder: Path) -> None:
    """A new controller's stable sample periods recorded beside the shipped ones (what
    ``dcl-sym firmware --record`` does), in a copy in ``folder`` the firmware layout
    reads for the rest of the test."""
    import json

    from dcl_sym.codegen.firmware import LAGS, layout
    from dcl_sym.verify.margins import lowest_stable_rate

    recorded = json.loads(layout.STABLE_PERIODS_PATH.read_text())
    recorded[controller.name] = {"lowest_stable_rate_hz": [
        lowest_stable_rate(controller, lag) for lag in range(LAGS)]}
    path = folder / "stable_periods.json"
    path.write_text(json.dumps(recorded))
    monkeypatch.setattr(layout, "STABLE_PERIODS_PATH", path)


def numeric(expr, **values):
    """Evaluate an SX expression; symbols not given take the paper's parameter values."""
    defaults = dict(zip(PARAM_NAMES, param_vector(), strict=True))
    syms = ca.symvar(ca.SX(expr))
    args = [values.get(s.name(), defaults.get(s.name())) for s in syms]
    missing = [s.name() for s, a in zip(syms, args, strict=True) if a is None]
    if missing:
        raise KeyError(f"no value for {missing}")
    out = ca.Function("f", syms, [expr])(*args) if syms else ca.evalf(expr)
    return np.array(out, dtype=float).reshape(ca.SX(expr).shape).squeeze()


def pytest_collection_modifyitems(items):
    """The docs site's tests first: their cold build (the studies executed) is the
    longest single file, so under ``make test`` (a file per worker) the rest runs beside
    it instead of after it; the order is otherwise kept."""
    items.sort(key=lambda item: not item.nodeid.startswith("tests/docs/"))


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def simulator():
    """One simulator for the whole session, on the cache the package's defaults use
    (``build/cache``): each library is compiled once for every worker and every test that
    runs with the defaults (builds are locked and atomic across processes)."""
    from dcl_sym.sim.simulator import Simulator

    return Simulator(BUILD_CACHE)
