"""The stepping loops' test system: a harmonic oscillator, compiled with the loops."""

import casadi as ca
import numpy as np
import pytest

from dcl_sym.codegen import build, library
from dcl_sym.runtime.compiled import CompiledFunction, Integrator

OMEGA = 3.0


def _oscillator_library() -> library.GeneratedLibrary:
    """x1' = x2, x2' = -omega^2 x1 + u (u constant per segment), y = [x1 + x2, t]."""
    t, x, u = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u")
    gain = ca.SX.sym("gain")
    f = ca.Function("osc", [t, x, u, gain], [ca.vertcat(x[1], -OMEGA**2 * x[0] + gain * u),
                                             ca.vertcat(x[0] + x[1], t)],
                    ["t", "x", "u", "gain"], ["x_dot", "y"])
    return library._generate("osc", [f], "double")


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory):
    """The oscillator compiled with the stepping loop, as the simulation library is."""
    lib = _oscillator_library()
    path = build.compile_library(lib, tmp_path_factory.mktemp("osc"),
                                 extra_sources=build.SIMULATION_SOURCES)
    return Integrator(CompiledFunction(path, lib.functions[0]), seg_arg=2)


def _exact(t, x0, u):
    """The oscillator from x0 at t = 0 with a constant input u."""
    c = u / OMEGA**2
    a, b = x0[0] - c, x0[1] / OMEGA
    return np.column_stack([c + a * np.cos(OMEGA * t) + b * np.sin(OMEGA * t),
                            OMEGA * (-a * np.sin(OMEGA * t) + b * np.cos(OMEGA * t))])
