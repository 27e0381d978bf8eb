"""The paper's gains (Theorems 1-3) and the parameter vector ``p`` of its laws: the robot's
fields, then the gains.  Defaults are the paper's §5 values."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from ...core.params import RobotParams, check_fields

__all__ = ["Gains", "PARAM_NAMES", "param_vector"]


@dataclass(frozen=True)
class Gains:
    """Controller gains of the outer loop (Theorem 1) and inner loop (Theorems 2-3).

    Parameters
    ----------
    delta, k1, k2, k3, k4 : float
        Backstepping gains of eqs (6), (9), (10); all > 0 (Theorem 1).
    sigma1, sigma2 : float
        Reaching-law gains of eq. (12)/(14); > 0 (Theorem 2).
    c1, c2 : float
        Integral weights of the sliding surface (11); > 0 (Theorem 2).
    kappa : float
        Slope of the tanh boundary layer; > 0 (Theorem 2).
    mu : float
        Observer gain of eq. (15); > 0 (Theorem 3).

    Examples
    --------
    >>> from dataclasses import replace
    >>> from dcl_sym import Gains
    >>> Gains().mu
    2000.0
    >>> replace(Gains(), mu=500.0).mu
    500.0
    """

    delta: float = 1.0
    k1: float = 2.0
    k2: float = 2.0
    k3: float = 2.0
    k4: float = 3.0
    sigma1: float = 5.0
    sigma2: float = 5.0
    c1: float = 4.0
    c2: float = 4.0
    kappa: float = 10.0
    mu: float = 2000.0

    def __post_init__(self) -> None:
        thm = {
            "delta": "Theorem 1",
            "k1": "Theorem 1",
            "k2": "Theorem 1",
            "k3": "Theorem 1",
            "k4": "Theorem 1",
            "sigma1": "Theorem 2",
            "sigma2": "Theorem 2",
            "c1": "Theorem 2",
            "c2": "Theorem 2",
            "kappa": "Theorem 2",
            "mu": "Theorem 3",
        }
        check_fields(self, thm)


#: Order of the parameter vector ``p`` used by every compiled function.
PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in fields(RobotParams)) + tuple(
    f.name for f in fields(Gains)
)


def param_vector(robot: RobotParams | None = None, gains: Gains | None = None) -> np.ndarray:
    """The parameter vector ``p`` in the order of :data:`PARAM_NAMES`.

    Parameters
    ----------
    robot : RobotParams or None
        The robot's physical parameters (SI units: kg, kg·m², m); None: the defaults.
    gains : Gains or None
        The paper controller's gains; None: the defaults.

    Returns
    -------
    numpy.ndarray, shape (16,)
        The robot's fields (m [kg], I [kg·m²], R [m], r [m], d [m]), then the gains
        (delta, k1, ..., mu), as floats.

    Examples
    --------
    >>> from dcl_sym import PARAM_NAMES, RobotParams, param_vector
    >>> p = param_vector(RobotParams(d=0.0))
    >>> len(p) == len(PARAM_NAMES), float(dict(zip(PARAM_NAMES, p))["d"])
    (True, 0.0)
    """
    values = {**asdict(robot or RobotParams()), **asdict(gains or Gains())}
    return np.array([values[name] for name in PARAM_NAMES], dtype=float)
