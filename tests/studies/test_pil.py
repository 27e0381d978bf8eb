"""The processor-in-the-loop run: the f32 step in SysTick on an emulated STM32F405."""

import numpy as np
import pytest

from dcl_sym.codegen.firmware import TARGETS, Status
from dcl_sym.controllers.closed_loop import plant_rk4_step, reference_function
from dcl_sym.core.reference import REFERENCES
from dcl_sym.errors import DclError, ParameterError
from dcl_sym.runtime.firmware import FirmwareController
from dcl_sym.sim.firmware_loop import run_firmware_loop
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides
from dcl_sym.studies import firmware as crossbuild
from dcl_sym.studies import pil
from dcl_sym.studies.firmware_cases import Case

MISSING = pil.missing_tools()
needs_qemu = pytest.mark.skipif(MISSING is not None, reason=f"{MISSING}")
pytestmark = pytest.mark.toolchain

ROBUST = paper_scenario().with_controller("paper_robust")
SAMPLES = 150
#: The paper's scenario over the run's 0.15 s (its disturbance steps come later), the
#: torque limited to 30 N m (the start asks for -101 N m: the limit and its anti-windup
#: act in the interrupt).
LIMIT = 30.0
SHORT = with_overrides(ROBUST, ["simulation.T=0.15", "disturbance.left.steps=[]",
                                "disturbance.right.steps=[]",
                                f"actuators.tau_max=[{LIMIT}, {LIMIT}]"])


@pytest.fixture(scope="module")
def run():
    if MISSING:
        pytest.skip(MISSING)
    return pil.run_pil(pil.PilRequest(SHORT, SAMPLES, 1000.0))


def test_missing_tools_name_the_debian_packages(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    message = pil.missing_tools()
    assert "install the Debian package `apt-get install qemu-system-arm`" in message
    assert "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-user" in message
    with pytest.raises(pil.PilToolchainMissing, match="qemu-system-arm"):
        pil.run_pil(pil.PilRequest(ROBUST, 10, 1000.0))


@pytest.mark.parametrize("kwargs, match", [
    ({"samples": 0}, r"`samples` must be a whole number in \[1, 4000\], got 0"),
    ({"samples": 2.5}, r"`samples` must be a whole number .* got 2.5"),
    ({"rate": 7.0}, r"`rate` must divide the 168 MHz clock .* got 7 Hz"),
    ({"rate": -1.0}, r"`rate` must be > 0 Hz, got -1"),
    ({"rate": 100.0}, r"`rate` must be at least \d+\.\d+ Hz, the lowest stable rate of "
                      r"paper_robust with a lag of 0 samples, got 100 Hz"),
    ({"lag": 5}, r"`lag` must be a whole number in \[0, 2\] samples, got 5"),
    ({"samples": 10**6}, r"`samples` must be a whole number in \[1, 4000\]"),
    ({"glitches": ((10, "nan"),)}, r"`glitches` must be .* sample in \[0, 9\] .* got "
                                   r"\[\(10, 'nan'\)\]"),
    ({"glitches": ((1, "odd"),)}, r"kind one of nan, far, config, state, got "
                                  r"\[\(1, 'odd'\)\]"),
    ({"glitches": ((1, "nan"), (1, "far"))}, r"`glitches` must be distinct"),
])
def test_a_bad_request_is_refused_before_any_work(kwargs, match):
    args = {"samples": 10, "rate": 1000.0, **kwargs}
    with pytest.raises(ParameterError, match=match):
        pil.PilRequest(ROBUST, **args)


def test_samples_beyond_the_horizon_and_unmodelled_stages_are_refused():
    short = with_overrides(ROBUST, ["simulation.T=0.05", "disturbance.left.steps=[]",
                                    "disturbance.right.steps=[]"])
    with pytest.raises(ParameterError, match=r"at most the scenario's 50 samples"):
        pil.PilRequest(short, 51, 1000.0)
    noisy = with_overrides(ROBUST, ["simulation.controller_rate=1000",
                                    "sensors.q_noise=[0.01, 0.01, 0.0]"])
    with pytest.raises(ParameterError, match=r"cannot run .*noise"):
        pil.PilRequest(noisy, 10, 1000.0)


def test_the_board_config_holds_the_exact_floats():
    text = pil.board_config(pil.PilRequest(ROBUST, 3, 1000.0))
    p = ROBUST.descriptor.param_vector(ROBUST.robot, ROBUST.gains)
    assert f"#define BOARD_PARAMS {{{float(np.float32(p[0])).hex()}f," in text
    assert "#define BOARD_TAU_MAX {INFINITY, INFINITY}" in text
    assert "#define PIL_SAMPLES 3u" in text and "#define BOARD_RATE_HZ 1000u" in text
    assert "#define PIL_PLANT_RK4 dcl_plant_rk4_figure_eight" in text
    assert text.count("}, {") == 2  # three rows of the disturbance table


@needs_qemu
def test_the_step_in_the_isr_is_bit_identical_to_the_host_step(run):
    assert run["bit_identical"], run["first_differences"]
    assert run["statuses"] == {"OK": SAMPLES} and run["actions"] == {"apply": SAMPLES}
    assert pil.pil_failures(run) == []
    errors = np.hypot(*(run["records"]["in"][:, 5:7] - run["records"]["in"][:, 0:2]).T)
    assert run["position_error_max"] == pytest.approx(errors.max())
    saturated = (np.abs(run["records"]["tau"]) == np.float32(LIMIT)).any(axis=1)
    assert 0 < saturated.sum() < SAMPLES


@needs_qemu
def test_the_closed_loop_on_the_target_is_the_host_sampled_loop(run):
    # the plant in the image (soft double, newlib's libm) against the host's sampled loop
    # of the same f32 step on the same plant (glibc): the same run, each measurement
    # within one float ulp of the host's state (here they are all its float32 roundings)
    host = FirmwareController("f32", controller="paper_robust", tau_max=LIMIT)
    reference = REFERENCES[SHORT.reference]
    loop = run_firmware_loop(host, SHORT, plant_rk4_step(reference),
                             reference_function(reference))
    measured = run["records"]["in"][:, 0:5].astype(float)
    assert len(loop["t"]) == SAMPLES
    ulp = np.spacing(np.abs(loop["Y"][:, 0:5]).astype(np.float32)).astype(float)
    assert (np.abs(measured - loop["Y"][:, 0:5]) <= ulp).all()
    assert np.abs(run["records"]["tau"] - loop["tau"]).max() < 1e-4


@needs_qemu
def test_instructions_per_call_are_counted_for_every_call(run):
    assert run["calls"] == SAMPLES
    assert 300 < run["instructions_best"] <= run["instructions_typical"] \
        <= run["instructions_worst"] <= TARGETS["instructions_worst"]
    assert run["cycles_m4_worst"] > run["instructions_worst"]  # loads, FPU and branches cost
    assert run["isr_load_worst"] == pytest.approx(run["cycles_m4_worst"] / 168_000)


@needs_qemu
def test_each_call_counts_as_make_firmware_counts_it_under_qemu_user(run, tmp_path):
    # the same call (input, state, limits) in make firmware's qemu-user harness: the same
    # instructions, counted by another emulator and another way of cutting the trace
    host = FirmwareController("f32", controller="paper_robust", tau_max=LIMIT, dt_max=0.002)
    picks, cases = (3, 40, 90, 149), []
    for k, rec in enumerate(run["records"]):
        inp = rec["in"].astype(float)
        if k in picks:
            cases.append(Case("typical" if k == picks[0] else f"sample {k}", Status.OK,
                              inp[0:3], inp[3:5], inp[5:14], float(inp[14]),
                              np.array(host.state.xc[:]), float(host.state.theta_e),
                              int(host.state.tag), (LIMIT, LIMIT)))
        host.step(inp[0:3], inp[3:5], inp[5:14], inp[14])
    p = SHORT.descriptor.param_vector(SHORT.robot, SHORT.gains)
    counted = crossbuild.measure_one(host.source, cases, p, 0.002, tmp_path)
    assert counted["instructions_typical"] == run["instructions"][picks[0]]
    for k in picks[1:]:
        assert counted["by_case"][f"sample {k}"]["instructions"] == run["instructions"][k]


@needs_qemu
def test_the_handler_stack_holds_the_fp_frame_the_isr_and_the_step(run):
    # exception frame with the FP context: 26 words; then the handler's frame and the step's
    assert run["handler_stack_bytes"] >= 104 + run["stack_bytes_static"]
    assert run["handler_stack_bytes"] < run["handler_stack_size"]
    # the board's plant (soft double) on the process stack, well within it
    assert 0 < run["thread_stack_bytes"] < run["thread_stack_size"] / 2


@needs_qemu
def test_the_fp_context_is_checked_across_every_interrupt(run):
    assert run["fp_interrupts_checked"] == SAMPLES and run["fp_registers_changed"] == 0


@needs_qemu
def test_the_replay_finds_a_torque_one_bit_off_and_a_wrong_status(run):
    records = run["records"].copy()
    records["tau"][7, 1] = np.nextafter(records["tau"][7, 1], np.float32(np.inf))
    records["status"][11] = 7
    found = pil.replay(pil.PilRequest(SHORT, SAMPLES, 1000.0), records, "build/cache")
    assert not found["bit_identical"] and found["differing_samples"] == 2
    assert [d["sample"] for d in found["first_differences"]] == [7, 11]


@needs_qemu
def test_without_fp_context_stacking_the_run_fails(monkeypatch):
    # the mutation the FP check exists for: the handler would use the interrupted code's
    # registers and rounding mode (round towards zero, flush to zero)
    source = pil._example_source

    def unstacked(name):
        text = source(name)
        assert "FPU_FPCCR |= FPU_FPCCR_ASPEN | FPU_FPCCR_LSPEN;" in text
        return text.replace("FPU_FPCCR |= FPU_FPCCR_ASPEN | FPU_FPCCR_LSPEN;",
                            "FPU_FPCCR &= ~(FPU_FPCCR_ASPEN | FPU_FPCCR_LSPEN);")

    monkeypatch.setattr(pil, "_example_source", unstacked)
    figures = pil.run_pil(pil.PilRequest(ROBUST, 20, 1000.0))
    assert figures["fp_registers_changed"] > 0 and not figures["bit_identical"]
    failed = " ".join(pil.pil_failures(figures))
    assert "differ from the host f32 step" in failed and "FP registers changed" in failed


@needs_qemu
def test_the_example_policy_acts_on_each_fault_and_stops_on_a_lasting_one():
    lost = tuple((k, "nan") for k in range(40, 101))  # 61 samples: the 51st stops
    glitches = ((10, "nan"), (20, "far"), (25, "config"), (30, "state"), *lost)
    figures = pil.run_pil(pil.PilRequest(SHORT, 120, 1000.0, glitches=glitches))
    records = figures["records"]
    # the host, given the same faults and the same resets and inits, agrees bit for bit
    assert figures["bit_identical"], figures["first_differences"]
    assert figures["statuses"] == {
        "OK": 40 - 4, "NON_FINITE_INPUT": 1 + 51, "IMPLAUSIBLE_INPUT": 1,
        "CONFIG_CORRUPTED": 1, "STATE_NOT_RESET": 1, "NOT_STEPPED": 120 - 91}
    assert figures["actions"] == {"apply": 36, "coast": 52, "reset": 1, "reinit": 1,
                                  "stop": 30}
    actions = records["action"].tolist()
    assert [actions[k] for k in (10, 20, 25, 30)] == [1, 1, 3, 2]  # coast, coast, reinit, reset
    # each fault costs its sample only: zero torque, then OK again
    assert (records["tau"][[10, 20, 25, 30]] == 0).all()
    assert records["status"][[9, 11, 19, 21, 26, 31]].tolist() == [0] * 6
    assert actions[90] == 4 and (records["tau"][90:] == 0).all()


@needs_qemu
def test_without_the_example_it_says_to_run_from_a_clone(monkeypatch, tmp_path):
    monkeypatch.setattr(pil, "EXAMPLE_DIR", tmp_path)
    with pytest.raises(DclError, match=r"the ISR example is missing \(isr_paper_robust.c, "
                                       r"isr_board.h, .*runs from a clone of the repository"):
        pil.run_pil(pil.PilRequest(ROBUST, 5, 1000.0))


@needs_qemu
def test_a_rate_the_emulated_plant_cannot_keep_up_with_is_said_so():
    # 8,400 cycles a sample: 8,400 ns of virtual time, fewer instructions than the
    # plant's soft-double RK4 step takes
    with pytest.raises(DclError, match=r"the board's plant step overran the sample period "
                                       r"before sample \d+: .* lower --rate"):
        pil.run_pil(pil.PilRequest(SHORT, 20, 20000.0))


@needs_qemu
def test_a_hung_image_is_stopped_and_said_so(monkeypatch):
    source = pil._example_source
    started = "SysTick->CTRL = SysTick_CTRL_CLKSOURCE | SysTick_CTRL_TICKINT | " \
        "SysTick_CTRL_ENABLE;"
    assert started in source("dcl_paper_robust_f32")
    monkeypatch.setattr(pil, "_example_source",  # SysTick never started: no interrupt
                        lambda name: source(name).replace(started, "SysTick->CTRL = 0u;"))
    with pytest.raises(DclError, match="did not finish within 2 s .* no interrupt"):
        pil.run_pil(pil.PilRequest(ROBUST, 5, 1000.0), timeout=2.0)


@needs_qemu
def test_outputs_are_written_together(run, tmp_path):
    paths = pil.write_outputs(run, tmp_path / "out")
    assert [p.name for p in paths] == ["pil.json", "pil_samples.csv"]
    lines = paths[1].read_text().splitlines()
    assert len(lines) == SAMPLES + 1 and lines[0].startswith("t,x,y,theta")
    assert lines[1].endswith(f",0,apply,{run['instructions'][0]}")
