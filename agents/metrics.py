"""Stick-slip metrics: small pure functions over sampled trajectories.

All functions take plain arrays (time ``t`` [s], lower-disc speed ``x3`` [rad/s],
voltage ``u`` [V], rewards), validate them and return a float, so they can be checked on
constructed trajectories. "After the transient" means the samples with
``t >= t_transient``.

A sample counts as *stuck* when ``x3 == 0.0`` exactly: the simulator of
:mod:`rotor_gym.simulation` holds the lower disc at exactly zero speed while it sticks, and
a slipping disc essentially never has an exactly zero speed at a sampling instant.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotor_gym.validation import real_number

__all__ = [
    "after_transient",
    "effort_rms",
    "episode_return",
    "peak_to_peak",
    "stuck_fraction",
    "tracking_rms",
]


def _vector(name: str, values: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (contains NaN or inf)")
    return arr


def after_transient(t: ArrayLike, t_transient: float) -> NDArray[np.bool_]:
    """Boolean mask of the samples with ``t >= t_transient``.

    Raises
    ------
    ValueError
        If ``t`` is not a finite, non-decreasing 1-D array, ``t_transient`` is not finite,
        or no sample lies after the transient.
    """
    tt = _vector("t", t)
    if np.any(np.diff(tt) < 0.0):
        raise ValueError("t must be non-decreasing")
    t0 = real_number("t_transient", t_transient)
    mask = tt >= t0
    if not np.any(mask):
        raise ValueError(
            f"no samples after the transient: t_transient = {t_transient} s > last time {tt[-1]} s"
        )
    return mask


def _window(t: ArrayLike, x: ArrayLike, t_transient: float, name: str) -> NDArray[np.float64]:
    xx = _vector(name, x)
    mask = after_transient(t, t_transient)
    if xx.shape != mask.shape:
        raise ValueError(f"{name} and t must have the same length, got {xx.size} and {mask.size}")
    return xx[mask]


def stuck_fraction(t: ArrayLike, x3: ArrayLike, t_transient: float = 0.0) -> float:
    """Fraction of the samples after the transient at which the lower disc sticks
    (``x3 == 0.0`` exactly), in ``[0, 1]``."""
    w = _window(t, x3, t_transient, "x3")
    return float(np.count_nonzero(w == 0.0)) / w.size


def tracking_rms(t: ArrayLike, x3: ArrayLike, omega_ref: float, t_transient: float = 0.0) -> float:
    """Root mean square of ``x3 - omega_ref`` after the transient [rad/s]."""
    w_ref = real_number("omega_ref", omega_ref)
    w = _window(t, x3, t_transient, "x3")
    return float(np.sqrt(np.mean((w - w_ref) ** 2)))


def peak_to_peak(t: ArrayLike, x3: ArrayLike, t_transient: float = 0.0) -> float:
    """``max(x3) - min(x3)`` after the transient [rad/s]: the limit-cycle amplitude."""
    w = _window(t, x3, t_transient, "x3")
    return float(np.max(w) - np.min(w))


def effort_rms(u: ArrayLike) -> float:
    """Root mean square of the applied voltage over the episode [V]."""
    uu = _vector("u", u)
    return float(np.sqrt(np.mean(uu * uu)))


def episode_return(rewards: ArrayLike) -> float:
    """Undiscounted sum of the rewards of one episode."""
    return float(np.sum(_vector("rewards", rewards)))
