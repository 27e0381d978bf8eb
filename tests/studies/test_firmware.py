import json

import numpy as np
import pytest

from dcl_sym.codegen import firmware
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.paper.gains import param_vector
from dcl_sym.studies import firmware as crossbuild

MISSING = crossbuild.missing_tools()
toolchain = pytest.mark.skipif(MISSING is not None, reason=f"{MISSING}")
pytestmark = pytest.mark.toolchain


def test_missing_toolchain_names_the_debian_packages(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    message = crossbuild.missing_tools()
    assert "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-user" in message
    with pytest.raises(crossbuild.ToolchainMissing, match="arm-none-eabi-gcc"):
        crossbuild.compile_object(firmware.firmware_sources()[0], "/tmp")


@toolchain
@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_cross_compiles_with_warnings_as_errors(tmp_path, precision):
    src = firmware.firmware_sources()[list(firmware.PRECISIONS).index(precision)]
    obj, stack = crossbuild.compile_object(src, tmp_path)
    assert obj.exists() and stack[f"{src.name}_step"] > 0
    undefined = crossbuild.undefined_symbols(obj)
    if precision == "f32":  # no double anywhere: no soft-double, no double libm
        assert not [s for s in undefined if s.startswith("__aeabi_d")]
        assert not set(undefined) & {"sin", "cos", "tanh", "sqrt", "exp"}
        assert not [s for s in undefined if crossbuild.DOUBLE_SYMBOLS.match(s)]
    else:
        assert {"sin", "cos", "tanh"} <= set(undefined)


@toolchain
@pytest.mark.parametrize("precision", ["f32", "f64"])
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controller_cross_compiles_with_warnings_as_errors(tmp_path, name, precision):
    sources = firmware.firmware_sources(firmware.controller_layout(CONTROLLERS[name]))
    src = sources[list(firmware.PRECISIONS).index(precision)]
    obj, stack = crossbuild.compile_object(src, tmp_path)
    assert obj.exists() and stack[f"{src.name}_step"] > 0
    if precision == "f32":  # float throughout: libm's float variants, no soft double
        undefined = crossbuild.undefined_symbols(obj)
        assert not [s for s in undefined if crossbuild.DOUBLE_SYMBOLS.match(s)], undefined


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    if MISSING:
        pytest.skip(MISSING)
    cache = tmp_path_factory.mktemp("cache")
    return crossbuild.measure(crossbuild.measurement_samples(cache_dir=cache), param_vector(),
                              10.0)


@pytest.fixture(scope="module")
def robust_figures(tmp_path_factory):
    """paper_robust's step measured the same way, on samples of its own run."""
    if MISSING:
        pytest.skip(MISSING)
    robust = CONTROLLERS["paper_robust"]
    cache = tmp_path_factory.mktemp("cache")
    samples = crossbuild.measurement_samples(cache_dir=cache, controller="paper_robust")
    return crossbuild.measure(samples, robust.param_vector(), 10.0,
                              firmware.firmware_sources(firmware.controller_layout(robust)))


def _within_targets(f32: dict) -> None:
    assert f32["instructions_per_call"] <= firmware.TARGETS["instructions_per_call"]
    assert f32["instructions_per_call_saturated"] <= firmware.TARGETS["instructions_per_call"]
    assert f32["text_bytes"] <= firmware.TARGETS["text_bytes"]
    assert f32["stack_bytes"] <= firmware.TARGETS["stack_bytes"]
    assert f32["stack_bytes"] >= f32["stack_bytes_static"]
    assert f32["undefined_symbols"] == [] and f32["double_symbols"] == []


@toolchain
def test_f32_step_meets_its_targets_on_a_cortex_m4(figures):
    _within_targets(figures["f32"])


@toolchain
def test_the_robust_f32_step_meets_the_papers_targets(robust_figures):
    _within_targets(robust_figures["f32"])
    assert robust_figures["f32"]["samples"] == 32
    fig = robust_figures["f32"]
    assert abs(fig["instructions_per_call_1000_turns"] - fig["instructions_per_call"]) \
        <= 0.01 * fig["instructions_per_call"]


@pytest.mark.parametrize("argv, message", [
    (["--controller", "best"], "`--controller` must be one of paper, "),
    (["--controller", "paper_robust", "--record"], "`--record` records the paper's"),
])
def test_cli_refuses_a_bad_controller_or_record(tmp_path, capsys, argv, message):
    from dcl_sym import cli

    assert cli.main(["firmware", "--out", str(tmp_path / "f.json"), *argv]) == 2
    assert message in capsys.readouterr().err


@toolchain
@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_cost_does_not_grow_with_turns(figures, precision):
    fig = figures[precision]
    assert abs(fig["instructions_per_call_1000_turns"] - fig["instructions_per_call"]) \
        <= 0.01 * fig["instructions_per_call"]


@toolchain
def test_recorded_figures_are_those_measured(figures):
    # the firmware README quotes dcl_sym/firmware_figures.json; with the same toolchain
    # the measurement is deterministic (refresh: dcl-sym firmware --record; make codegen)
    recorded = json.loads(firmware.FIGURES_PATH.read_text())
    if recorded["toolchain"] != figures["toolchain"]:
        pytest.skip(f"figures recorded with {recorded['toolchain']}")
    for precision in firmware.PRECISIONS:
        for key in ("instructions_per_call", "instructions_per_call_1000_turns",
                    "instructions_per_call_saturated", "text_bytes", "text_bytes_with_init",
                    "stack_bytes", "stack_bytes_static", "undefined_symbols"):
            assert recorded[precision][key] == figures[precision][key], (precision, key)


@toolchain
def test_cli_writes_build_firmware_json(tmp_path, monkeypatch, figures):
    from dcl_sym import cli

    monkeypatch.setattr(crossbuild, "measure", lambda *a, **k: figures)
    out = tmp_path / "firmware.json"
    assert cli.main(["firmware", "--out", str(out), "--cache", str(tmp_path)]) == 0
    written = json.loads(out.read_text())
    for precision in ("f32", "f64"):
        assert {"text_bytes", "stack_bytes", "instructions_per_call",
                "undefined_symbols"} <= set(written[precision])
    assert np.isfinite(written["f32"]["instructions_per_call"])
