import pytest

from dcl_sym import errors, fileio
from dcl_sym.codegen import build as codegen
from dcl_sym.errors import (
    CodegenError,
    CompileError,
    DclError,
    DiskFullError,
    LibraryError,
    MarginError,
    OutputPathError,
    ParameterError,
    ParameterTypeError,
    ScenarioError,
    SimulationError,
    SweepAborted,
    SweepError,
)
from dcl_sym.sim import scenario, scenario_toml
from dcl_sym.sim import simulator as simulate
from dcl_sym.studies import sweep


@pytest.mark.parametrize("cls, base, code", [
    (ParameterError, ValueError, 2),
    (ParameterTypeError, TypeError, 2),
    (ParameterTypeError, ParameterError, 2),
    (ScenarioError, ValueError, 2),
    (SweepError, ValueError, 2),
    (MarginError, ValueError, 2),
    (OutputPathError, ValueError, 2),
    (CodegenError, RuntimeError, 1),
    (CompileError, CodegenError, 1),
    (LibraryError, RuntimeError, 1),
    (SimulationError, RuntimeError, 1),
    (SweepAborted, RuntimeError, 1),
    (DiskFullError, OSError, 1),
])
def test_one_hierarchy_with_exit_codes(cls, base, code):
    assert issubclass(cls, DclError) and issubclass(cls, base)
    assert cls.exit_code == code


def test_every_error_is_exported():
    assert sorted(errors.__all__) == sorted(
        name for name, value in vars(errors).items()
        if isinstance(value, type) and issubclass(value, DclError))


def test_modules_re_export_their_errors():
    assert codegen.CodegenError is CodegenError and codegen.CompileError is CompileError
    assert simulate.SimulationError is SimulationError
    assert sweep.SweepError is SweepError and sweep.SweepAborted is SweepAborted
    assert scenario.ScenarioError is ScenarioError
    assert fileio.OutputPathError is OutputPathError


def test_a_user_error_is_still_a_value_error():
    with pytest.raises(ValueError, match="unknown key `gains.nope`"):
        scenario_toml.with_overrides(scenario_toml.paper_scenario(), ["gains.nope=1"])
