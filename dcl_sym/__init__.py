"""dcl_sym: CasADi symbolic design, machine verification and code generation for the
double closed-loop motion/force controller of a nonholonomic wheeled mobile robot.

The public API, name by name.  Each name is imported from its room on first use
(PEP 562), so ``import dcl_sym`` loads neither CasADi's users nor SymPy, matplotlib or
dask until a name that needs them is used.  The layers, from the bottom:
``core`` <- ``controllers`` <- ``verify``, ``codegen`` <- ``runtime`` <- ``sim`` <-
``studies`` <- ``cli`` (see docs/guide/architecture.md).
"""

from __future__ import annotations

import importlib

from .version import __version__ as __version__

#: Every public name -> the module that defines it.
_EXPORTS: dict[str, str] = {
    **dict.fromkeys(("CodegenError", "CompileError", "DclError", "DiskFullError",
                     "LibraryError", "MarginError", "OutputPathError", "ParameterError",
                     "ParameterTypeError", "ScenarioError", "SimulationError", "SweepAborted",
                     "SweepError"), "errors"),
    **dict.fromkeys(("Check", "Claim", "MarginClaim"), "core.checks"),
    "RobotParams": "core.params",
    **dict.fromkeys(("PARAM_NAMES", "Gains", "param_vector"), "controllers.paper.gains"),
    "CONTROLLERS": "controllers",
    "ClosedLoop": "controllers.closed_loop",
    "all_claims": "verify.claims",
    **dict.fromkeys(("ClaimResult", "VerifyOptions", "verify_claim"), "verify.engine"),
    **dict.fromkeys(("decide", "decide_all"), "verify.decide"),
    **dict.fromkeys(("design_ok", "run", "write_reports"), "verify.report"),
    **dict.fromkeys(("MarginOptions", "MarginPlant", "analyze_margins"), "verify.margins"),
    "write_generated": "codegen.library",
    "FirmwareController": "runtime.firmware",
    **dict.fromkeys(("Disturbance", "Scenario", "Sensors"), "sim.scenario"),
    "Actuators": "sim.actuators",
    "Timing": "sim.timing",
    "Wheels": "sim.wheels",
    **dict.fromkeys(("load_scenario", "paper_scenario", "with_overrides"), "sim.scenario_toml"),
    "SimulationResult": "sim.results",
    "Simulator": "sim.simulator",
    **dict.fromkeys(("Variation", "load_table", "parse_variation", "run_sweep"),
                    "studies.sweep"),
    **dict.fromkeys(("RegionOfAttraction", "run_roa"), "studies.roa"),
    "TuningSpec": "studies.tuning",
    **dict.fromkeys(("TuneProblem", "load_problem", "tune_design", "write_tuned"),
                    "studies.tune"),
    "Requirements": "studies.tune_spec",
    "run_comparison": "studies.compare",
}

__all__ = sorted(_EXPORTS, key=lambda name: (not name[0].isupper(), name))


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'dcl_sym' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value  # the next access is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
