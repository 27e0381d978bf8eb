"""Sampled runs whose every array was written by the Python sampled loop the compiled
one replaced (``data/sampled_reference.npz``, made by ``data/make_sampled_reference.py``
at commit 557ee3a): sensors with noise, encoders and delay, the generated and the
firmware steps in f32 and f64, a torque limit, DOPRI5 and RK4, disturbance switches
inside sample intervals, another rate, and runs that stop with an error."""

from dataclasses import replace
from pathlib import Path

from dcl_sym.sim.scenario import Disturbance
from dcl_sym.sim.scenario_toml import load_scenario, paper_scenario, with_overrides

REFERENCE = Path(__file__).parent / "data" / "sampled_reference.npz"

_BASE = replace(paper_scenario(), T=0.12, controller_rate=1000.0,
                left=Disturbance(20.0, ((0.0405, 0.0805, 40.0),)),
                right=Disturbance(25.0, ((0.0612, 0.1013, 35.0),)))
_CALM = replace(_BASE, left=Disturbance(20.0), right=Disturbance(25.0))
_LAG = load_scenario(Path(__file__).parents[2] / "dcl_sym/sim/scenarios/encoder_lag.toml")


def cases() -> dict:
    """Runs that complete, by name."""
    return {
        "noisy_lag": replace(_LAG.with_controller("paper_robust"), T=_BASE.T,
                             left=_BASE.left, right=_BASE.right),
        "f32_limit": with_overrides(replace(_BASE, firmware="f32"), [
            "actuators.tau_max=60", "sensors.q_noise=[0.001,0.001,0.002]", "sensors.seed=5"]),
        "f64_rk4_encoders": with_overrides(
            replace(_BASE.with_controller("kanayama_ct"), firmware="f64", method="rk4",
                    h=4e-4, record_dt=0.0), ["sensors.encoder_ticks=512", "sensors.delay=2"]),
        "kanayama_600Hz": replace(_BASE.with_controller("kanayama_ct"), T=0.2,
                                  controller_rate=600.0, record_dt=0.0025),
    }


def failing() -> dict:
    """Runs that stop with an error, by name. (The reference also holds the paper's f64
    firmware step diverging at 1 kHz with two samples of lag; that firmware now refuses
    the run at init, its period being beyond the stable one of the lag:
    :func:`unstable_firmware`.)"""
    return {
        "out_of_bounds": with_overrides(_CALM, ["sensors.delay=1", "sensors.encoder_ticks=1024"]),
        "firmware_status": with_overrides(replace(_CALM, firmware="f64"),
                                          ["initial.theta_e=2e5"]),
        "stall": replace(_CALM, controller_rate=900.0,
                         left=Disturbance(20.0, ((0.05, 0.1, 1e308),))),
    }


def unstable_firmware():
    """The paper's f64 firmware step at 1 kHz with two samples of measurement lag: beyond
    the stable sample period of that lag (about 0.1 ms)."""
    return with_overrides(replace(_CALM, firmware="f64", method="rk4", h=4e-4, record_dt=0.0),
                          ["sensors.encoder_ticks=512", "sensors.delay=2"])
