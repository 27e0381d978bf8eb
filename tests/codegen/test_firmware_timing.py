"""The firmware step's timing contract and heading re-seed, in closed loop: dt is the time
since the previous call whatever it returned, so a glitch of n samples costs n samples
(no latch) and keeps the estimates; reseed_heading recovers from a heading re-zero
without zeroing the integrators; every API returns the status enum type."""

import re

import numpy as np
import pytest

from dcl_sym.codegen import firmware
from dcl_sym.codegen.firmware import STATE_TAGS, Status
from dcl_sym.controllers.closed_loop import plant_rk4_step, reference_function
from dcl_sym.core.reference import REFERENCES
from dcl_sym.runtime.firmware import FirmwareController
from dcl_sym.sim.firmware_loop import run_firmware_loop
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides

#: paper_robust's run of the paper, 2 s (the disturbance steps come later)
SCENARIO = with_overrides(paper_scenario().with_controller("paper_robust"), [
    "disturbance.left.steps=[]", "disturbance.right.steps=[]", "simulation.T=2"])
START = 500  # the sample the event starts at (0.5 s)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("firmware_cache")


class _Measured:
    """The firmware step behind a faulty sensor: ``fault(k, q, nu)`` changes sample k's
    measurement; ``policy(step, result)`` may act on a refused sample (and step again)."""

    def __init__(self, step: FirmwareController, fault, policy=None) -> None:
        self.step_fn, self.fault, self.policy, self.k = step, fault, policy, 0
        self.reseeds: list[tuple[int, np.ndarray]] = []

    @property
    def xc(self):
        return self.step_fn.xc

    def reset(self):
        self.k = 0
        return self.step_fn.reset()

    def step(self, q, nu, ref, dt):
        q, nu = np.array(q, dtype=float), np.array(nu, dtype=float)
        self.fault(self.k, q, nu)
        result = self.step_fn.step(q, nu, ref, dt)
        if self.policy is not None:
            result = self.policy(self, q, nu, ref, dt, result)
        self.k += 1
        return result


def _run(controller):
    reference = REFERENCES[SCENARIO.reference]
    return run_firmware_loop(controller, SCENARIO, plant_rk4_step(reference),
                             reference_function(reference))


@pytest.fixture(scope="module")
def clean(cache):
    return _run(FirmwareController("f32", controller="paper_robust", cache_dir=cache))


def test_an_encoder_glitch_costs_its_samples_and_keeps_the_estimates(clean, cache):
    # three samples of a 1e4 m/s encoder glitch: each refused, the next call (dt one period:
    # the time since the previous call) accepted; the integrators held over the glitch
    def glitch(k, q, nu):
        if START <= k < START + 3:
            nu[0] = 1e4

    run = _run(_Measured(FirmwareController("f32", controller="paper_robust", cache_dir=cache),
                         glitch))
    refused = np.flatnonzero(run["status"] != Status.OK)
    assert refused.tolist() == [START, START + 1, START + 2]
    assert set(run["status"][refused]) == {Status.IMPLAUSIBLE_INPUT}
    # the state over the glitch is the one before it, not zeroed
    assert np.array_equal(run["xc"][START + 2], run["xc"][START - 1])
    assert np.abs(run["xc"][START - 1]).max() > 0
    # three samples of coasting, then the robot is back on the clean run's track
    assert np.abs(run["Y"][-1, :3] - clean["Y"][-1, :3]).max() < 5e-3
    assert np.abs(run["Y"][:, :3] - clean["Y"][:, :3]).max() < 0.05


def _rezero(k, q, nu):
    if k >= START:  # the IMU re-zeroed: every heading from now on reads 1.7 rad more
        q[2] += 1.7


def test_a_heading_rezero_is_refused_sample_after_sample_without_reseed(cache):
    # the jump of 1.7 rad exceeds jump_max (pi/2): refused, the robot coasting, until the
    # drift of the heading error brings it back within jump_max of the stored theta_e
    # (measured: 55 samples of coasting)
    run = _run(_Measured(FirmwareController("f32", controller="paper_robust", cache_dir=cache),
                         _rezero))
    refused = np.flatnonzero(run["status"] != Status.OK)
    assert refused[0] == START and len(refused) > 20
    assert set(run["status"][refused]) == {Status.IMPLAUSIBLE_INPUT}


def test_reseed_heading_recovers_from_a_rezero_keeping_the_integrators(clean, cache):
    def reseed(measured, q, nu, ref, dt, result):
        if result.status == Status.IMPLAUSIBLE_INPUT:  # the policy of the header
            before = measured.step_fn.xc
            assert measured.step_fn.reseed_heading() == Status.OK
            measured.reseeds.append((measured.k, before, measured.step_fn.xc))
            result = measured.step_fn.step(q, nu, ref, dt)
        return result

    ctl = FirmwareController("f32", controller="paper_robust", cache_dir=cache)
    measured = _Measured(ctl, _rezero, reseed)
    run = _run(measured)
    # one re-seed, at the re-zero; every sample accepted (the refused one stepped again)
    assert [k for k, _, _ in measured.reseeds] == [START]
    assert (run["status"] == Status.OK).all()
    # the integrators were not zeroed: re-seeding left the state as it was
    _, before, after = measured.reseeds[0]
    assert np.array_equal(after, before) and np.abs(before).max() > 1.0
    # theta_e re-branched: the measured heading error jumped by -1.7 rad, no 2 pi added
    assert run["theta_e"][START] - run["theta_e"][START - 1] == pytest.approx(-1.7, abs=0.05)
    # and the loop steers it out, every sample accepted (measured: |theta_e| from 1.7 rad
    # to 0.88 rad in 1.5 s, as the paper's run from 90 degrees off)
    assert abs(run["theta_e"][-1]) < 0.6 * abs(run["theta_e"][START])
    assert np.abs(run["xc"]).max() < np.abs(clean["xc"]).max() * 10


def test_reseed_heading_needs_a_reset_state(cache):
    ctl = FirmwareController("f64", controller="paper_robust", cache_dir=cache)
    assert ctl.reseed_heading() == Status.OK  # after reset: nothing to re-branch
    assert ctl.state.tag == STATE_TAGS["reset"]
    ctl.state.tag = 0
    assert ctl.reseed_heading() == Status.STATE_NOT_RESET


@pytest.mark.parametrize("name", ["dcl_controller_f32", "dcl_paper_robust_f64"])
def test_every_api_returns_the_status_enum(name):
    src = {s.name: s for layout in (firmware.paper_layout(), firmware.controller_layout(
        firmware.layout.CONTROLLERS["paper_robust"])) for s in firmware.firmware_sources(layout)}
    header = src[name].header
    assert f"typedef enum {name}_status {{" in header and f"}} {name}_status;" in header
    functions = re.findall(rf"^(\w+) {name}_(\w+)\(", header, re.MULTILINE)
    assert {fn for _, fn in functions} == {"init", "set_tau_max", "set_dt_max",
                                            "set_plausibility", "reset", "reseed_heading",
                                            "step"}
    assert {kind for kind, _ in functions} == {f"{name}_status"}
