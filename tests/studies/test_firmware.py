import json
import subprocess

import pytest

from dcl_sym.codegen import firmware
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.paper.gains import param_vector
from dcl_sym.studies import firmware as crossbuild
from tests.conftest import BUILD_CACHE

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
    else:  # its own tanh: newlib's pulls expm1 and errno
        assert {"sin", "cos"} <= set(undefined) and "tanh" not in undefined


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
def figures():
    if MISSING:
        pytest.skip(MISSING)
    # the session's compiled-library cache: the measurement's run and host step are the
    # libraries the rest of the suite builds
    return crossbuild.measure(crossbuild.measurement_samples(cache_dir=BUILD_CACHE),
                              param_vector(), 10.0, cache_dir=BUILD_CACHE)


@pytest.fixture(scope="module")
def every_controller():
    """Every shipped controller's f32 step, measured on 8 samples of the first 2 s of its
    own run (the adversarial cases built on them): its budgets, in a few seconds."""
    if MISSING:
        pytest.skip(MISSING)
    return crossbuild.measure_controllers(count=8, duration=2.0, cache_dir=BUILD_CACHE)


#: The budgets a shipped controller's f32 step misses, with the figure measured on its
#: full run (``dcl-sym firmware --every-controller``; docs/guide/firmware.md, *Every
#: controller's step*): a short run may give less, never more.  paper_robust_i's law
#: is 308 operations per call where paper_robust's is 224, and its held and partial
#: evaluations recompute each wheel command and its rate.
MISSED = {"paper_robust_i": {"cycles_m4_worst": 2516, "text_bytes": 4806}}


def _met_targets(fig: dict, f64: dict) -> None:
    """The stack (and the static estimate below it), no double, no .data/.bss in either."""
    assert fig["stack_bytes"] <= firmware.TARGETS["stack_bytes"]
    assert fig["stack_bytes"] >= fig["stack_bytes_static"]
    assert fig["undefined_symbols"] == [] and fig["double_symbols"] == []
    for precision in (fig, f64):
        assert precision["data_bytes"] == 0 and precision["bss_bytes"] == 0


@toolchain
def test_f32_step_meets_its_stack_and_memory_targets(figures):
    _met_targets(figures["f32"], figures["f64"])


@toolchain
def test_f32_step_meets_its_cycle_target(figures):
    assert figures["f32"]["cycles_m4_worst"] <= firmware.TARGETS["cycles_m4_worst"]


@toolchain
def test_f32_step_meets_every_target(figures):
    assert crossbuild.missed_targets(figures) == []


@toolchain
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controllers_f32_step_keeps_its_budgets(every_controller, name):
    # each budget met, or no worse than its recorded miss (which is reported, not met)
    figures = every_controller[name]
    rows = crossbuild.budget_rows(figures)
    assert {key for key, _, _ in rows} == {*firmware.TARGETS, "data_bytes", "bss_bytes"}
    over = {key: value for key, value, limit in rows if value > limit}
    assert set(over) <= set(MISSED.get(name, {})), over
    assert all(value <= MISSED[name][key] for key, value in over.items()), over
    fig = figures["f32"]
    assert fig["double_symbols"] == [] and fig["stack_bytes"] >= fig["stack_bytes_static"]
    missed = crossbuild.missed_targets(figures)
    assert len(missed) == len(over) and all(f"f32 {key} = " in " ".join(missed)
                                            for key in over)


@toolchain
def test_cli_every_controller_prints_the_table_and_names_each_miss(tmp_path, monkeypatch, capsys,
                                                                   every_controller):
    from dcl_sym import cli

    monkeypatch.setattr(crossbuild, "measure_controllers", lambda **k: every_controller)
    out = tmp_path / "controllers.json"
    status = cli.main(["firmware", "--every-controller", "--out", str(out)])
    assert set(json.loads(out.read_text())) == set(CONTROLLERS)
    printed = capsys.readouterr()
    assert all(line.split()[0] in CONTROLLERS for line in
               printed.out.splitlines()[2:2 + len(CONTROLLERS)])
    missed = {name: crossbuild.missed_targets(f) for name, f in every_controller.items()}
    assert status == (1 if any(missed.values()) else 0)
    assert all(f"{name}: {m[0]}" in printed.err for name, m in missed.items() if m)


def test_the_budget_table_says_met_or_missed_per_target():
    met = {"f32": {**dict.fromkeys(firmware.TARGETS, 1), "data_bytes": 0, "bss_bytes": 0}}
    missed = {"f32": {**met["f32"], "text_bytes": firmware.TARGETS["text_bytes"] + 1}}
    head, *lines = crossbuild.budget_table({"a": met, "paper_robust_i": missed})
    assert head.split()[:4] == ["controller", "instructions_worst", "<=", "1,500"]
    assert lines[0].split()[0] == "a" and "MISSED" not in lines[0]
    assert lines[1].count("MISSED") == 1 and "4,097 MISSED" in lines[1]
    # one column per budget, its cells starting where its heading does
    starts = [head.index(key) for key in firmware.TARGETS]
    assert all(line[start - 2:start] == "  " and line[start] != " "
               for line in lines for start in starts)


@toolchain
@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_every_branch_is_counted_entry_to_return(figures, precision):
    fig = figures[precision]
    labels = set(fig["by_case"])
    assert {"typical", "saturated", "integration up to the limit", "1,000 turns",
            "wrapped headings", "error: config corrupted", "error: state never reset",
            "error: out NULL"} <= labels
    worst = max(row["instructions"] for row in fig["by_case"].values())
    assert fig["instructions_worst"] == worst >= fig["instructions_typical"]
    assert fig["by_case"]["integration up to the limit"]["instructions"] > \
        fig["by_case"]["typical"]["instructions"]
    assert fig["by_case"]["error: out NULL"]["instructions"] < 20
    assert 0 < fig["instructions_init"]
    key = "cycles_m4_worst" if precision == "f32" else "cycles_m7_worst"
    assert fig[key] > fig["instructions_worst"]  # divides and loads cost more than 1


@pytest.mark.parametrize("argv, message", [
    (["--controller", "best"], "`--controller` must be one of paper, "),
    (["--controller", "paper_robust", "--record"], "`--record` records the paper's"),
    (["--every-controller", "--controller", "paper"],
     "`--every-controller` measures every shipped controller at its defaults: drop "
     "`--controller`"),
])
def test_cli_refuses_a_bad_controller_or_record(tmp_path, capsys, argv, message):
    from dcl_sym import cli

    assert cli.main(["firmware", "--out", str(tmp_path / "f.json"), *argv]) == 2
    assert message in capsys.readouterr().err


@toolchain
@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_cost_does_not_grow_with_turns(figures, precision):
    by_case = figures[precision]["by_case"]
    assert by_case["1,000 turns"]["instructions"] == by_case["typical"]["instructions"]
    assert by_case["wrapped headings"]["instructions"] == by_case["typical"]["instructions"]


@toolchain
def test_recorded_figures_are_those_measured(figures):
    # the firmware README quotes dcl_sym/codegen/firmware/figures.json; with the same
    # toolchain the measurement is deterministic (refresh: dcl-sym firmware --record;
    # make codegen)
    recorded = json.loads(firmware.FIGURES_PATH.read_text())
    if recorded["toolchain"] != figures["toolchain"]:
        pytest.skip(f"figures recorded with {recorded['toolchain']}")
    for precision in firmware.PRECISIONS:
        for key in ("instructions_typical", "instructions_worst", "instructions_init",
                    "text_bytes", "text_bytes_with_init", "data_bytes", "bss_bytes",
                    "stack_bytes", "stack_bytes_static", "undefined_symbols", "by_case"):
            assert recorded[precision][key] == figures[precision][key], (precision, key)


@toolchain
def test_cli_writes_build_firmware_json(tmp_path, monkeypatch, capsys, figures):
    from dcl_sym import cli

    monkeypatch.setattr(crossbuild, "measure", lambda *a, **k: figures)
    out = tmp_path / "firmware.json"
    status = cli.main(["firmware", "--out", str(out), "--cache", str(BUILD_CACHE)])
    written = json.loads(out.read_text())
    for precision in ("f32", "f64"):
        assert {"text_bytes", "data_bytes", "bss_bytes", "stack_bytes", "instructions_worst",
                "instructions_typical", "cycles_m7_worst", "undefined_symbols"} \
            <= set(written[precision])
    assert "cycles_m4_worst" in written["f32"]
    # the exit status says whether the targets are met, and the error names each miss
    missed = crossbuild.missed_targets(figures)
    assert status == (1 if missed else 0)
    err = capsys.readouterr().err
    assert all(m in err for m in missed)


@toolchain
@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_a_fast_math_cross_build_is_refused(tmp_path, precision):
    src = firmware.firmware_sources()[list(firmware.PRECISIONS).index(precision)]
    (tmp_path / f"{src.name}.h").write_text(src.header)
    (tmp_path / f"{src.name}.c").write_text(src.source)
    proc = subprocess.run(["arm-none-eabi-gcc", *crossbuild.cross_flags(precision),
                           "-ffast-math", "-c", str(tmp_path / f"{src.name}.c"), "-o",
                           str(tmp_path / "x.o")], capture_output=True, text=True)
    assert proc.returncode != 0
    assert "must not be built with -ffast-math or -ffinite-math-only" in proc.stderr
