import ctypes
import math
import re
import subprocess

import casadi as ca
import numpy as np
import pytest

from dcl_sym.codegen import firmware
from dcl_sym.codegen.firmware import Status
from dcl_sym.codegen.firmware.program import scalar_function_body
from dcl_sym.codegen.flags import FIRMWARE_CFLAGS
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.anti_windup import excess_function
from dcl_sym.controllers.closed_loop import controller_step_function
from dcl_sym.controllers.paper.gains import param_vector
from dcl_sym.errors import ParameterError
from dcl_sym.runtime.firmware import FirmwareController
from dcl_sym.sim.firmware_loop import run_firmware_loop
from dcl_sym.sim.scenario_toml import paper_scenario
from tests.conftest import ROOT, record_stable_periods
from tests.controllers.test_registry import _guide_example

FIRMWARE = ROOT / "generated" / "firmware"
STRICT = ["gcc", *FIRMWARE_CFLAGS, "-O2", f"-I{FIRMWARE}"]
Q, NU = [0.1, -0.2, -1.5], [0.3, 0.1]
REF = [0.0, 0.0, 0.2, 1.1, 0.5, 0.0, 0.0, 0.0, 0.0]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("firmware_cache")


@pytest.fixture(scope="module")
def paper_runs(simulator, cache):
    """The paper's run at 1 kHz through each firmware step, continuous headings, against
    the compiled plant (dcl_plant_rk4_figure_eight)."""
    plant = simulator.compiled("dcl_plant_rk4_figure_eight")
    reference = simulator.compiled("dcl_reference_figure_eight")
    runs = {}
    for precision in ("f32", "f64"):
        runs[precision] = run_firmware_loop(FirmwareController(precision, cache_dir=cache),
                                            paper_scenario(), plant, reference)
    return runs, plant, reference


def _build(tmp_path, source, name, extra=()):
    exe = tmp_path / name
    src = tmp_path / f"{name}.c"
    src.write_text(source)
    cmd = [*STRICT, *extra, str(src), str(FIRMWARE / "dcl_controller_f32.c"),
           str(FIRMWARE / "dcl_controller_f64.c"), "-lm", "-o", str(exe)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return subprocess.run([str(exe)], capture_output=True, text=True)


def test_both_headers_in_one_translation_unit(tmp_path):
    source = """
#include <math.h>
#include <stdio.h>
#include "dcl_controller_f32.h"
#include "dcl_controller_f64.h"
int main(void) {
  const float p32[16] = {3, 0.1f, 0.25f, 0.3f, 0.1f, 1, 2, 2, 2, 3, 5, 5, 4, 4, 10, 2000};
  const double p64[16] = {3, 0.1, 0.25, 0.3, 0.1, 1, 2, 2, 2, 3, 5, 5, 4, 4, 10, 2000};
  const float l32[2] = {INFINITY, INFINITY};
  const double l64[2] = {INFINITY, INFINITY};
  dcl_controller_f32_config c32; dcl_controller_f32_state s32;
  dcl_controller_f32_input i32 = {{0.1f, -0.2f, -1.5f}, {0.3f, 0.1f},
                                  {0, 0, 0.2f, 1.1f, 0.5f, 0, 0, 0, 0}, 0};
  dcl_controller_f32_output o32;
  dcl_controller_f64_config c64; dcl_controller_f64_state s64;
  dcl_controller_f64_input i64 = {{0.1, -0.2, -1.5}, {0.3, 0.1},
                                  {0, 0, 0.2, 1.1, 0.5, 0, 0, 0, 0}, 0};
  dcl_controller_f64_output o64;
  if (dcl_controller_f32_init(p32, l32, 1e-3f, 0u, &c32) || dcl_controller_f32_reset(&s32) ||
      dcl_controller_f64_init(p64, l64, 1e-3, 0u, &c64) || dcl_controller_f64_reset(&s64)) {
    return 1;
  }
  if (dcl_controller_f32_step(&c32, &s32, &i32, &o32) != DCL_CONTROLLER_F32_OK) return 2;
  if (dcl_controller_f64_step(&c64, &s64, &i64, &o64) != DCL_CONTROLLER_F64_OK) return 3;
  printf("%.9g %.9g %.17g %.17g\\n%s\\n%s\\n", (double)o32.tau[0], (double)o32.tau[1],
         o64.tau[0], o64.tau[1], dcl_controller_f32_version, dcl_controller_f64_version);
  return 0;
}
"""
    proc = _build(tmp_path, source, "both")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    tau32, tau64 = np.array(lines[0].split(), dtype=float).reshape(2, 2)
    assert np.allclose(tau32, tau64, rtol=1e-5, atol=1e-4)
    assert lines[1].startswith("dcl_sym 0.1.0 dcl_controller_f32 sha256:")
    assert lines[2].startswith("dcl_sym 0.1.0 dcl_controller_f64 sha256:")


def test_f32_files_have_no_double_and_no_libm_trig():
    src = firmware.firmware_sources()[0]
    for text in (src.source, src.header):
        text = re.sub(r"/\*.*?\*/", "", text, flags=re.DOTALL)  # code, not comments
        assert not re.search(r"\bdouble\b", text)
        assert not re.search(r"\b(sin|cos|tanh|sqrt|exp)f?\(", text)
    # every literal carries the float suffix
    code = re.sub(r'/\*.*?\*/|"[^"]*"', "", src.source, flags=re.DOTALL)
    literals = re.findall(r"(?<![\w.])(\d+\.\d*(?:e[-+]?\d+)?)(f?)", code)
    assert literals and all(suffix == "f" for _, suffix in literals)


def test_no_malloc_and_no_static_mutable_state():
    for src in firmware.firmware_sources():
        assert "malloc" not in src.source and "free(" not in src.source
        for line in src.source.splitlines():
            if line.startswith("static ") and not line.startswith("static const"):
                assert "(" in line, line  # a function, not a variable
        assert re.search(rf"#ifndef {src.name.upper()}_H\n#define {src.name.upper()}_H",
                         src.header)


def test_version_string_has_package_version_and_content_hash():
    import dcl_sym

    for src in firmware.firmware_sources():
        assert re.fullmatch(rf"dcl_sym {re.escape(dcl_sym.__version__)} {src.name} "
                            r"sha256:[0-9a-f]{16}", src.version)
    f32, f64 = firmware.firmware_sources()
    assert f32.version.split(":")[-1] != f64.version.split(":")[-1]


def test_parameter_only_subexpressions_are_hoisted_into_init():
    src = firmware.firmware_sources()[0]
    step = src.source.split("static void dcl_controller_f32_body", 1)[1]
    step = step.split("dcl_controller_f32_status dcl_controller_f32_init(", 1)[0]
    assert src.n_hoisted >= 10
    assert not re.search(r"\bp\[", step)  # the per-call code reads h[], never p[]
    init = src.source.split("dcl_controller_f32_status dcl_controller_f32_init(", 1)[1]
    init = init.split("\ndcl_controller_f32_status dcl_", 1)[0]
    assert init.count(" / ") >= 8  # the p-only divisions, once


def _columns(tmp_path, name, source):
    """The columns a C program printing a table (built with the strict flags) prints."""
    src, exe = tmp_path / f"{name}.c", tmp_path / name
    src.write_text(source)
    subprocess.run([*STRICT, "-Wno-unused-function", str(src), "-lm", "-o", str(exe)],
                   check=True, capture_output=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return np.loadtxt(out.splitlines()).T


def test_float_kernels_against_double(tmp_path):
    # the f32 kernels (static in the file) evaluated on a grid, compared with libm double
    source = f"""
#include <math.h>
#include <stdio.h>
#include "{FIRMWARE}/dcl_controller_f32.c"
int main(void) {{
  int i;
  for (i = -40000; i <= 40000; ++i) {{
    const float x = (float)i * 2.5e-4f;  /* [-10, 10] */
    float s, c;
    dcl_controller_f32_sin_cos(x, &s, &c);
    printf("%.9g %.9g %.9g %.9g\\n", (double)x, (double)s, (double)c,
           (double)dcl_controller_f32_tanh(x));
  }}
  return 0;
}}
"""
    x, s, c, t = _columns(tmp_path, "kernels", source)
    assert np.max(np.abs(s - np.sin(x))) < 2.5e-7
    assert np.max(np.abs(c - np.cos(x))) < 2.5e-7
    assert np.max(np.abs(t - np.tanh(x))) < 2.5e-7


def test_one_reduction_per_heading_and_the_tail_writes_only_what_its_state_changes():
    # the law takes the sine and cosine of two arguments: one sin_cos call each, no
    # separate sin or cos kernel; the tail (evaluated up to three times) writes tau and
    # s, which depend on the integrators, the step the other outputs once
    src = firmware.firmware_sources()[0].source
    body = src.split("static void dcl_controller_f32_body", 1)[1].split("\n}\n", 1)[0]
    assert body.count("dcl_controller_f32_sin_cos(") == 2
    assert not re.search(r"dcl_controller_f32_(sin|cos)\(", src)
    tail = src.split("static void dcl_controller_f32_tail", 1)[1].split("\n}\n", 1)[0]
    assert set(re.findall(r"law->(\w+)\[", tail)) == {"tau", "s"}
    step = src.split("dcl_controller_f32_status dcl_controller_f32_step(", 1)[1]
    assert set(re.findall(r"\n  law\.(\w+)\[\d+\] = b\[", step)) == {"q_e", "nu_c"}


def test_sin_and_cos_kernels_are_those_of_sin_cos(tmp_path):
    # a law taking only one of them gets the same values as from sin_cos, bit for bit
    name = "dcl_controller_f32"
    kernels = [firmware.emitter._render(f"kernel_{k}.c.in", name=name)
               for k in ("sin_cos", "sin", "cos")]
    includes = "#include <stdint.h>\n#include <stdio.h>\n#include <string.h>\n"
    source = includes + "\n".join(kernels) + f"""
int main(void) {{
  int i, differ = 0;
  for (i = -40000; i <= 40000; ++i) {{
    const float x = (float)i * 2.5e-4f;
    float s, c;
    {name}_sin_cos(x, &s, &c);
    differ += s != {name}_sin(x) || c != {name}_cos(x);
  }}
  printf("%d 0\\n", differ);
  return 0;
}}
"""
    differ, _ = _columns(tmp_path, "sin_cos", source)
    assert differ == 0


def test_double_tanh_kernel_against_libm(tmp_path):
    # the f64 file's own tanh (libm's would pull expm1 and errno): within 2 ulp of libm's
    # relatively, from 1e-300 to past 19 where it rounds to 1; NaN stays NaN
    source = f"""
#include <math.h>
#include <stdio.h>
#include "{FIRMWARE}/dcl_controller_f64.c"
int main(void) {{
  int i;
  for (i = -20000; i <= 20000; ++i) {{
    const double x = i * 1.1e-3;
    printf("%.17g %.17g\\n", x, dcl_controller_f64_tanh(x));
  }}
  printf("%.17g %.17g\\n", 1e-300, dcl_controller_f64_tanh(1e-300));
  printf("%.17g %.17g\\n", -1e300, dcl_controller_f64_tanh(-1e300));
  return isnan(dcl_controller_f64_tanh(NAN)) ? 0 : 1;
}}
"""
    x, t = _columns(tmp_path, "tanh", source)
    assert np.all(np.abs(t - np.tanh(x)) <= 2 * np.spacing(np.abs(np.tanh(x))))


def test_infinite_limit_is_bit_transparent(paper_runs, cache):
    # the f64 firmware step with tau_max = inf gives exactly the CasADi step on the
    # inputs the wrapper hands it (theta reduced, theta_r = theta + theta_e reduced by 4 pi)
    runs, _, reference = paper_runs
    run = runs["f64"]
    step = firmware.paper_layout().step
    p = param_vector()
    for k in np.linspace(1, len(run["t"]) - 1, 25).astype(int):
        ctl = FirmwareController("f64", cache_dir=cache)
        ctl.state.xc[:] = list(run["xc"][k - 1])
        ctl.state.theta_e = run["theta_e"][k - 1]
        signals = np.ravel(reference(np.array([run["t"][k]]))[0])
        Y = run["Y"][k]
        ref = np.concatenate([signals[0:2], Y[5:6], signals[2:8]])
        got = ctl.step(Y[0:3], Y[3:5], ref, 1e-3)
        theta = math.remainder(Y[2], 2 * math.pi)
        theta_e = got.theta_e - 4 * math.pi * round(got.theta_e / (4 * math.pi))
        q, r = Y[0:3].copy(), ref.copy()
        q[2], r[2] = theta, theta + theta_e
        expected = step(q, Y[3:5], r, run["xc"][k - 1], p, 1e-3)
        assert np.array_equal(got.tau, expected[0].full().ravel()) or np.allclose(
            got.tau, expected[0].full().ravel(), rtol=1e-13, atol=0)
        assert np.array_equal(ctl.xc, expected[1].full().ravel()) or np.allclose(
            ctl.xc, expected[1].full().ravel(), rtol=1e-13, atol=0)


def test_f64_firmware_tracks_like_the_simulated_sampled_controller(paper_runs, simulator):
    from dataclasses import replace

    runs, _, _ = paper_runs
    result = simulator.run(replace(paper_scenario(), controller_rate=1000.0, method="rk4",
                                   h=1e-3))
    t = runs["f64"]["t"]
    pairs = [(i, j) for j, tj in enumerate(result.t)
             for i in np.flatnonzero(np.isclose(t, tj, atol=1e-9, rtol=0))]
    assert len(pairs) > 100
    i, j = map(list, zip(*pairs, strict=True))
    assert np.allclose(runs["f64"]["Y"][i, 0:3], result.q[j], atol=1e-9)
    assert np.allclose(runs["f64"]["tau"][i], result.tau[j], atol=1e-7)


@pytest.mark.parametrize("precision,tol", [("f64", 1e-7), ("f32", 2e-3)])
def test_wrapped_headings_give_the_continuous_heading_run(paper_runs, cache, precision, tol):
    runs, plant, reference = paper_runs
    wrapped = run_firmware_loop(FirmwareController(precision, cache_dir=cache),
                                paper_scenario(), plant, reference, wrapped=True)
    continuous = runs[precision]
    assert (wrapped["status"] == 0).all()
    # the robot turns through several branches of theta, yet the same torques
    assert np.ptp(continuous["Y"][:, 2]) > 2 * math.pi or np.abs(continuous["Y"][:, 5]).max() > 3
    scale = np.abs(continuous["tau"]).max()
    assert np.max(np.abs(wrapped["tau"] - continuous["tau"])) < tol * scale
    assert np.max(np.abs(wrapped["Y"][:, 0:2] - continuous["Y"][:, 0:2])) < tol


def test_f32_step_tracks_like_f64(paper_runs):
    runs, _, _ = paper_runs
    assert np.max(np.abs(runs["f32"]["Y"][:, 0:2] - runs["f64"]["Y"][:, 0:2])) < 1e-4
    assert np.max(np.abs(runs["f32"]["tau"] - runs["f64"]["tau"])) < 0.05


@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_the_excess_over_the_limits_is_printed_from_its_one_definition(precision):
    (source,) = [s for s in firmware.firmware_sources() if s.precision == precision]
    body = scalar_function_body(excess_function(), source.ctype)
    assert "\n".join(body) in source.source and body[-1].startswith("  return ")
    x = ca.SX.sym("x", 2)
    with pytest.raises(ValueError, match="`f` must have one scalar output .* got 2 outputs"):
        scalar_function_body(ca.Function("f", [x], [x, x]), source.ctype)


def test_stalled_wheels_stay_bounded_and_recover(paper_runs, cache):
    # wheels held still on [3, 5) s with tau_max = 80 N m: bounded, and back within 0.01 of
    # the unstalled run within 5 s of the release
    runs, plant, reference = paper_runs
    stalled = run_firmware_loop(FirmwareController("f32", tau_max=80.0, cache_dir=cache),
                                paper_scenario(), plant, reference, stall=(3.0, 5.0))
    free = runs["f32"]
    assert (stalled["status"] == 0).all()
    assert np.abs(stalled["tau"]).max() <= 80.0
    assert stalled["held"][(stalled["t"] >= 3.0) & (stalled["t"] < 5.0)].mean() > 0.5
    assert np.all(np.abs(stalled["xc"]).max(axis=0) <= 1.5 * np.abs(free["xc"]).max(axis=0))
    assert np.abs(stalled["tau_demand"]).max() < 5 * 80.0
    gap = np.abs(stalled["Y"][:, 0:5] - free["Y"][:, 0:5]).max(axis=1)
    after = stalled["t"] >= 10.0
    assert gap[after].max() < 1e-2


def test_unlimited_stall_winds_up_to_the_state_bound_and_stops(paper_runs, cache):
    # what the limit prevents: the same stall without a limit winds the estimate up until
    # it would pass its bound xc_max; from there a step is STATE_OUT_OF_RANGE with zero
    # torque and the state held (theta_e too: later samples that turned further than
    # jump_max from it are IMPLAUSIBLE_INPUT), never beyond the bound
    _, plant, reference = paper_runs
    ctl = FirmwareController("f32", cache_dir=cache)
    stalled = run_firmware_loop(ctl, paper_scenario(), plant, reference, stall=(3.0, 5.0))
    bound = np.array(ctl.config.xc_max[:])
    status = stalled["status"]
    refused = status != Status.OK
    assert status[refused][0] == Status.STATE_OUT_OF_RANGE
    assert set(status[refused]) == {Status.STATE_OUT_OF_RANGE, Status.IMPLAUSIBLE_INPUT}
    assert np.abs(stalled["xc"][:, 2:]).max() > 0.5 * bound[2]
    assert (np.abs(stalled["xc"]) <= bound).all()
    assert not stalled["tau"][refused].any()


def test_limit_below_the_peak_torque_still_tracks(paper_runs, cache):
    runs, plant, reference = paper_runs
    free = runs["f32"]
    assert np.abs(free["tau"]).max() > 120.0  # the paper's peak, about 128 N m
    limited = run_firmware_loop(FirmwareController("f32", tau_max=80.0, cache_dir=cache),
                                paper_scenario(), plant, reference)
    # the limit is reached and never passed: the anti-windup integrates up to it (held),
    # so the law's demand lands at the limit rather than beyond it
    assert limited["held"].any() and np.abs(limited["tau"]).max() == pytest.approx(80.0)
    assert np.abs(limited["tau"]).max() <= 80.0
    last = limited["t"] >= limited["t"][-1] - 2.0
    assert np.abs(limited["Y"][last, 0:3] - free["Y"][last, 0:3]).max() < 1e-5


# --- guards, from Python -----------------------------------------------------------------

BAD_INPUTS = [
    ("q", 0, math.nan, Status.NON_FINITE_INPUT),
    ("q", 2, math.inf, Status.NON_FINITE_INPUT),
    ("nu", 1, -math.inf, Status.NON_FINITE_INPUT),
    ("ref", 5, math.nan, Status.NON_FINITE_INPUT),
    ("dt", None, math.nan, Status.NON_FINITE_INPUT),
    ("dt", None, -1e-3, Status.DT_OUT_OF_RANGE),
    ("dt", None, 1e3, Status.DT_OUT_OF_RANGE),
    ("q", 2, 2e5, Status.HEADING_OUT_OF_RANGE),
    ("ref", 2, -2e5, Status.HEADING_OUT_OF_RANGE),
]


@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_bad_inputs_give_status_zero_torque_and_unchanged_state(precision, cache):
    ctl = FirmwareController(precision, cache_dir=cache)
    assert ctl.step(Q, NU, REF, 0.0).status == Status.OK
    for field, index, value, status in BAD_INPUTS:
        before = (ctl.xc.copy(), ctl.state.theta_e)
        args = {"q": list(Q), "nu": list(NU), "ref": list(REF), "dt": 1e-3}
        if index is None:
            args[field] = value
        else:
            args[field][index] = value
        res = ctl.step(**args)
        assert res.status == status, (field, index, value)
        assert np.array_equal(res.tau, [0, 0]) and not res.saturated
        assert np.array_equal(ctl.xc, before[0]) and ctl.state.theta_e == before[1]
    assert ctl.step(Q, NU, REF, 1e-3).status == Status.OK


@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_null_pointers_and_unset_config(precision, cache):
    ctl = FirmwareController(precision, cache_dir=cache)
    step = getattr(ctl.lib, f"{ctl.source.name}_step")
    cfg, st = ctypes.byref(ctl.config), ctypes.byref(ctl.state)
    inp, out = ctl.structs["input"](), ctl.structs["output"]()
    out.tau[0] = 5.0
    assert step(None, st, ctypes.byref(inp), ctypes.byref(out)) == Status.NULL_POINTER
    assert out.tau[0] == 0.0
    assert step(cfg, st, None, ctypes.byref(out)) == Status.NULL_POINTER
    assert step(cfg, st, ctypes.byref(inp), None) == Status.NULL_POINTER
    unset = ctl.structs["config"]()
    assert step(ctypes.byref(unset), st, ctypes.byref(inp), ctypes.byref(out)) == \
        Status.INVALID_PARAMETER


@pytest.mark.parametrize("change", [
    {"index": 0, "value": 0.0}, {"index": 15, "value": -1.0}, {"index": 4, "value": math.nan},
    {"limit": 0.0}, {"limit": -5.0}, {"limit": math.nan}, {"dt_max": 0.0},
    {"dt_max": math.inf}, {"dt_max": 4e-3}, {"dt_max": 1e-3, "lag": 1}, {"lag": 3},
])
def test_c_init_rejects_invalid_parameters(change, cache):
    ctl = FirmwareController("f32", cache_dir=cache)
    p = list(param_vector())
    if "index" in change:
        p[change["index"]] = change["value"]
    limit = change.get("limit", math.inf)
    # the paper's accepted sample period: 2.4 ms without lag, 0.13 ms with one sample (the
    # margins' 3.6 ms and 0.196 ms over the safety factor 1.5)
    assert ctl.init(p, [limit, math.inf], change.get("dt_max", 1e-4), change.get("lag", 0)) \
        == Status.INVALID_PARAMETER
    assert ctl.config.tag == 0
    assert ctl.step(Q, NU, REF, 0.0).status == Status.INVALID_PARAMETER


def test_d_may_be_zero_or_negative(cache):
    # valid (not INVALID_PARAMETER), and refused only because the stable periods of this
    # source were computed for d = 0.1 m
    ctl = FirmwareController("f64", cache_dir=cache)
    p = list(param_vector())
    for d in (0.0, -0.1):
        p[4] = d
        assert ctl.init(p, [math.inf, math.inf], 1e-3) == Status.UNVERIFIED_GAINS


@pytest.mark.parametrize("kwargs,message", [
    ({"tau_max": 0}, r"`tau_max` must be > 0 \(per wheel; inf for no limit\), got 0.0"),
    ({"tau_max": [10.0, -1.0]}, r"`tau_max` must be > 0 .*got \[10.0, -1.0\]"),
    ({"tau_max": math.nan}, r"`tau_max` must be > 0 .*got nan"),
    ({"dt_max": 0.0}, r"`dt_max` must be > 0 and at most the stable sample period "
                      r"0.00239858 s of paper with a lag of 0 samples, got 0.0"),
    ({"dt_max": 1e-3, "lag": 1}, r"stable sample period 0.000130585 s of paper with a lag "
                                 r"of 1 samples, got 0.001"),
    ({"lag": 3}, r"`lag` must be an integer in \[0, 2\] samples, got 3"),
    ({"precision": "f16"}, r"`precision` must be one of \('f32', 'f64'\), got 'f16'"),
    ({"controller": "nope"}, r"unknown controller 'nope'; known: paper, "),
])
def test_python_api_rejects_bad_configuration(kwargs, message, cache):
    with pytest.raises(ParameterError, match=message):  # a DclError, and a ValueError
        FirmwareController(cache_dir=cache, **kwargs)


def test_layout_rejects_a_wrong_step():
    layout = firmware.paper_layout()
    from dataclasses import replace

    with pytest.raises(ValueError, match=r"`integrators` must be entries of `state_names`"):
        replace(layout, integrators=("nope",))
    with pytest.raises(ValueError, match=r"`heading_period_turns` must be an integer >= 1"):
        replace(layout, heading_period_turns=0)
    q = ca.SX.sym("q", 3)
    wrong = ca.Function("f", [q], [q], ["q"], ["tau"])
    with pytest.raises(ValueError, match=r"`step` must take the inputs"):
        replace(layout, step=wrong)


# --- every controller's firmware ------------------------------------------------------------

CONTROLLERS_BY_PREFIX = {f"{c.firmware_name}_{p}": c for c in CONTROLLERS.values()
                         for p in firmware.PRECISIONS}
HOST_STRICT = [*STRICT[:-1], "-c"]  # the strict flags, on a file of its own


def _write_pair(folder, src):
    (folder / f"{src.name}.h").write_text(src.header)
    path = folder / f"{src.name}.c"
    path.write_text(src.source)
    return path


def _sources(name):
    return firmware.firmware_sources(firmware.controller_layout(CONTROLLERS[name]))


def test_generated_firmware_folder_has_every_controllers_pair():
    for controller in CONTROLLERS.values():
        for src in _sources(controller.name):
            assert (FIRMWARE / f"{src.name}.c").read_text() == src.source, src.name
            assert (FIRMWARE / f"{src.name}.h").read_text() == src.header, src.name


def test_a_new_controller_adds_its_pair_and_changes_no_existing_file(tmp_path, monkeypatch):
    # the guide's example of a new controller, registered: the firmware folder gains its
    # pair, and every file of generated/firmware/ (README included) is written unchanged
    new = _guide_example()["PROPORTIONAL"]
    monkeypatch.setitem(CONTROLLERS, new.name, new)
    record_stable_periods(monkeypatch, new, tmp_path.parent)
    firmware.write_firmware(tmp_path)
    existing = {path.name for path in FIRMWARE.iterdir()}
    added = {path.name for path in tmp_path.iterdir()} - existing
    assert added == {f"{new.firmware_name}_{p}.{ext}" for p in firmware.PRECISIONS
                     for ext in ("c", "h")}
    for name in sorted(existing - {"README.md"}):
        assert (tmp_path / name).read_bytes() == (FIRMWARE / name).read_bytes(), name
    # the README gains one line: the new controller's row of the stable dt range
    readme = (tmp_path / "README.md").read_text().splitlines()
    shipped = (FIRMWARE / "README.md").read_text().splitlines()
    row = [line for line in readme if line.startswith(f"| `{new.firmware_name}` |")]
    assert len(row) == 1 and [line for line in readme if line != row[0]] == shipped
    header = (tmp_path / f"{new.firmware_name}_f32.h").read_text()
    assert f" * Controller: {new.description}.\n * Source: {new.source}.\n" in header


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controllers_firmware_compiles_strictly(tmp_path, name):
    for src in _sources(name):
        path = _write_pair(tmp_path, src)
        proc = subprocess.run([*HOST_STRICT, f"-I{tmp_path}", str(path), "-o",
                               str(tmp_path / f"{src.name}.o")], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        if not CONTROLLERS[name].state:  # a static law: no state array, nothing to hold
            assert not re.search(r"\bxc\b", src.header) and "xc_adv" not in src.source
            assert not re.search(r"\b(xc|xu)\b", src.source)
            assert "_excess" not in src.source and "_fraction" not in src.source


@pytest.mark.parametrize("name", ["kanayama_pi", "paper"])
def test_a_state_without_integrators_compiles_strictly_without_anti_windup(tmp_path, name):
    from dataclasses import replace

    layout = replace(firmware.controller_layout(CONTROLLERS[name]), integrators=())
    for precision in firmware.PRECISIONS:
        src = firmware.emit_step(layout, precision)
        path = _write_pair(tmp_path, src)
        proc = subprocess.run([*HOST_STRICT, f"-I{tmp_path}", str(path), "-o",
                               str(tmp_path / f"{src.name}.o")], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        assert "state->xc[i] = xc_adv[i]" in src.source and "_excess" not in src.source
        assert "out->held = 0u;" in src.source


def test_all_controllers_headers_in_one_translation_unit(tmp_path):
    # every header in one file, every source linked into one program: no name clashes
    sources = [src for name in CONTROLLERS for src in _sources(name)]
    paths = [_write_pair(tmp_path, src) for src in sources]
    calls = []
    for src in sources:
        T, suffix = src.ctype, "f" if src.ctype == "float" else ""
        p = CONTROLLERS_BY_PREFIX[src.name].param_vector()
        p_text, q_text, nu_text, ref_text = (
            "{" + ", ".join(f"{float(v)!r}{suffix}" for v in values) + "}"
            for values in (p, Q, NU, REF))
        calls.append(f"""  {{
    const {T} p[{len(p)}] = {p_text};
    const {T} lim[2] = {{INFINITY, INFINITY}};
    {src.name}_config cfg; {src.name}_state st; {src.name}_output out;
    {src.name}_input in = {{{q_text}, {nu_text}, {ref_text}, 0}};
    if ({src.name}_init(p, lim, 1e-3{suffix}, 0u, &cfg) || {src.name}_reset(&st) ||
        {src.name}_step(&cfg, &st, &in, &out) != {src.name.upper()}_OK) return 1;
    printf("%s %.9g %.9g\\n", {src.name}_version, (double)out.tau[0], (double)out.tau[1]);
  }}""")
    main = tmp_path / "all.c"
    main.write_text("#include <math.h>\n#include <stdio.h>\n"
                    + "".join(f'#include "{src.name}.h"\n' for src in sources)
                    + "int main(void) {\n" + "\n".join(calls) + "\n  return 0;\n}\n")
    exe = tmp_path / "all"
    build = subprocess.run([*STRICT[:-1], f"-I{tmp_path}", str(main), *map(str, paths), "-lm",
                            "-o", str(exe)], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    proc = subprocess.run([str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert [line.split()[2] for line in lines] == [src.name for src in sources]
    tau = np.array([line.split()[4:6] for line in lines], dtype=float)
    assert np.isfinite(tau).all()
    assert np.allclose(tau[0::2], tau[1::2], rtol=1e-4, atol=1e-3)  # f32 beside f64



def _random_inputs(rng, controller):
    """Valid inputs: theta on (-pi, pi), theta_r - theta within (-pi, pi) (the first call
    seeds theta_e with it), the state within +-1 and its plausibility limits, dt anywhere
    in its range."""
    q = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, 3)])
    nu = np.array([rng.uniform(-1, 1.5), rng.uniform(-2, 2)])
    ref = np.concatenate([rng.uniform(-2, 2, 2), [q[2] + rng.uniform(-3, 3)],
                          [rng.uniform(0.2, 1.5)], rng.uniform(-1, 1, 5)])
    layout = firmware.controller_layout(controller)
    limit = np.minimum(1.0, np.array(layout.plausible.xc_max, dtype=float))
    xc = rng.uniform(-limit, limit, len(controller.state))
    return q, nu, ref, xc, rng.uniform(0, layout.dt_stable[0])


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controllers_f64_firmware_is_its_casadi_step(name, cache):
    # infinite limits: the firmware step gives the torque (and the advanced state) of the
    # CasADi step on the inputs the wrapper hands it (theta reduced, theta_r = theta +
    # theta_e reduced by the law's period)
    controller = CONTROLLERS[name]
    step = controller_step_function(controller)
    period = controller.heading_period
    p = controller.param_vector()
    rng = np.random.default_rng(7)
    samples = [_random_inputs(rng, controller) for _ in range(6)]
    q0, nu0, ref0, xc0, dt0 = samples[0]
    ref0 = ref0.copy()
    ref0[2] = q0[2]  # theta_e = 0 exactly: the series branches of the laws
    samples.append((q0, nu0, ref0, xc0, dt0))
    for q, nu, ref, xc, dt in samples:
        ctl = FirmwareController("f64", controller=name, cache_dir=cache)
        if controller.state:
            ctl.state.xc[:] = list(xc)
        got = ctl.step(q, nu, ref, dt)
        assert got.status == Status.OK
        theta_e = got.theta_e - period * round(got.theta_e / period)
        r = ref.copy()
        r[2] = q[2] + theta_e
        expected = step(q, nu, r, xc, p, dt)
        tau, xc_new = expected[0].full().ravel(), expected[1].full().ravel()
        assert np.array_equal(got.tau, tau) or np.allclose(got.tau, tau, rtol=1e-12, atol=0), \
            (got.tau, tau)
        assert np.array_equal(ctl.xc, xc_new) or np.allclose(ctl.xc, xc_new, rtol=1e-12,
                                                             atol=0)
        assert np.array_equal(got.tau_demand, got.tau) and not got.saturated and not got.held


@pytest.mark.parametrize("precision", ["f32", "f64"])
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controllers_bad_input_gives_status_zero_torque_unchanged_state(
        name, precision, cache):
    ctl = FirmwareController(precision, controller=name, cache_dir=cache)
    assert ctl.step(Q, NU, REF, 0.0).status == Status.OK
    assert ctl.step(Q, NU, REF, 1e-3).status == Status.OK
    before = (ctl.xc.copy(), ctl.state.theta_e)
    assert len(before[0]) == len(CONTROLLERS[name].state)
    res = ctl.step([math.nan, *Q[1:]], NU, REF, 1e-3)
    assert res.status == Status.NON_FINITE_INPUT
    assert np.array_equal(res.tau, [0, 0]) and np.array_equal(res.tau_demand, [0, 0])
    assert np.array_equal(ctl.xc, before[0]) and ctl.state.theta_e == before[1]
    # reset keeps resetting the heading tracking, with or without a controller state
    ctl.state.theta_e = 1.0
    assert ctl.reset() == Status.OK and ctl.state.theta_e == 0.0
    assert not ctl.xc.any()


@pytest.mark.parametrize("name", [n for n, c in CONTROLLERS.items() if not c.integrators])
def test_a_law_without_integrators_is_just_saturated(name, cache):
    free = FirmwareController("f64", controller=name, cache_dir=cache).step(Q, NU, REF, 0.0)
    limit = 0.5 * np.abs(free.tau).max()
    ctl = FirmwareController("f64", controller=name, tau_max=limit, cache_dir=cache)
    got = ctl.step(Q, NU, REF, 0.0)
    assert got.status == Status.OK and got.saturated and not got.held
    assert np.array_equal(got.tau_demand, free.tau)
    assert np.array_equal(got.tau, np.clip(free.tau, -limit, limit))
