"""Stability margins (dcl_sym.verify.margins): the paper's inner loop against an
independent construction, the sampled loop against an independent discrete model and
against the compiled simulation, the lowest stable rates, the delay margins against the
sampled limit, mutations, bad requests and the ``margins`` command.

Reference values: the inner loop's eigenvalues -4 (twice), -27.5 +- 64.67j and
-27.5 +- 526.3j (damping 0.052) and the spectral radii about 1.12 at 1 kHz and 1.002 at
4 kHz with one sample of velocity lag were measured independently of this code (the
issue that asked for it); the constructions below rebuild them from the printed
structure with numpy only.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

import dcl_sym
from dcl_sym.cli import main
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.paper.gains import Gains
from dcl_sym.errors import MarginError
from dcl_sym.verify.margins import (
    MarginOptions,
    check_request,
    delay_margin,
    inner_loop,
    lowest_stable_rate,
    sampled_loop,
)

PAPER = CONTROLLERS["paper"]
#: Few frozen points: the paper's loop is the same along the reference to 1e-3.
FEW = MarginOptions(points=4)

# The paper's robot and gains (§5; I = 0.1 kg m^2 as documented), and M_bar =
# r/(2R) [[m R, -I], [m R, I]] as the README prints it.
m, I, R, r = 3.0, 0.1, 0.25, 0.3
sigma1 = sigma2 = 5.0
c, kappa, mu = 4.0, 10.0, 2000.0
M_BAR = r / (2 * R) * np.array([[m * R, -I], [m * R, I]])


def independent_inner_loop(mu: float = mu) -> np.ndarray:
    """A of z = [e_nu, int e_nu, tau_tilde_d] from the structure of (11), (14), (15):
    e_dot = -c e - k S - M_bar^-1 tau_tilde, S = e + c int e, k = sigma1 kappa + sigma2
    (tanh at S = 0), tau_tilde_dot = mu M_bar^-T S."""
    k = sigma1 * kappa + sigma2
    Mi, eye, zero = np.linalg.inv(M_BAR), np.eye(2), np.zeros((2, 2))
    return np.block([[-(c + k) * eye, -k * c * eye, -Mi],
                     [eye, zero, zero],
                     [mu * Mi.T, mu * c * Mi.T, zero]])


def independent_sampled_radius(rate: float, lag: int) -> float:
    """The inner loop alone, sampled as the generated step orders it: the state advanced
    from the (lagged) measurement, the torque from the advanced state, held; the robot a
    pure integrator of M_bar^-1 tau (nu_c held, V_bar neglected)."""
    h, k = 1.0 / rate, sigma1 * kappa + sigma2
    Mi = np.linalg.inv(M_BAR)

    def step(x: np.ndarray) -> np.ndarray:
        e, integral, estimate, lagged = x[0:2], x[2:4], x[4:6], x[6:]
        e_m = lagged[-2:] if lag else e
        integral_new = integral + h * e_m
        estimate_new = estimate + h * mu * Mi.T @ (e_m + c * integral)
        tau = M_BAR @ (c * e_m + k * (e_m + c * integral_new)) + estimate_new
        return np.concatenate([e - h * Mi @ tau, integral_new, estimate_new,
                               np.concatenate([e, lagged])[:2 * lag]])

    n = 6 + 2 * lag
    return float(np.max(np.abs(np.linalg.eigvals(
        np.column_stack([step(unit) for unit in np.eye(n)])))))


def _sorted(eigenvalues) -> np.ndarray:
    values = np.array([complex(*pair) for pair in eigenvalues]) \
        if np.ndim(eigenvalues) == 2 else np.asarray(eigenvalues)
    return values[np.lexsort((values.imag, np.round(values.real, 6)))]


# ---------------------------------------------------------------- the inner loop


def test_inner_loop_is_the_independent_construction():
    inner = inner_loop(PAPER, FEW)
    assert inner["state"] == ["e_v", "e_omega", "int_e_v", "int_e_omega",
                              "tau_hat_l - tau_dl", "tau_hat_r - tau_dr"]
    assert inner["decoupled"] and inner["coupling"] < 1e-12 and inner["t"] is None
    assert np.allclose(inner["A"], independent_inner_loop(), rtol=1e-12, atol=1e-9)
    expected = [-4, -4, -27.5 - 64.6686j, -27.5 + 64.6686j, -27.5 - 526.3283j,
                -27.5 + 526.3283j]
    assert np.allclose(_sorted(inner["eigenvalues"]), _sorted(expected), atol=1e-3)
    assert inner["damping"] == pytest.approx(27.5 / abs(-27.5 + 526.3283j), rel=1e-6)
    assert inner["damping"] == pytest.approx(0.0522, abs=1e-4)
    # exact: the characteristic polynomial of the rational A passes Routh-Hurwitz
    assert inner["hurwitz"] and "left half plane" in inner["exact"]


def test_the_inner_loop_comes_from_each_descriptor():
    # the printed laws (V_bar nu_c for V_bar nu) and the PI loop (no nu_c_dot feed-forward)
    # depend on the outer loop: frozen along the run, numeric
    for name in ("paper_printed", "kanayama_pi"):
        inner = inner_loop(CONTROLLERS[name], FEW)
        assert not inner["decoupled"] and inner["exact"] is None and inner["t"] is not None
        assert inner["hurwitz"]
    # computed torque: e_nu_dot = -K_4 e_nu, exactly autonomous
    kanayama = inner_loop(CONTROLLERS["kanayama_ct"], FEW)
    assert kanayama["decoupled"] and kanayama["exact"] and kanayama["damping"] == 1.0
    assert np.allclose(_sorted(kanayama["eigenvalues"]), [-20, -20])


def test_mutations_move_the_damping_the_right_way():
    base = inner_loop(PAPER, FEW)["damping"]
    half_mu = inner_loop(PAPER, replace(FEW, gains=replace(Gains(), mu=1000.0)))
    assert half_mu["damping"] > base
    assert np.allclose(inner_loop(PAPER, replace(FEW, gains=replace(Gains(), mu=1000.0)))["A"],
                       independent_inner_loop(mu=1000.0), rtol=1e-12, atol=1e-9)
    # tanh saturated (slope ~ 0): only sigma2 damps, 2.5 1/s
    flat = inner_loop(PAPER, replace(FEW, gains=replace(Gains(), kappa=1e-6)))
    assert flat["damping"] < base / 10 and max(e[0] for e in flat["eigenvalues"]) < 0


# ---------------------------------------------------------------- the sampled loop


def test_sampled_paper_loop_at_1khz():
    no_lag = sampled_loop(PAPER, 1000.0, 0, "nu", FEW)
    lag = sampled_loop(PAPER, 1000.0, 1, "nu", FEW)
    assert no_lag["stable"] and no_lag["spectral_radius"] < 1
    assert not lag["stable"] and lag["spectral_radius"] == pytest.approx(1.117, abs=2e-3)
    assert "Schur-Cohn" in lag["schur_cohn"] and lag["decay_rate"] > 100
    # the plant's RK4 is converged: twice the substeps, the same radius
    for found in (no_lag, lag):
        assert found["spectral_radius_2x_substeps"] == pytest.approx(
            found["spectral_radius"], abs=1e-9)
    assert sampled_loop(PAPER, 4000.0, 1, "nu", FEW)["spectral_radius"] == pytest.approx(
        1.002, abs=5e-4)
    # lagging only the posture is harmless
    assert sampled_loop(PAPER, 1000.0, 1, "q", FEW)["stable"]


@pytest.mark.parametrize("rate, lag", [(1000.0, 1), (4000.0, 1), (2000.0, 2)])
def test_sampled_radius_is_the_independent_discrete_model(rate, lag):
    # with a lag the fast inner mode sets the radius; V_bar and the outer loop move it
    # by less than 1e-3
    found = sampled_loop(PAPER, rate, lag, "nu", FEW)["spectral_radius"]
    assert found == pytest.approx(independent_sampled_radius(rate, lag), abs=1e-3)
    assert found > 1


def test_lowest_stable_rates_grow_with_the_lag():
    rates = [lowest_stable_rate(PAPER, lag, "nu", FEW) for lag in (0, 1, 2)]
    assert rates[0] < rates[1] < rates[2]
    assert rates[1] == pytest.approx(5105, rel=0.01)
    # the bisection brackets the crossing of the spectral radius
    for lag, rate in zip((0, 1), rates, strict=False):
        assert sampled_loop(PAPER, rate, lag, "nu", FEW)["spectral_radius"] < 1
        assert sampled_loop(PAPER, 0.98 * rate, lag, "nu", FEW)["spectral_radius"] > 1
    # with two samples of lag the delay d/f_min approaches the continuous margin
    assert 2 / rates[2] == pytest.approx(delay_margin(PAPER, "nu", FEW)["seconds"], rel=0.01)
    # a bound that is too low: no stable rate up to it
    assert lowest_stable_rate(PAPER, 1, "nu", replace(FEW, max_rate=2000.0)) is None


def test_delay_margin_is_the_limit_of_the_sampled_loop():
    margin = delay_margin(PAPER, "nu", FEW)
    assert margin["seconds"] == pytest.approx(1.97e-4, rel=0.01)
    assert margin["omega"] == pytest.approx(528.8, rel=0.01)
    # 40 us samples: the lag that fits in the margin (4 samples, 160 us) is stable, one
    # more (200 us) is not (spectral radii 0.99996 and 1.00002)
    rate = 25000.0
    fits = math.floor(margin["seconds"] * rate)
    two = replace(FEW, points=2)
    assert sampled_loop(PAPER, rate, fits, "nu", two)["stable"]
    assert not sampled_loop(PAPER, rate, fits + 1, "nu", two)["stable"]
    # the posture's margin is three orders of magnitude larger
    assert delay_margin(PAPER, "q", FEW)["seconds"] > 0.1


def test_every_controller_is_analyzed_from_its_descriptor():
    for controller in CONTROLLERS.values():
        inner = inner_loop(controller, FEW)
        # paper_robust_i's radius estimates integrate the posture error, not the velocity
        # error: in the velocity-error loop they are two eigenvalues at 0, the rest stable
        neutral = 2 if controller.name == "paper_robust_i" else 0
        real = sorted(re for re, _ in inner["eigenvalues"])
        assert inner["hurwitz"] == (neutral == 0), controller.name
        assert real[len(real) - neutral - 1] < 0 and all(
            abs(re) < 1e-6 for re in real[len(real) - neutral:]), controller.name
        assert sampled_loop(controller, 1000.0, 0, "both", FEW)["stable"], controller.name
        assert delay_margin(controller, "nu", FEW)["seconds"] > 0, controller.name


# ---------------------------------------------------------------- bad requests


@pytest.mark.parametrize("call, match", [
    (lambda: check_request(0.0, 0, "nu"), r"`rate` must be a finite number > 0 Hz, got 0.0"),
    (lambda: check_request(math.inf, 0, "nu"), r"`rate` must be a finite number > 0 Hz"),
    (lambda: check_request(1e3, -1, "nu"), r"`delay` must be a whole number of samples >= 0"),
    (lambda: check_request(1e3, True, "nu"), r"`delay` must be a whole number"),
    (lambda: check_request(1e3, 0, "v"), r"`measurement` must be one of nu, q, both, got 'v'"),
    (lambda: MarginOptions(reference="square"), r"`reference` must be one of figure_eight"),
    (lambda: MarginOptions(points=0), r"`points` must be a whole number >= 1, got 0"),
    (lambda: MarginOptions(max_rate=5.0), r"`max_rate` must be a finite number > min_rate"),
])
def test_bad_requests_are_refused_naming_the_parameter(call, match):
    with pytest.raises(MarginError, match=match):
        call()


# ---------------------------------------------------------------- the command


def test_margins_command_prints_and_writes_json(tmp_path, capsys):
    out = tmp_path / "m" / "paper.json"
    code = main(["margins", "--rate", "1000", "--delay", "1", "--max-rate", "8000",
                 "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    assert "spectral radius 1.117" in text and "UNSTABLE" in text
    assert "-27.5 +- 526.3j" in text and "nu 0.197" in text
    found = json.loads(out.read_text())
    assert found["sampled"]["spectral_radius"] > 1 and not found["sampled"]["stable"]
    assert found["inner_loop"]["hurwitz"] and found["delay_margin"]["q"]["seconds"] > 0.1
    assert found["lowest_stable_rate"]["1"] == pytest.approx(5105, rel=0.01)
    assert found["lowest_stable_rate"]["2"] is None  # above the 8 kHz searched
    assert "none up to 8000" in text


@pytest.mark.parametrize("argv, message", [
    (["--rate", "-5"], "`rate` must be a finite number > 0 Hz, got -5.0"),
    (["--rate", "1000", "--delay", "-1"], "`delay` must be a whole number of samples >= 0"),
    (["--rate", "1000", "--controller", "pid"], "`--controller` must be one of paper"),
    (["--rate", "1000", "--reference", "square"], "`reference` must be one of"),
])
def test_margins_command_refuses_bad_values(tmp_path, capsys, argv, message):
    out = tmp_path / "m.json"
    assert main(["margins", *argv, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err and not out.exists()


def test_margins_command_checks_the_output_path_first(tmp_path, capsys):
    assert main(["margins", "--rate", "1000", "--out", str(tmp_path / "m.txt")]) == 2
    assert "must end in .json" in capsys.readouterr().err


# ---------------------------------------------------------------- the simulation


def _sampled_run(simulator, rate: float, delay: int, initial: list[str]):
    """The paper's scenario sampled at ``rate`` with ``delay`` samples of sensor lag
    (both q and nu, as the simulator's sensors delay them), no disturbance, 1.5 s."""
    scenario = dcl_sym.with_overrides(dcl_sym.paper_scenario(), [
        f"simulation.controller_rate={rate}", f"sensors.delay={delay}", "simulation.T=1.5",
        "disturbance.left.steps=[]", "disturbance.right.steps=[]",
        "disturbance.left.base=0.0", "disturbance.right.base=0.0", *initial])
    return simulator.run(scenario, record=False)


#: On the reference, the velocity 1 cm/s off: small signals (tanh in its linear range).
ON_REFERENCE = ["initial.q_e=[0.0, 0.0, 0.0]", f"initial.nu=[{math.sqrt(1.25) + 0.01}, 0.0]"]


@pytest.mark.slow
@pytest.mark.parametrize("rate, delay", [(1000, 0), (1000, 1), (2000, 1), (8000, 1),
                                         (4000, 2)])
def test_prediction_agrees_with_the_sampled_simulation(simulator, rate, delay):
    predicted = sampled_loop(PAPER, float(rate), delay, "both", FEW)["stable"]
    if predicted:
        run = _sampled_run(simulator, rate, delay, ON_REFERENCE)
        e_nu = np.linalg.norm(run.nu_c - run.nu, axis=1)
        assert np.max(e_nu[run.t > 1.0]) < 0.01
    else:
        with pytest.raises(dcl_sym.SimulationError, match="diverged"):
            _sampled_run(simulator, rate, delay, ON_REFERENCE)
    assert predicted is ((rate, delay) in ((1000, 0), (8000, 1)))


@pytest.mark.slow
def test_large_signals_saturate_tanh_and_shrink_the_margin(simulator):
    # 8 kHz with one sample of lag is stable for small signals (above), but from the
    # paper's initial error tanh(kappa S) saturates: its slope, hence the damping of the
    # fast mode, falls towards that of sigma2 alone, and the loop with a flat tanh is
    # unstable at that rate, as the run is
    flat = replace(FEW, gains=replace(Gains(), kappa=1e-6))
    assert not sampled_loop(PAPER, 8000.0, 1, "both", flat)["stable"]
    with pytest.raises(dcl_sym.SimulationError, match="diverged"):
        _sampled_run(simulator, 8000, 1, [])
