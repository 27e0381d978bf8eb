import ctypes
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from dcl_sym.codegen import build, library
from dcl_sym.codegen.flags import STRICT_CFLAGS
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.core.reference import REFERENCES
from dcl_sym.errors import DiskFullError
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides
from dcl_sym.sim.simulator import Simulator
from tests.conftest import ROOT, casadi_writes_cut_short, record_stable_periods
from tests.controllers.test_registry import _guide_example

GENERATED = ROOT / "generated"
N_RANDOM = 10_000


def _files(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


def test_generated_folder_regenerates_byte_for_byte(tmp_path):
    # the whole tree, the firmware folder included
    library.write_generated(tmp_path)
    committed = _files(GENERATED)
    assert "firmware/dcl_controller_f32.c" in committed
    assert committed == _files(tmp_path)
    for name in committed:
        assert (tmp_path / name).read_bytes() == (GENERATED / name).read_bytes(), name


def test_one_source_pair_and_page_per_controller_and_one_shared():
    names = {path.name for path in GENERATED.iterdir() if path.is_file()}
    pairs = [library.COMMON, *(f"dcl_{name}" for name in CONTROLLERS)]
    assert names == {"README.md", "manifest.json",
                     *(f"{pair}{ext}" for pair in pairs for ext in (".c", ".h", ".md"))}


def test_adding_a_controller_adds_its_files_and_changes_the_manifest_and_a_readme_row(
        tmp_path, monkeypatch):
    # the guide's example controller (docs/guide/controllers.md), registered as its text says
    example = _guide_example()["PROPORTIONAL"]
    monkeypatch.setitem(CONTROLLERS, example.name, example)
    record_stable_periods(monkeypatch, example, tmp_path.parent)
    library.write_generated(tmp_path)
    committed, written = set(_files(GENERATED)), set(_files(tmp_path))
    assert written - committed == {
        *(f"dcl_proportional{ext}" for ext in (".c", ".h", ".md")),
        *(f"firmware/dcl_proportional_{p}.{ext}" for p in ("f32", "f64") for ext in "ch")}
    assert committed <= written
    changed = [name for name in sorted(committed)
               if (tmp_path / name).read_bytes() != (GENERATED / name).read_bytes()]
    # the firmware README gains the new controller's row of the stable dt range
    assert changed == ["firmware/README.md", "manifest.json"]
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["libraries"]["dcl_proportional"] == [
        "dcl_controller_proportional", "dcl_controller_step_proportional",
        *(f"dcl_{kind}_{ref}_proportional" for ref in REFERENCES
          for kind in ("sys", "const"))]


def test_a_controller_cannot_take_the_shared_library_name():
    shared = replace(CONTROLLERS["kanayama_ct"], name="common")
    with pytest.raises(library.CodegenError, match="cannot be named `common`: dcl_common.c"):
        library.controller_library(shared)


def test_a_removed_library_leaves_no_file_behind(tmp_path):
    stale = {"files": {"dcl_gone.c": "0", "dcl_gone.md": "0", "../outside": "0"}}
    (tmp_path / "manifest.json").write_text(json.dumps(stale))
    for name in ("dcl_gone.c", "dcl_gone.md", "notes.txt"):
        (tmp_path / name).write_text("old")
    (tmp_path.parent / "outside").write_text("not ours")
    library.write_generated(tmp_path)
    assert not (tmp_path / "dcl_gone.c").exists() and not (tmp_path / "dcl_gone.md").exists()
    assert (tmp_path / "notes.txt").exists() and (tmp_path.parent / "outside").exists()


def test_manifest_indexes_every_file_and_function_and_the_pages_document_them():
    manifest = json.loads((GENERATED / "manifest.json").read_text())
    assert manifest["casadi_version"] == ca.__version__
    assert manifest["cflags"] == list(STRICT_CFLAGS)
    for name, digest in manifest["files"].items():
        assert hashlib.sha256((GENERATED / name).read_bytes()).hexdigest() == digest, name
    libraries = library.generate()
    assert list(manifest["libraries"]) == sorted(lib.name for lib in libraries)
    for lib in libraries:
        page = (GENERATED / f"{lib.name}.md").read_text()
        assert manifest["libraries"][lib.name] == [f.name() for f in lib.functions]
        for f in lib.functions:
            assert f.name() in manifest["functions"]
            assert f"### `{f.name()}`" in page


def test_no_dynamic_memory_in_generated_c():
    for lib in library.generate():
        assert "malloc" not in lib.source and "free(" not in lib.source


STRICT = ["gcc", *STRICT_CFLAGS, "-O2"]


def test_every_source_compiles_alone_and_all_link_together(tmp_path):
    sources = sorted(GENERATED.glob("*.c"))
    assert len(sources) == 1 + len(CONTROLLERS)
    objects = []
    for source in sources:
        objects.append(tmp_path / f"{source.stem}.o")
        subprocess.run([*STRICT, "-fPIC", "-c", str(source), "-o", str(objects[-1])],
                       check=True, capture_output=True)
    # one shared library of them all and the loops: no symbol defined twice
    loops = [str(ROOT / "dcl_sym/codegen/csrc" / name) for name in build.SIMULATION_SOURCES
             if name.endswith(".c")]
    (tmp_path / build.LAYOUT_HEADER).write_text(build.layout_header())  # printed, not a file
    proc = subprocess.run([*STRICT, "-fPIC", "-shared", f"-I{tmp_path}", *map(str, objects),
                           *loops, "-o", str(tmp_path / "all.so"), "-lm"], capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr


def test_a_run_builds_its_controller_the_shared_source_and_the_loop_alone(tmp_path):
    simulator = Simulator(tmp_path)
    scenario = with_overrides(paper_scenario(), [
        "controller.name=kanayama_pi", "simulation.T=0.1", "disturbance.left.steps=[]",
        "disturbance.right.steps=[]"])
    simulator.run(scenario, record=False)
    (path,) = tmp_path.glob("*.so")
    assert path.name.startswith("dcl_kanayama_pi-") and build.check_library(path) is None
    symbols = ctypes.CDLL(str(path))
    for name in ("dcl_controller_step_kanayama_pi", "dcl_sys_circle_kanayama_pi",
                 "dcl_plant_rk4_circle", "dcl_reference_circle", "dcl_integrate",
                 "dcl_sampled", "dcl_sensors_measure", "dcl_metrics"):
        assert hasattr(symbols, name), name
    assert not hasattr(symbols, "dcl_controller_step_paper")
    # the sampled run of the same controller loads the same library
    simulator.run(replace(scenario, controller_rate=1000.0), record=False)
    assert list(tmp_path.glob("*.so")) == [path]


def _random_inputs(f, rng):
    return [rng.uniform(-1, 1, size=(f.size1_in(i), f.size2_in(i) * N_RANDOM))
            for i in range(f.n_in())]


@pytest.mark.parametrize("name", [
    "dcl_controller_step_paper", "dcl_controller_step_paper_printed",
    "dcl_controller_step_kanayama_pi", "dcl_reference_figure_eight",
    "dcl_sys_figure_eight_paper", "dcl_sys_figure_eight_paper_printed",
    "dcl_sys_circle_deluca_ct", "dcl_sys_figure_eight_reverse_kanayama_ct",
    "dcl_sys_limited_figure_eight_paper", "dcl_sys_limited_circle_kanayama_pi",
    "dcl_plant_sys_figure_eight", "dcl_plant_rk4_figure_eight",
])
def test_compiled_equals_casadi_on_random_inputs(name, simulator, rng):
    lib = library.find(name)
    f = {g.name(): g for g in lib.functions}[name]
    compiled = ca.external(name, str(simulator.library(lib.controller)))
    args = _random_inputs(f, rng)
    k = -1 if "controller_step" in name else 0  # dt (or t) >= 0
    args[k] = np.abs(args[k])
    expected = f.map(N_RANDOM)(*args)
    got = compiled.map(N_RANDOM)(*args)
    for e, g in zip(expected if isinstance(expected, tuple) else [expected],
                    got if isinstance(got, tuple) else [got], strict=True):
        e, g = np.array(e), np.array(g)
        assert np.all(np.abs(g - e) <= 1e-12 * np.maximum(1.0, np.abs(e))), name


TINY = library.GeneratedLibrary("tiny", (), "int tiny(void);\nint tiny(void) { return 1; }\n",
                                "", "double")


def test_library_cache_is_keyed_by_content(tmp_path):
    lib = TINY
    first = build.compile_library(lib, tmp_path)
    assert build.compile_library(lib, tmp_path) == first  # reused
    changed = replace(lib, source=lib.source + "\n/* changed */\n")
    second = build.compile_library(changed, tmp_path)
    assert second != first and second.exists()


def test_a_library_sent_elsewhere_is_installed_only_with_its_hash(tmp_path):
    built = build.compile_library(TINY, tmp_path / "here")
    name, data, sha256 = build.library_bytes(built)
    assert name == built.name and sha256 == hashlib.sha256(built.read_bytes()).hexdigest()
    there = tmp_path / "there"
    damaged = data[:100] + bytes([data[100] ^ 1]) + data[101:]
    with pytest.raises(build.LibraryError, match=rf"the received {name} is corrupt: its "
                                                 rf"SHA-256 is \w+, the sender's {sha256}"):
        build.install_library(name, damaged, sha256, there)
    assert not there.exists() or not list(there.iterdir())
    installed = build.install_library(name, data, sha256, there)
    assert installed == there / name and build.check_library(installed) is None
    # compile_library finds it there: nothing is built (no compiler is needed)
    assert build.compile_library(TINY, there) == installed
    with pytest.raises(build.LibraryError, match="`name` must be the file name of a library"):
        build.install_library("../x.so", data, sha256, there)


def test_an_installed_library_that_does_not_load_is_rebuilt_from_the_sources(tmp_path):
    name = build.compile_library(TINY, tmp_path / "here").name
    junk = b"not a shared library for this machine"
    installed = build.install_library(name, junk, hashlib.sha256(junk).hexdigest(), tmp_path)
    assert "does not load" in build.check_library(installed)
    rebuilt = build.compile_library(TINY, tmp_path)
    assert rebuilt == installed and build.check_library(rebuilt) is None


def test_a_library_that_fails_its_check_is_not_sent(tmp_path):
    built = build.compile_library(TINY, tmp_path / "built")
    # a truncated copy (never the file this process has loaded: rewriting a loaded
    # library in place breaks the process)
    copy = tmp_path / built.name
    copy.write_bytes(built.read_bytes()[:-1])
    shutil.copy(built.with_name(built.name + ".sha256"), tmp_path)
    with pytest.raises(build.LibraryError, match="is truncated or changed.*cannot be sent"):
        build.library_bytes(copy)


def test_missing_compiler_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.raises(build.CodegenError, match="no C compiler: `no-such-cc` is not on PATH"):
        build.compile_library(TINY, tmp_path)


@pytest.mark.parametrize("cc, message", [
    ("no-such-cc -m32", r"no C compiler: `no-such-cc` \(from CC='no-such-cc -m32'\) is not on "
                        "PATH"),
    ("", "`CC` is set but empty"),
    ("gcc '-m32", "`CC` cannot be read as a command"),
])
def test_a_bad_compiler_is_named_for_what_it_is(cc, message, tmp_path, monkeypatch):
    monkeypatch.setenv("CC", cc)
    with pytest.raises(build.CodegenError, match=message):
        build.compile_library(TINY, tmp_path)


def test_a_compiler_with_arguments_is_run_with_them(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "env gcc")  # a wrapper, then the compiler
    assert build.check_library(build.compile_library(TINY, tmp_path)) is None
    monkeypatch.setenv("CC", "gcc -DTINY_FAILS=1 -include no_such_header.h")
    with pytest.raises(build.CompileError, match="with `gcc -DTINY_FAILS=1 -include "
                                                 "no_such_header.h` failed .*no_such_header"):
        build.compile_library(TINY, tmp_path)


def test_a_full_cache_folder_is_named_with_the_space_needed(tmp_path, monkeypatch):
    real = subprocess.run

    def full(cmd, **kwargs):  # the compiler's own report of a full disk
        if cmd[0] != "gcc":
            return real(cmd, **kwargs)
        return subprocess.CompletedProcess(cmd, 1, "", "cc1: No space left on device")

    monkeypatch.setattr(subprocess, "run", full)
    with pytest.raises(DiskFullError, match=rf"no space left in {tmp_path} for building "
                                            r"`tiny-\w+.so`: it needs about 90 B, .*choose "
                                            "another --cache"):
        build.compile_library(TINY, tmp_path)
    assert not list(tmp_path.glob("*.so"))


def _full_temporary_folder(monkeypatch):
    """CasADi writing into a full temporary folder: its files cut short, no error."""
    casadi_writes_cut_short(monkeypatch, 600)


def test_a_full_temporary_folder_is_named_and_nothing_is_generated(monkeypatch):
    _full_temporary_folder(monkeypatch)
    x = ca.SX.sym("x")
    functions = [ca.Function("tiny_f", [x], [x ** 2])]
    monkeypatch.setattr(shutil, "disk_usage", lambda path: shutil._ntuple_diskusage(
        65536, 65536, 0))
    with pytest.raises(DiskFullError, match=rf"no space left in {tempfile.gettempdir()} for "
                                            "generating `tiny.c` and `tiny.h`: it needs about "
                                            r"\d.* set TMPDIR to a folder with room"):
        library._generate("tiny", functions, "double")
    monkeypatch.undo()
    _full_temporary_folder(monkeypatch)  # cut short with room to spare: still refused
    with pytest.raises(build.CodegenError, match="CasADi wrote an incomplete tiny.c or tiny.h"):
        library._generate("tiny", functions, "double")


def test_generated_c_that_fails_the_strict_compile_is_not_written(tmp_path, monkeypatch):
    lib = replace(library.common_library(), header="")  # as a full disk once left it
    monkeypatch.setattr(library, "generate", lambda: (lib,))
    with pytest.raises(build.CompileError, match="the generated dcl_common.h fails the strict "
                                                 "compile .*empty translation unit"):
        library.write_generated(tmp_path)
    assert list(tmp_path.iterdir()) == []  # nothing of the set, no temporary folder


def test_failed_compile_reports_the_compiler_message(tmp_path):
    broken = replace(TINY, source="int broken( {\n")
    with pytest.raises(build.CompileError, match=r"compiling tiny.c with `gcc` failed.*error"):
        build.compile_library(broken, tmp_path)
    assert not list(tmp_path.glob("*.so"))


def test_load_gives_a_casadi_function(tmp_path):
    f = build.load("dcl_reference_circle", tmp_path)
    assert np.allclose(np.array(f(0.0)).ravel()[:4], [1, 0, 0.5, 0.5])
    with pytest.raises(KeyError, match="no generated function `nope`"):
        build.load("nope", tmp_path)


def _build_example(tmp_path, use_float):
    exe = tmp_path / ("track_float" if use_float else "track")
    firmware = GENERATED / "firmware"
    sources = [ROOT / "examples/c/track.c", GENERATED / "dcl_common.c",
               firmware / "dcl_controller_f64.c"]
    if use_float:
        sources += [ROOT / "examples/c/float_step.c", firmware / "dcl_controller_f32.c"]
    cmd = [*STRICT, *(["-DDCL_FLOAT"] if use_float else []), f"-I{GENERATED}", f"-I{firmware}",
           *map(str, sources), "-lm", "-o", str(exe)]
    subprocess.run(cmd, check=True, capture_output=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return np.loadtxt(out.splitlines()[1:], delimiter=",")


def test_c_example_matches_python(tmp_path, simulator):
    table = _build_example(tmp_path, use_float=False)
    scenario = replace(paper_scenario(), controller_rate=1000.0, method="rk4", h=1e-3)
    result = simulator.run(scenario)
    common = [(i, j) for i, t in enumerate(table[:, 0])
              for j in np.flatnonzero(np.isclose(result.t, t, atol=1e-9, rtol=0))]
    assert len(common) > 100
    i, j = map(list, zip(*common, strict=True))
    assert np.allclose(table[i, 1:4], result.q[j], atol=1e-9)
    assert np.allclose(table[i, 4:7], result.q_e[j], atol=1e-9)
    assert np.allclose(table[i, 7:9], result.tau[j], atol=1e-7)


def test_c_example_float_tracks_like_double(tmp_path):
    double, single = _build_example(tmp_path, False), _build_example(tmp_path, True)
    assert np.max(np.abs(double[:, 4:7] - single[:, 4:7])) < 1e-5
    assert np.max(np.abs(double[:, 7:9] - single[:, 7:9])) < 1e-3


def test_a_damaged_library_is_rebuilt_with_a_notice(tmp_path, capsys):
    lib = TINY
    path = build.compile_library(lib, tmp_path)
    assert build.check_library(path) is None
    good = path.read_bytes()
    for data, problem in [(good[:100], f"is truncated or changed (100 bytes, {len(good)}"),
                          (b"", "is truncated or changed (0 bytes"),
                          (b"\x7fELF" + bytes(len(good) - 4), "is corrupt")]:
        # a new file in its place: this process still maps the one it checked
        damaged = tmp_path / "damaged"
        damaged.write_bytes(data)
        os.replace(damaged, path)
        assert build.check_library(path).startswith(problem)
        assert build.compile_library(lib, tmp_path) == path
        assert build.check_library(path) is None
        assert f"notice: the cached library {path} {problem}" in capsys.readouterr().err
    Path(f"{path}.sha256").unlink()
    assert build.check_library(path) == "has no valid recorded hash (NAME.so.sha256)"
    build.compile_library(lib, tmp_path)
    assert build.check_library(path) is None


def test_concurrent_builds_do_not_corrupt_each_other(tmp_path):
    fields = (TINY.name, (), TINY.source, TINY.header, TINY.real)
    script = ("import sys; from dcl_sym.codegen import build, library; "
              f"lib = library.GeneratedLibrary{fields!r}; "
              "print(build.compile_library(lib, sys.argv[1]))")
    procs = [subprocess.Popen([sys.executable, "-c", script, str(tmp_path)], text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(4)]
    outputs = [p.communicate() for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, outputs
    (path,) = {out.strip() for out, _ in outputs}
    assert build.check_library(path) is None
    assert not any("notice" in err for _, err in outputs)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporaries


def test_the_cache_key_covers_every_source(tmp_path):
    lib = TINY
    base = build.compile_library(lib, tmp_path)
    other = build.compile_library(replace(lib, header=lib.header + "\n"), tmp_path)
    assert other != base and build.check_library(other) is None
