"""The calls ``make firmware`` counts: samples of the paper's run (typical), and
adversarial states and inputs that take every branch of the step (saturation with the
integrators held, integration up to the limit, headings turned 1,000 times or wrapped,
and each error path), each with the status it must return.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..codegen.firmware import STATE_TAGS, Status
from ..controllers.layout import MEASUREMENT, REFERENCE
from ..runtime.firmware import FirmwareController

__all__ = ["Case", "MODES", "adversarial_cases"]

#: How the harness calls the step for a case: normally, with out = NULL, with a config
#: never initialized, with a copy of the config one of whose bytes was flipped.
MODES = {"normal": 0, "null_output": 1, "unset_config": 2, "corrupted_config": 3}
_NO_LIMIT = 1e30


@dataclass(frozen=True)
class Case:
    """One call: a label (its branch), the status it must return, its input, the state
    it meets, the torque limits, and how it is called (:data:`MODES`)."""

    label: str
    status: Status
    q: np.ndarray
    nu: np.ndarray
    ref: np.ndarray
    dt: float
    xc: np.ndarray
    theta_e: float
    tag: int = STATE_TAGS["running"]
    tau_max: tuple[float, float] = (_NO_LIMIT, _NO_LIMIT)
    mode: str = "normal"


def _typical(samples: dict[str, np.ndarray]) -> list[Case]:
    return [Case("typical", Status.OK, samples["q"][k], samples["nu"][k], samples["ref"][k],
                 float(samples["dt"][k]), samples["xc"][k], float(samples["theta_e"][k]))
            for k in range(len(samples["dt"]))]


def _torques(host: FirmwareController, case: Case, dt: float) -> np.ndarray:
    """The torque the law asks for on ``case`` with the state advanced over ``dt`` (0:
    the state as stored, i.e. the integrators held)."""
    host.state.xc[:] = list(case.xc)
    host.state.theta_e, host.state.tag = case.theta_e, case.tag
    result = host.step(case.q, case.nu, case.ref, dt)
    if result.status != Status.OK:
        raise RuntimeError(f"the host step refused a sample of the run ({result.status.name})")
    return result.tau_demand


def _limited(typical: list[Case], host: FirmwareController, saturating: float) -> list[Case]:
    """Saturation (a limit below the torque: the integrators held or not), and the
    integration alone passing the limit (a limit between the held and the advanced
    torque: integration up to it)."""
    cases = [replace(c, label="saturated", tau_max=(saturating, saturating)) for c in typical]
    for case in typical:
        advanced, held = _torques(host, case, case.dt), _torques(host, case, 0.0)
        grows = np.abs(advanced) > np.abs(held)
        if grows.any():
            limits = np.where(grows, (np.abs(advanced) + np.abs(held)) / 2, _NO_LIMIT)
            cases.append(replace(case, label="integration up to the limit",
                                 tau_max=(float(limits[0]), float(limits[1]))))
    return cases


def _headings(typical: list[Case], heading_max: float) -> list[Case]:
    """Headings turned 1,000 times, wrapped to (-pi, pi], and near the heading range."""
    turns = 2000 * math.pi
    wrap = lambda a: math.pi - (math.pi - a) % (2 * math.pi)  # noqa: E731
    theta, theta_r = MEASUREMENT.index("theta"), REFERENCE.index("theta_r")
    cases = []
    for case in typical:
        q, ref = case.q.copy(), case.ref.copy()
        q[theta] += turns
        ref[theta_r] += turns
        cases.append(replace(case, label="1,000 turns", q=q, ref=ref))
        q, ref = case.q.copy(), case.ref.copy()
        q[theta], ref[theta_r] = wrap(q[theta]), wrap(ref[theta_r])
        cases.append(replace(case, label="wrapped headings", q=q, ref=ref))
    near = typical[0]
    shift = (heading_max - 10.0) - near.ref[theta_r]
    shift -= shift % (2 * math.pi)  # whole turns: the same heading error
    q, ref = near.q.copy(), near.ref.copy()
    q[theta] += shift
    ref[theta_r] += shift
    cases.append(replace(near, label="headings near the range", q=q, ref=ref,
                         theta_e=near.theta_e))
    return cases


def _errors(case: Case, host: FirmwareController) -> list[Case]:
    """One call per error path, from a typical case."""
    def changed(label, status, field=None, index=None, value=None, **kwargs):
        out = replace(case, label=label, status=status, **kwargs)
        if field is not None:
            array = getattr(out, field).copy()
            array[index] = value
            out = replace(out, **{field: array})
        return out

    bound = list(host.config.xc_max) if host.layout.state_names else []
    cases = [
        changed("error: out NULL", Status.NULL_POINTER, mode="null_output"),
        changed("error: config never initialized", Status.INVALID_PARAMETER,
                mode="unset_config"),
        changed("error: config corrupted", Status.CONFIG_CORRUPTED, mode="corrupted_config"),
        changed("error: state never reset", Status.STATE_NOT_RESET, tag=0),
        changed("error: NaN in the last reference entry", Status.NON_FINITE_INPUT, "ref", -1,
                math.nan),
        changed("error: dt beyond dt_max", Status.DT_OUT_OF_RANGE, dt=1.0),
        changed("error: heading out of range", Status.HEADING_OUT_OF_RANGE, "ref", 2, 2e5),
        changed("error: implausible last reference entry", Status.IMPLAUSIBLE_INPUT, "ref",
                -1, 1e30),
        changed("error: theta_e jump", Status.IMPLAUSIBLE_INPUT, "ref", 2,
                case.ref[2] + 1.5 * host.config.jump_max),
    ]
    if bound:
        cases.append(changed("error: stored state beyond its bound", Status.STATE_OUT_OF_RANGE,
                             "xc", -1, 2 * bound[-1]))
    return cases


def adversarial_cases(samples: dict[str, np.ndarray], host: FirmwareController,
                      saturating: float) -> list[Case]:
    """Every call ``make firmware`` counts (see the module doc): ``samples`` of the run
    (:func:`dcl_sym.studies.firmware.measurement_samples`), ``host`` the f64 step of the
    same controller on the host (to place the limits of the partial-integration cases),
    ``saturating`` the limit [N m] of the saturated cases."""
    typical = _typical(samples)
    cases = list(typical)
    if host.layout.integrators:
        cases += _limited(typical, host, saturating)
    else:
        cases += [replace(c, label="saturated", tau_max=(saturating, saturating))
                  for c in typical]
    cases += _headings(typical, float(host.config.q_max[2]))
    cases += _errors(typical[len(typical) // 2], host)
    return cases
