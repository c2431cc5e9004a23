"""Speeds by numerical differentiation of the encoder angles plus a low-pass filter.

What the paper calls the *measured* speeds (section IV: "the angular velocities of both
discs can be obtained by numerical differentiation of the angular positions and
filtering the resulting signals using a low-pass filter"). Given the encoder angles
``theta_u, theta_l`` of the env's ``observe_encoders=True`` observation ``(y, theta_u,
theta_l)``:

* ``x1_hat = y`` (the measured twist itself);
* ``x2_hat, x3_hat`` = a digital Butterworth low-pass filter (``scipy.signal.butter``,
  second-order sections) applied to the backward differences
  ``(theta(t_k) - theta(t_{k-1}))/dt``.

No model is used, so there is no model error, but the estimate lags: on a speed ramp
``x' = a`` the backward difference is exact at the midpoint of the period and the filter
delays a ramp by its DC group delay, so the steady error is exactly ``a * lag`` with
``lag = dt * (1/2 + tau_0)`` (``tau_0`` the filter's group delay at zero frequency, in
samples; :attr:`NumDiffEstimator.lag`). At stick/slip transitions ``x3'`` jumps and the
lag shows as error spikes; encoder quantization ``q`` adds a difference-quotient quantum
``q/dt`` that the filter averages.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from observers.rotor.estimator import check_batch_signal, check_dt, check_state

__all__ = ["NumDiffEstimator"]


class NumDiffEstimator:
    """Backward differences of both encoder angles, Butterworth-filtered (module docstring).

    Parameters
    ----------
    dt : float
        Sampling period [s].
    cutoff_hz : float
        Cut-off frequency of the low-pass filter [Hz], ``0 < cutoff_hz < 1/(2 dt)``.
    order : int
        Butterworth order, 1 to 8.

    Raises
    ------
    ValueError
        On a bad ``dt``, cut-off or order.
    """

    name = "numdiff"
    measurement = "encoders"

    def __init__(self, dt: float = 0.01, *, cutoff_hz: float = 10.0, order: int = 2) -> None:
        self.dt = check_dt(dt)
        try:
            fc = float(cutoff_hz)
        except (TypeError, ValueError):
            raise ValueError(f"cutoff_hz must be a number, got {cutoff_hz!r}") from None
        nyq = 0.5 / self.dt
        if not (math.isfinite(fc) and 0.0 < fc < nyq):
            raise ValueError(f"cutoff_hz must be in (0, {nyq:g}) Hz (Nyquist), got {cutoff_hz!r}")
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
            raise ValueError(f"order must be an integer, got {order!r}")
        if not 1 <= int(order) <= 8:
            raise ValueError(f"order must be in 1..8, got {order}")
        self.cutoff_hz = fc
        self.order = int(order)
        self.sos = np.asarray(
            signal.butter(self.order, fc, btype="low", fs=1.0 / self.dt, output="sos"),
            dtype=np.float64,
        )
        self._zi_unit = np.asarray(signal.sosfilt_zi(self.sos), dtype=np.float64)  # (S, 2)
        b, a = signal.sos2tf(self.sos)
        _, gd = signal.group_delay((b, a), w=[1e-9])
        #: Delay [s] of a ramp through difference + filter: ``dt * (1/2 + tau_0)``.
        self.lag = float(self.dt * (0.5 + gd[0]))
        self._x = np.zeros(3)
        self._theta = np.zeros(2)
        self._z = np.zeros((2, *self._zi_unit.shape))

    @property
    def x_hat(self) -> NDArray[np.float64]:
        """Current estimate (a copy)."""
        return self._x.copy()

    def reset(self, x0_hat: ArrayLike, first_measurement: ArrayLike) -> NDArray[np.float64]:
        """Start from the encoder sample ``(y, theta_u, theta_l)`` at ``t_0``.

        ``x1_hat = y``; the filter starts in steady state at the speeds of ``x0_hat``
        (so a wrong initial speed estimate decays with the filter's time constant).
        """
        x = check_state(x0_hat)
        m = check_batch_signal(first_measurement, "first_measurement", x.shape[:-1], 3)
        self._theta = m[..., 1:].copy()
        # DF-II transposed states in steady state: input v gives output v (unit DC gain)
        self._z = x[..., 1:, None, None] * self._zi_unit  # (..., 2, S, 2)
        x[..., 0] = m[..., 0]
        self._x = x
        return self._x.copy()

    def update(self, u: ArrayLike, measurement: ArrayLike) -> NDArray[np.float64]:
        """Difference the new encoder sample and filter; ``u`` is only checked."""
        batch = self._x.shape[:-1]
        check_batch_signal(u, "u", batch, 1)
        m = check_batch_signal(measurement, "measurement", batch, 3)
        theta = m[..., 1:]
        v = (theta - self._theta) / self.dt  # (..., 2)
        z = self._z.copy()
        for i, (b0, b1, b2, _, a1, a2) in enumerate(self.sos):
            out = b0 * v + z[..., i, 0]
            z[..., i, 0] = b1 * v - a1 * out + z[..., i, 1]
            z[..., i, 1] = b2 * v - a2 * out
            v = out
        self._z = z
        self._theta = theta.copy()
        x = np.empty((*batch, 3))
        x[..., 0] = m[..., 0]
        x[..., 1:] = v
        self._x = x
        return self._x.copy()
