"""The oracle: the true state as the estimate (the upper bound of every comparison).

It is fed ``info["state"]`` of ``RotorFriction-v0`` and returns it unchanged, so its
estimation error is exactly zero and a controller fed by it shows what perfect state
knowledge buys. It is not implementable on the hardware (the speeds are not measured).
The initial estimate ``x0_hat`` is ignored (the oracle knows ``x(0)``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.rotor.estimator import check_batch_signal, check_dt, check_state

__all__ = ["OracleEstimator"]


class OracleEstimator:
    """Returns the true state it is fed (measurement kind ``"state"``).

    Parameters
    ----------
    dt : float
        Sampling period [s] (only recorded, for the :class:`~observers.rotor.estimator.Estimator`
        interface).
    """

    name = "oracle"
    measurement = "state"

    def __init__(self, dt: float = 0.01) -> None:
        self.dt = check_dt(dt)
        self._x = np.zeros(3)

    @property
    def x_hat(self) -> NDArray[np.float64]:
        """Current estimate (a copy)."""
        return self._x.copy()

    def reset(self, x0_hat: ArrayLike, first_measurement: ArrayLike) -> NDArray[np.float64]:
        """The true state at ``t_0`` (``x0_hat`` fixes only the batch shape)."""
        x = check_state(x0_hat)
        self._x = check_batch_signal(first_measurement, "first_measurement", x.shape[:-1], 3)
        return self._x.copy()

    def update(self, u: ArrayLike, measurement: ArrayLike) -> NDArray[np.float64]:
        """The true state at ``t_k + dt``; ``u`` is only checked."""
        batch = self._x.shape[:-1]
        check_batch_signal(u, "u", batch, 1)
        self._x = check_batch_signal(measurement, "measurement", batch, 3).copy()
        return self._x.copy()
