"""The firmware step's second line of guards: plausibility limits, a sealed config, a
tagged state, guards that survive the compiler (no -ffast-math, clean under ASan and
UBSan on an adversarial table), dt_max tied to the margins, and init's validation the
same as the Python API's."""

import ctypes
import json
import math
import subprocess
from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.codegen import firmware
from dcl_sym.codegen.firmware import Status, plausibility_limits
from dcl_sym.codegen.firmware.layout import STABLE_PERIODS_PATH
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.closed_loop import (
    controller_step_function,
    plant_rk4_step,
    reference_function,
    reference_input,
)
from dcl_sym.core.params import RobotParams
from dcl_sym.core.reference import REFERENCES
from dcl_sym.errors import CodegenError, ParameterError
from dcl_sym.runtime import firmware as firmware_binding
from dcl_sym.runtime.firmware import FirmwareController
from dcl_sym.sim.firmware_loop import first_output
from dcl_sym.sim.limits import scenario_params
from dcl_sym.sim.scenario_toml import paper_scenario
from dcl_sym.sim.simulator import initial_state
from dcl_sym.sim.timeline import disturbance
from dcl_sym.verify import margins
from dcl_sym.verify.margins import MarginOptions, is_stable, lowest_stable_rate
from tests.conftest import ROOT
from tests.controllers.test_registry import _guide_example

FIRMWARE = ROOT / "generated" / "firmware"
Q, NU = [0.1, -0.2, -1.5], [0.3, 0.1]
REF = [0.0, 0.0, 0.2, 1.1, 0.5, 0.0, 0.0, 0.0, 0.0]
H = 1e-3


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("firmware_cache")


def _running(precision, cache, **kwargs):
    ctl = FirmwareController(precision, cache_dir=cache, **kwargs)
    assert ctl.step(Q, NU, REF, 0.0).status == Status.OK
    assert ctl.step(Q, NU, REF, H).status == Status.OK
    return ctl


def _state(ctl):
    return bytes(ctl.state)


# --- 1. plausibility -------------------------------------------------------------------------

#: (field, index, value): finite samples the issue found accepted and integrated
IMPLAUSIBLE = [("nu", 0, 1e4), ("nu", 0, 1e30), ("nu", 1, -1e30), ("q", 0, 1e30),
               ("q", 1, -1e3), ("ref", 8, 1e30), ("ref", 3, 1e4), ("ref", 0, 1e30),
               ("ref", 5, -1e6)]


@pytest.mark.parametrize("precision", ["f32", "f64"])
@pytest.mark.parametrize("field,index,value", IMPLAUSIBLE)
def test_an_implausible_sample_costs_no_more_than_a_dropped_sample(precision, field, index,
                                                                   value, cache):
    glitched, dropped = _running(precision, cache), _running(precision, cache)
    args = {"q": list(Q), "nu": list(NU), "ref": list(REF)}
    args[field][index] = value
    before = _state(glitched)
    res = glitched.step(**args, dt=H)
    assert res.status == Status.IMPLAUSIBLE_INPUT
    assert not res.tau.any() and not res.tau_demand.any()
    assert _state(glitched) == before
    # the next call (dt: the time since the refused one, the timing contract) gives what it
    # gives when the glitch is dropped: the state held over the refused period
    a, b = glitched.step(Q, NU, REF, H), dropped.step(Q, NU, REF, H)
    assert a.status == b.status == Status.OK
    assert np.array_equal(a.tau, b.tau) and _state(glitched) == _state(dropped)


@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_a_heading_jump_between_samples_is_implausible(precision, cache):
    ctl = _running(precision, cache)
    jump = ctl.config.jump_max
    ref = list(REF)
    ref[2] += 1.5 * jump
    before = _state(ctl)
    assert ctl.step(Q, NU, ref, H).status == Status.IMPLAUSIBLE_INPUT
    assert _state(ctl) == before
    ref[2] = REF[2] + 0.5 * jump
    assert ctl.step(Q, NU, ref, H).status == Status.OK
    # the first step after a reset seeds theta_e: any principal value is accepted
    ctl.reset()
    ref[2] = REF[2] + 3.0
    assert ctl.step(Q, NU, ref, 0.0).status == Status.OK


@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_a_state_beyond_its_bound_is_a_status_not_a_torque(precision, cache):
    ctl = _running(precision, cache)
    bound = list(ctl.config.xc_max)
    ctl.state.xc[2] = 1.01 * bound[2]
    before = _state(ctl)
    res = ctl.step(Q, NU, REF, H)
    assert res.status == Status.STATE_OUT_OF_RANGE and not res.tau.any()
    assert _state(ctl) == before
    ctl.state.xc[2] = 0.0
    ctl.state.theta_e = 1e30  # a stored heading error beyond the heading range
    assert ctl.step(Q, NU, REF, H).status == Status.STATE_OUT_OF_RANGE


@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_an_advanced_state_beyond_its_bound_is_refused(precision, cache):
    probe, ctl = _running(precision, cache), _running(precision, cache)
    q, nu = [Q[0] + 1.0, *Q[1:]], [5.0, -8.0]
    start = probe.xc[2]
    assert probe.step(q, nu, REF, H).status == Status.OK
    delta = probe.xc[2] - start  # what this sample adds to the estimate
    assert abs(delta) > 0
    bound = ctl.config.xc_max[2]
    ctl.state.xc[2] = math.copysign(bound, delta) - 0.5 * delta  # within, then past it
    before = _state(ctl)
    res = ctl.step(q, nu, REF, H)
    assert res.status == Status.STATE_OUT_OF_RANGE and not res.tau.any()
    assert _state(ctl) == before


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_init_sets_the_derived_defaults(name, cache):
    ctl = FirmwareController("f64", controller=name, cache_dir=cache)
    layout = ctl.layout
    expected = plausibility_limits(CONTROLLERS[name], dt_max=layout.dt_stable[0])
    assert layout.plausible == expected
    assert list(ctl.config.q_max) == list(expected.q_max)
    assert list(ctl.config.nu_max) == list(expected.nu_max)
    assert list(ctl.config.ref_max) == list(expected.ref_max)
    assert ctl.config.jump_max == expected.jump_max
    if CONTROLLERS[name].state:
        assert list(ctl.config.xc_max) == list(expected.xc_max)


def test_the_defaults_follow_the_robot_and_the_scenario():
    paper = CONTROLLERS["paper"]
    base = plausibility_limits(paper, dt_max=1e-3)
    m = firmware.plausibility.MARGIN
    assert base.nu_max == (m * math.sqrt(1.25), m * math.sqrt(1.25) / RobotParams().R)
    assert base.q_max[:2] == (m, m)  # the figure-eight spans +-1 m
    narrow = plausibility_limits(paper, RobotParams(R=0.5), dt_max=1e-3)
    # at least turning on the spot at V, at least M times the reference's turn rate
    peak = firmware.plausibility.reference_peaks("figure_eight")["omega_r"]
    assert narrow.nu_max[1] == max(base.nu_max[1] / 2, m * peak) == m * peak
    far = plausibility_limits(paper, dt_max=1e-3, initial=(30.0, 0.0, 20.0, 0.0))
    assert far.q_max[0] == m * 30.0 and far.nu_max[0] == m * 20.0
    assert plausibility_limits(paper, dt_max=0.05).jump_max == math.pi / 2
    with pytest.raises(ParameterError, match=r"`reference` must be one of .*got 'nope'"):
        plausibility_limits(paper, reference="nope")


@pytest.mark.parametrize("change,message", [
    ({"nu_max": (0.0, 1.0)}, r"`nu_max\[0\]` must be > 0 and finite, got 0.0"),
    ({"xc_max": (1.0, math.inf, 1.0, 1.0)}, r"`xc_max\[1\]` must be > 0 and finite, got inf"),
    ({"jump_max": math.pi}, r"`jump_max` must be in \(0, pi\) rad, got 3.14"),
])
def test_python_refuses_bad_plausibility_limits(change, message):
    base = plausibility_limits(CONTROLLERS["paper"], dt_max=1e-3)
    with pytest.raises(ParameterError, match=message):
        replace(base, **change)


@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_setters_revalidate_and_reseal(precision, cache):
    ctl = _running(precision, cache)
    base = ctl.layout.plausible
    sealed = bytes(ctl.config)
    # each bad value is refused and leaves the config as it was (still sealed)
    bad = [{"q_max": (0.0, 1.0, 1.0)}, {"q_max": (1.0, 1.0, 2e5)},
           {"nu_max": (math.nan, 1.0)}, {"ref_max": (1.0,) * 8 + (math.inf,)},
           {"jump_max": 4.0}, {"jump_max": -1.0}, {"xc_max": (1.0, 1.0, 0.0, 1.0)}]
    for change in bad:
        limits = object.__new__(type(base))
        for key, value in {**base.__dict__, **change}.items():
            object.__setattr__(limits, key, value)  # past the Python checks, to the C's
        assert ctl.set_plausibility(limits) == Status.INVALID_PARAMETER, change
        assert bytes(ctl.config) == sealed
    assert ctl.set_tau_max([0.0, 1.0]) == Status.INVALID_PARAMETER
    assert ctl.set_tau_max([math.nan, 1.0]) == Status.INVALID_PARAMETER
    assert ctl.set_dt_max(1e-2, 0) == Status.INVALID_PARAMETER  # beyond the stable period
    assert ctl.set_dt_max(1e-3, 1) == Status.INVALID_PARAMETER
    assert bytes(ctl.config) == sealed
    assert ctl.step(Q, NU, REF, H).status == Status.OK
    # good values are taken and sealed
    assert ctl.set_plausibility(replace(base, nu_max=(0.1, 1.0))) == Status.OK
    assert ctl.step(Q, NU, REF, H).status == Status.IMPLAUSIBLE_INPUT  # v = 0.3 > 0.1
    assert ctl.set_tau_max([5.0, 5.0]) == Status.OK and ctl.set_dt_max(9e-5, 1) == Status.OK
    assert ctl.step(Q, [0.05, 0.1], REF, 9e-5).status == Status.OK
    assert ctl.step(Q, [0.05, 0.1], REF, 1e-3).status == Status.DT_OUT_OF_RANGE


# --- 2. integrity ----------------------------------------------------------------------------

@pytest.mark.parametrize("precision", ["f32", "f64"])
@pytest.mark.parametrize("field,value", [("tau_max", -5.0), ("tau_max", math.nan),
                                         ("h", 1.0), ("dt_max", 1.0), ("nu_max", 1e30),
                                         ("jump_max", 3.0), ("xc_max", 1e30)])
def test_a_config_written_after_init_is_corrupted(precision, field, value, cache):
    ctl = _running(precision, cache)
    member = getattr(ctl.config, field)
    if isinstance(member, float):
        setattr(ctl.config, field, value)
    else:
        member[0] = member[0] + value if field == "h" else value
    before = _state(ctl)
    res = ctl.step(Q, NU, REF, H)
    assert res.status == Status.CONFIG_CORRUPTED and not res.tau.any()
    assert _state(ctl) == before
    # a setter does not launder a corrupted config
    assert ctl.set_tau_max([1.0, 1.0]) == Status.CONFIG_CORRUPTED


@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_an_unreset_or_garbage_state_is_refused(precision, cache):
    ctl = FirmwareController(precision, cache_dir=cache)
    fresh = ctl.structs["state"]()  # never reset: zeros
    step = getattr(ctl.lib, f"{ctl.source.name}_step")
    out = ctl.structs["output"]()
    inp = ctl.structs["input"]()
    inp.q[:], inp.nu[:], inp.ref[:] = Q, NU, REF
    args = (ctypes.byref(ctl.config), ctypes.byref(fresh), ctypes.byref(inp), ctypes.byref(out))
    assert step(*args) == Status.STATE_NOT_RESET
    rng = np.random.default_rng(3)
    for _ in range(20):  # garbage bytes
        ctypes.memmove(ctypes.byref(fresh), rng.bytes(ctypes.sizeof(fresh)),
                       ctypes.sizeof(fresh))
        assert step(*args) == Status.STATE_NOT_RESET
        assert out.tau[0] == 0.0 and out.tau[1] == 0.0
    assert ctl.reset() == Status.OK and ctl.step(Q, NU, REF, 0.0).status == Status.OK


# --- 3. guards that survive the compiler -----------------------------------------------------

@pytest.mark.parametrize("flag", ["-ffast-math", "-ffinite-math-only"])
def test_a_finite_math_build_is_refused(tmp_path, flag):
    proc = subprocess.run(["gcc", "-std=c99", "-O2", flag, "-c",
                           str(FIRMWARE / "dcl_controller_f32.c"), "-o",
                           str(tmp_path / "x.o")], capture_output=True, text=True)
    assert proc.returncode != 0
    assert "must not be built with -ffast-math or -ffinite-math-only" in proc.stderr


@pytest.mark.parametrize("name", ["dcl_controller_f32", "dcl_controller_f64"])
def test_a_reassociating_build_is_refused(tmp_path, name):
    # the reductions round by adding and subtracting 1.5 2^(mantissa bits), which
    # reassociation would fold away
    proc = subprocess.run(["gcc", "-std=c99", "-O2", "-fassociative-math", "-fno-signed-zeros",
                           "-fno-trapping-math", "-c", str(FIRMWARE / f"{name}.c"), "-o",
                           str(tmp_path / "x.o")], capture_output=True, text=True)
    assert proc.returncode != 0
    assert "must not be built with -fassociative-math" in proc.stderr


_HARNESS = r"""
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "@P@.h"
#define PRE(x) @P@_##x
typedef @T@ real;
static PRE(config) cfg;
static PRE(state) base;
static const PRE(input) good = {{0.1, -0.2, -1.5}, {0.3, 0.1}, {0, 0, 0.2, 1.1, 0.5, 0, 0,
                                0, 0}, 0.001};
static void report(int id, const PRE(config) *c, PRE(state) *st) {
  PRE(input) in = good;
  PRE(output) out;
  PRE(state) before = *st;
  int status = PRE(step)(c, st, &in, &out);
  printf("%d %d %d %d\n", id, status, out.tau[0] != 0 || out.tau[1] != 0,
         memcmp(&before, st, sizeof before) != 0);
}
static void report_input(int id, const PRE(input) *in) {
  PRE(output) out;
  PRE(state) st = base;
  int status = PRE(step)(&cfg, &st, in, &out);
  printf("%d %d %d %d\n", id, status, out.tau[0] != 0 || out.tau[1] != 0,
         memcmp(&base, &st, sizeof st) != 0);
}
int main(void) {
  const real p[] = @PARAMS@;
  const real limits[2] = {INFINITY, INFINITY};
  PRE(input) in;
  PRE(state) st;
  PRE(config) c;
  PRE(output) out;
  if (PRE(init)(p, limits, 0.001, 0u, &cfg) || PRE(reset)(&base)) return 1;
  in = good; in.dt = 0;
  if (PRE(step)(&cfg, &base, &in, &out)) return 2;
@CASES@
  return 0;
}
"""

#: Adversarial values of an input entry (the float-range ones also in f64).
_VALUES = {"NAN": math.nan, "INFINITY": math.inf, "-INFINITY": -math.inf, "1e30": 1e30,
           "-1e30": -1e30, "FLT_MAX": 3.4e38, "-FLT_MAX": -3.4e38, "1e4": 1e4, "-0.0": -0.0,
           "1e-40": 1e-40}


def _adversarial_cases(layout):
    """(C statements, what to expect) per case: "OK", "not OK" (zero torque, the state
    unchanged), a status name, or "any" for a large value within its limit (OK, or a
    refusal: a heading on another branch is refused when the change of theta_r - theta
    it implies passes jump_max, a large reference rate when the state it advances passes
    its bound)."""
    cases = []
    limits = layout.plausible
    fields = [("q", limits.q_max), ("nu", limits.nu_max), ("ref", limits.ref_max),
              ("dt", None)]
    for field, bounds in fields:
        for i in range(len(bounds) if bounds else 1):
            target = f"in.{field}" + (f"[{i}]" if bounds else "")
            for text, value in _VALUES.items():
                if bounds is None:
                    within = 0 <= value <= 1e-3
                else:
                    within = abs(value) <= bounds[i]
                cases.append((f"in = good; {target} = (real){text}; report_input(@ID@, &in);",
                              "not OK" if not within else "any" if abs(value) > 1 else "OK"))
    n_x = len(layout.state_names)
    for i in range(n_x):
        for value in ("NAN", "INFINITY", "1e30", "-1e30", "FLT_MAX"):
            cases.append((f"st = base; st.xc[{i}] = (real){value}; report(@ID@, &cfg, &st);",
                          "not OK"))
    for value in ("NAN", "1e30", "-FLT_MAX", "2e5"):
        cases.append((f"st = base; st.theta_e = (real){value}; report(@ID@, &cfg, &st);",
                      "not OK"))
    cases.append(("st = base; st.tag = 0u; report(@ID@, &cfg, &st);", "STATE_NOT_RESET"))
    cases.append(("c = cfg; c.tau_max[0] = (real)-5; st = base; report(@ID@, &c, &st);",
                  "CONFIG_CORRUPTED"))
    cases.append(("c = cfg; c.tau_max[1] = (real)NAN; st = base; report(@ID@, &c, &st);",
                  "CONFIG_CORRUPTED"))
    cases.append(("c = cfg; c.h[0] = c.h[0] + (real)1; st = base; report(@ID@, &c, &st);",
                  "CONFIG_CORRUPTED"))
    cases.append(("c = cfg; c.check ^= 1u; st = base; report(@ID@, &c, &st);",
                  "CONFIG_CORRUPTED"))
    cases.append(("c = cfg; c.tag = 0u; st = base; report(@ID@, &c, &st);",
                  "INVALID_PARAMETER"))
    cases.append(("c = cfg; {unsigned char *b = (unsigned char *)&c; b[5] ^= 0x10u;} "
                  "st = base; report(@ID@, &c, &st);", "CONFIG_CORRUPTED"))
    cases.append(("st = base; report(@ID@, &cfg, &st);", "OK"))
    return cases


@pytest.mark.parametrize("precision", ["f32", "f64"])
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_adversarial_table_under_address_and_undefined_sanitizers(tmp_path, name, precision):
    layout = firmware.controller_layout(CONTROLLERS[name])
    src = firmware.emit_step(layout, precision)
    (tmp_path / f"{src.name}.h").write_text(src.header)
    (tmp_path / f"{src.name}.c").write_text(src.source)
    cases = _adversarial_cases(layout)
    text = "\n".join("  " + code.replace("@ID@", str(k)) for k, (code, _) in enumerate(cases))
    params = "{" + ", ".join(repr(float(v)) for v in CONTROLLERS[name].param_vector()) + "}"
    harness = (_HARNESS.replace("@P@", src.name).replace("@T@", src.ctype)
               .replace("@PARAMS@", params).replace("@CASES@", text))
    exe = tmp_path / "adversarial"
    (tmp_path / "harness.c").write_text(harness)
    sanitize = ["gcc", "-std=c99", "-g", "-fsanitize=address,undefined,float-cast-overflow",
                "-fno-sanitize-recover=all", f"-I{tmp_path}"]
    # the step optimized as it ships; the long harness unoptimized (it compiles in a second)
    for level, c_file in (("-O2", f"{src.name}.c"), ("-O0", "harness.c")):
        build = subprocess.run([*sanitize, level, "-Wno-overflow", "-c", str(tmp_path / c_file),
                                "-o", str(tmp_path / f"{c_file}.o")], capture_output=True,
                               text=True)
        assert build.returncode == 0, build.stderr
    link = subprocess.run([*sanitize, str(tmp_path / f"{src.name}.c.o"),
                           str(tmp_path / "harness.c.o"), "-lm", "-o", str(exe)],
                          capture_output=True, text=True)
    assert link.returncode == 0, link.stderr
    proc = subprocess.run([str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    rows = [list(map(int, line.split())) for line in proc.stdout.splitlines()]
    assert len(rows) == len(cases)
    for (code, expected), (_, status, torque, changed) in zip(cases, rows, strict=True):
        if status == Status.OK:
            assert expected in ("OK", "any"), code
            continue
        assert expected != "OK", (code, Status(status))
        assert not torque and not changed, (code, Status(status))
        if expected not in ("not OK", "any"):
            assert Status(status).name == expected, code


# --- 4. dt_max from the margins --------------------------------------------------------------

def test_recorded_stable_periods_are_the_margins():
    # each recorded rate is where the margins' sampled loop turns stable, to the search's
    # last bracket: stable at the rate, unstable at the bracket's lower end (the scan's
    # rate step bisected _BISECTIONS times); the search itself is rerun in full for
    # paper_robust's lag 1 by test_the_safety_factor_against_an_independent_loop
    recorded = json.loads(STABLE_PERIODS_PATH.read_text())
    assert set(recorded) == set(CONTROLLERS)
    options = MarginOptions()
    scan = math.ceil(margins._SCAN_PER_DECADE * math.log10(options.max_rate / options.min_rate))
    bracket = (options.max_rate / options.min_rate) ** (1 / (scan * 2**margins._BISECTIONS))
    for name, controller in CONTROLLERS.items():
        rates = recorded[name]["lowest_stable_rate_hz"]
        assert len(rates) == firmware.LAGS
        for lag, rate in enumerate(rates):
            if rate is None:
                assert not is_stable(controller, options.max_rate, lag), (name, lag)
                continue
            assert is_stable(controller, rate, lag), (name, lag, rate)
            if rate > options.min_rate:
                assert not is_stable(controller, rate / bracket, lag), (name, lag, rate)
        periods = firmware.controller_layout(controller).dt_stable
        assert periods == tuple(min(firmware.DT_MAX, 1 / (firmware.SAFETY * r)) for r in rates)


@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_init_refuses_a_dt_max_beyond_the_stable_period(precision, cache):
    # the paper's 250 Hz run diverges: its margins' period is 3.6 ms without lag, of which
    # init accepts 1 / 1.5 of it (the safety factor)
    ctl = FirmwareController(precision, cache_dir=cache)
    p = CONTROLLERS["paper"].param_vector()
    stable = ctl.layout.dt_stable
    assert 1 / 450 < stable[0] < 1 / 400
    assert ctl.init(p, [math.inf] * 2, 1 / 250) == Status.INVALID_PARAMETER
    assert ctl.init(p, [math.inf] * 2, 0.999 * stable[0]) == Status.OK
    assert ctl.init(p, [math.inf] * 2, 1.01 * stable[1], 1) == Status.INVALID_PARAMETER
    assert ctl.init(p, [math.inf] * 2, 0.999 * stable[1], 1) == Status.OK
    ctl.reset()
    assert ctl.step(Q, NU, REF, 0.0).status == Status.OK
    assert ctl.step(Q, NU, REF, 0.999 * stable[1]).status == Status.OK
    assert ctl.step(Q, NU, REF, 1.01 * stable[1]).status == Status.DT_OUT_OF_RANGE


def _lagged_loop(step, period: float, T: float = 10.0) -> float:
    """paper_robust's scenario (the paper's disturbance) sampled at ``period`` [s] with
    one sample of lag on nu, ``step(q, nu, ref, dt) -> tau``: the largest position error
    [m] over the last 30 % of the run, inf when it diverges (beyond 100 m or non-finite)."""
    scenario = paper_scenario().with_controller("paper_robust")
    reference, plant = reference_function(REFERENCES[scenario.reference]), \
        plant_rk4_step(REFERENCES[scenario.reference])
    _, p_plant = scenario_params(scenario)
    X0 = initial_state(scenario)
    Y, lagged, errors = np.concatenate([X0[0:5], X0[-1:]]), X0[3:5].copy(), []
    for k in range(int(T / period)):
        t = k * period
        signals = first_output(reference(np.array([t])))
        tau = step(Y[0:3].copy(), lagged, reference_input(signals, Y[5]), period if k else 0.0)
        lagged = Y[3:5].copy()
        tau_d = disturbance(scenario, np.array([t + period / 2]))[0]
        errors.append(math.hypot(Y[0] - signals[0], Y[1] - signals[1]))
        Y = first_output(plant(np.array([t]), Y, tau, tau_d, p_plant, np.array([period])))
        if not (np.isfinite(Y).all() and errors[-1] < 100):
            return math.inf
    return max(errors[int(0.7 * len(errors)):])


def test_the_safety_factor_against_an_independent_loop(cache):
    # the margins (a linearization at frozen points of the undisturbed figure-eight) find
    # paper_robust stable with one sample of lag down to 117.7 Hz (8.5 ms); the nonlinear
    # loop with the paper's disturbance diverges at that period (measured: also at 7 ms,
    # not at 6.5 ms), while at the accepted period (1 / 1.5 of it) the shipped step tracks
    robust = CONTROLLERS["paper_robust"]
    ctl = FirmwareController("f64", controller="paper_robust", lag=1, cache_dir=cache)
    accepted = ctl.layout.dt_stable[1]
    assert accepted == pytest.approx(1 / (firmware.SAFETY * lowest_stable_rate(robust, 1)))

    def shipped(q, nu, ref, dt):
        result = ctl.step(q, nu, ref, dt)
        assert result.status == Status.OK
        return result.tau

    assert _lagged_loop(shipped, accepted) < 5e-3  # measured: 4.2 mm
    law, p, xc = controller_step_function(robust, "robust"), robust.param_vector(), \
        [np.zeros(len(robust.state_names))]

    def symbolic(q, nu, ref, dt):
        out = law(q, nu, ref, xc[0], p, dt)
        xc[0] = np.array(out[1]).ravel()
        return np.array(out[0]).ravel()

    assert _lagged_loop(symbolic, firmware.SAFETY * accepted, T=2.0) == math.inf


# --- 6. init's validation is the Python API's ------------------------------------------------

_PROBES = (0.0, -1.0, 1e-3, math.nan, math.inf, -math.inf)


def _python_accepts(controller, name, value):
    robot, gains = RobotParams(), controller.default_gains()
    try:
        if name in controller.gain_names:
            gains = replace(gains, **{name: value})
        else:
            robot = replace(robot, **{name: value})
        controller.param_vector(robot, gains)
    except ValueError:
        return False
    return True


@pytest.mark.parametrize("precision", ["f32", "f64"])
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_c_init_validates_every_parameter_as_the_python_api(name, precision, cache):
    controller = CONTROLLERS[name]
    ctl = FirmwareController(precision, controller=name, cache_dir=cache)
    base = controller.param_vector()
    table = []
    for i, param in enumerate(controller.param_names):
        for value in _PROBES:
            p = base.copy()
            p[i] = value
            # valid gains other than the verified ones are UNVERIFIED_GAINS, not invalid
            c_ok = ctl.init(p, [math.inf] * 2, 1e-3) in (Status.OK, Status.UNVERIFIED_GAINS)
            table.append((param, value, _python_accepts(controller, param, value), c_ok))
    differ = [row for row in table if row[2] != row[3]]
    assert not differ, differ
    assert any(not python for _, _, python, _ in table)  # the probes do reach the rules


@pytest.mark.parametrize("precision", ["f32", "f64"])
def test_init_for_a_sampled_loop_takes_the_scenarios_period_lag_and_limits(precision, cache):
    ctl = FirmwareController(precision, cache_dir=cache)
    p, robot = CONTROLLERS["paper"].param_vector(), RobotParams()
    args = (robot, "figure_eight", (30.0, 0.0, 20.0, 0.0))
    assert ctl.init_sampled(p, [math.inf] * 2, 1 / 250, 0, *args) == Status.INVALID_PARAMETER
    assert ctl.init_sampled(p, [math.inf] * 2, 1e-3, 1, *args) == Status.INVALID_PARAMETER
    assert ctl.init_sampled(p, [math.inf] * 2, 1e-3, 3, *args) == Status.INVALID_PARAMETER
    assert ctl.init_sampled(p, [math.inf] * 2, 5e-4, 0, *args) == Status.OK
    assert ctl.config.dt_max == pytest.approx(1e-3)  # two periods, within the stable 2.4 ms
    expected = plausibility_limits(CONTROLLERS["paper"], robot, "figure_eight", 1e-3,
                                   args[2])
    assert ctl.config.nu_max[0] == pytest.approx(expected.nu_max[0])
    assert ctl.config.q_max[0] == pytest.approx(expected.q_max[0])
    assert ctl.init_sampled(p, [math.inf] * 2, 1.5e-3, 0, *args) == Status.OK
    assert ctl.config.dt_max == pytest.approx(ctl.layout.dt_stable[0])  # capped


# --- 7. the gains the stable periods were computed for -----------------------------------------

def _other_gains(controller):
    return replace(controller.default_gains(), k1=3.0)


def test_init_refuses_gains_other_than_the_verified_ones(cache):
    robust = CONTROLLERS["paper_robust"]
    ctl = FirmwareController("f32", controller="paper_robust", cache_dir=cache)
    assert ctl.layout.verified_p == tuple(robust.param_vector())
    p = robust.param_vector(None, _other_gains(robust))
    assert ctl.init(p, [math.inf] * 2, 1e-3) == Status.UNVERIFIED_GAINS
    assert ctl.config.tag == 0  # not sealed: every step refuses
    assert ctl.step(Q, NU, REF, 0.0).status == Status.INVALID_PARAMETER


def test_firmware_for_other_gains_is_generated_with_their_own_periods(monkeypatch, cache):
    # the rates of the margins for those gains (stubbed here: the margins' own test is
    # test_recorded_stable_periods_are_the_margins) give the periods init then requires
    robust = CONTROLLERS["paper_robust"]
    gains, asked = _other_gains(robust), []

    def rates(controller, robot=None, gains=None):
        asked.append((controller.name, robot, gains))
        return (100.0, 50.0, None)

    monkeypatch.setattr(firmware_binding, "stable_rates", rates)
    ctl = FirmwareController("f32", controller="paper_robust", gains=gains, cache_dir=cache)
    assert asked == [("paper_robust", None, gains)]
    assert ctl.layout.dt_stable == (1 / 150, 1 / 75, 0.0)
    assert ctl.layout.verified_p == tuple(float(v) for v in robust.param_vector(None, gains))
    assert " * (the sampled-data margins, dcl_sym.verify.margins, of the robot and gains of " \
        "p = {3, 0.10000000000000001, 0.25, 0.29999999999999999, 0.10000000000000001, 1, 3," \
        in ctl.source.header
    assert ctl.step(Q, NU, REF, 0.0).status == Status.OK
    assert ctl.init(robust.param_vector(), [math.inf] * 2, 1e-3) == Status.UNVERIFIED_GAINS
    # the sampled simulation's init generates the firmware of its scenario's gains
    other = FirmwareController("f32", controller="paper_robust", cache_dir=cache)
    status = other.init_sampled(robust.param_vector(None, gains), [math.inf] * 2, 1e-3, 0,
                                RobotParams(), "figure_eight", (0.0, 0.0, 0.0, 0.0))
    assert status == Status.OK and other.layout.verified_p == ctl.layout.verified_p
    assert other.layout.dt_stable == ctl.layout.dt_stable


def test_a_controller_without_recorded_periods_names_the_command(monkeypatch, tmp_path):
    # a DclError: `make codegen` shows it as one message, exit 2 (the CLI's rule)
    new = _guide_example()["PROPORTIONAL"]
    monkeypatch.setitem(CONTROLLERS, new.name, new)
    with pytest.raises(CodegenError, match=rf"no stable sample periods recorded for controller "
                       rf"`{new.name}`.*run `dcl-sym firmware --record`, then `make codegen`"):
        firmware.write_firmware(tmp_path)
    with pytest.raises(CodegenError, match="recorded for its default robot and gains only"):
        firmware.controller_layout(CONTROLLERS["paper"], None,
                                   _other_gains(CONTROLLERS["paper"]))
