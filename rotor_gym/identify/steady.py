"""The initial guess of a fit: steady-state friction points and the law (13) fitted to them.

On a plateau of steady slip (constant input, both discs at one constant speed ``w``) the
lower disc of (12) is in equilibrium, ``k_theta x1 = Tfl(w)``: the measured twist gives
the friction at the measured speed, with no dynamics involved. :func:`steady_points`
finds those plateaus in a record (the end of each hold of a staircase where the speed is
constant), :func:`fit_friction_curve` fits (13) to the points.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from rotor_gym.friction import friction_torque
from rotor_gym.identify.data import Experiment
from rotor_gym.params import RotorParams

__all__ = [
    "FRICTION_FIELDS",
    "SETTLE_FRACTION",
    "SPEED_RTOL",
    "SteadyPoints",
    "fit_friction_curve",
    "steady_points",
]

F64 = NDArray[np.float64]

#: The fields of the lower-disc friction law (13), in the order of
#: :class:`~rotor_gym.friction.StribeckCoefficients`.
FRICTION_FIELDS = ("Tsl", "T1", "T2", "w1", "w2", "bl")
#: Fraction of a hold at its end that must be steady to give a point.
SETTLE_FRACTION = 0.4
#: Relative spread allowed between the speeds of the quarters of a plateau.
SPEED_RTOL = 0.05
#: Shortest steady window [s].
MIN_WINDOW = 1.0


@dataclass(frozen=True)
class SteadyPoints:
    """Steady-state friction points of a record.

    Attributes
    ----------
    speed : ndarray, shape (P,)
        Mean lower-disc speed of each plateau [rad/s] (from the encoder).
    torque : ndarray, shape (P,)
        ``k_theta`` times the mean measured twist there [Nm]: ``Tfl(speed)``.
    window : ndarray, shape (P, 2)
        First and last sample of each plateau's window.
    """

    speed: F64
    torque: F64
    window: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.speed.size)


def _holds(u: F64) -> list[tuple[int, int]]:
    """``[a, b)`` ranges of constant input."""
    cut = np.concatenate(([0], np.flatnonzero(np.diff(u) != 0.0) + 1, [u.size]))
    return [(int(a), int(b)) for a, b in itertools.pairwise(cut)]


def steady_points(exp: Experiment, k_theta: float) -> SteadyPoints:
    """The plateaus of steady slip of a record and their friction points.

    For every hold of constant input, the window of its last :data:`SETTLE_FRACTION`
    (at least :data:`MIN_WINDOW` seconds) is a plateau when the lower disc slips
    throughout at one speed: the mean speeds of the window's four quarters (encoder
    differences) agree with the window's mean to :data:`SPEED_RTOL` plus two encoder
    steps (or three times the noise, :attr:`Experiment.noise`), the upper disc turns at
    the same speed (constant twist), the disc moves by at least four encoder steps and
    never turns back by more than two. The point is ``(mean speed, k_theta * mean twist)``.
    """
    res = max(exp.resolution, 3.0 * exp.noise)
    dt = exp.dt
    tw = exp.twist
    speed, torque, window = [], [], []
    for a, b in _holds(exp.u):
        k0 = b - max(round(SETTLE_FRACTION * (b - a)), 1)
        if (b - 1 - k0) * dt < MIN_WINDOW or k0 < a:
            continue
        edges = np.linspace(k0, b - 1, 5).round().astype(int)
        span = (edges[-1] - edges[0]) * dt
        dl = exp.theta_l[edges[-1]] - exp.theta_l[edges[0]]
        du = exp.theta_u[edges[-1]] - exp.theta_u[edges[0]]
        w = dl / span
        if abs(dl) < 4.0 * max(res, 1e-12):
            continue
        quarter = np.diff(exp.theta_l[edges]) / (np.diff(edges) * dt)
        tol = SPEED_RTOL * abs(w) + 2.0 * res / (np.diff(edges).min() * dt)
        if np.abs(quarter - w).max() > tol or abs(du / span - w) > tol:
            continue
        if np.any(np.sign(w) * np.diff(exp.theta_l[k0:b]) < -2.0 * res):
            continue  # a reversal beyond the measurement's resolution: not one plateau
        speed.append(w)
        torque.append(k_theta * float(tw[k0:b].mean()))
        window.append((k0, b - 1))
    return SteadyPoints(
        np.array(speed, dtype=np.float64),
        np.array(torque, dtype=np.float64),
        np.array(window, dtype=np.int64).reshape(-1, 2),
    )


#: Weight of the pull towards the initial value in :func:`fit_friction_curve`, relative
#: to a torque error of ``Tsl``: it only decides what the points leave open.
PRIOR_WEIGHT = 1e-3


def fit_friction_curve(
    points: SteadyPoints,
    initial: RotorParams,
    fields: Sequence[str] = FRICTION_FIELDS,
) -> RotorParams:
    """Fit the law (13) to steady-state friction points: the initial guess of a fit.

    The ``fields`` (friction fields of ``initial``) are fitted to ``|torque|`` against
    ``|speed|`` (the law is odd) by bounded least squares, with a weak pull
    (:data:`PRIOR_WEIGHT`) towards ``initial`` that settles the combinations the points do
    not determine (a staircase has no steady plateau in the stick-slip band). Rates and
    levels stay >= 0. Returns ``initial`` unchanged without points or fields.
    """
    names = [f for f in FRICTION_FIELDS if f in fields]
    if len(points) == 0 or not names:
        return initial
    w = np.abs(points.speed)
    torque = np.abs(points.torque)
    p0 = np.array([getattr(initial, f) for f in names])
    tsl = max(initial.Tsl, 1e-6)
    torques = ("Tsl", "T1", "T2", "bl")
    scale = np.array(
        [max(abs(v), 0.1 * tsl if f in torques else 1e-3) for f, v in zip(names, p0, strict=True)]
    )
    lower = np.array([-np.inf if f in ("T1", "T2") else 0.0 for f in names])

    def params(z: F64) -> RotorParams:
        return initial.replace(**{f: float(v) for f, v in zip(names, p0 + scale * z, strict=True)})

    def fun(z: F64) -> F64:
        try:
            model = friction_torque(w, params(z))
        except ValueError:
            return np.full(w.size + z.size, 1e3)
        return np.concatenate(((np.asarray(model) - torque) / tsl, PRIOR_WEIGHT * z))

    lo = (lower - p0) / scale
    z0 = np.zeros(len(names))
    z0 = np.maximum(z0, lo + 1e-12)
    sol = least_squares(fun, z0, bounds=(lo, np.inf), x_scale="jac", method="trf")
    try:
        return params(sol.x)
    except ValueError:
        return initial
