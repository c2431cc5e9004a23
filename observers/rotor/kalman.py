"""An extended Kalman filter on a *smoothed* friction model (comparison observer).

The EKF needs a differentiable model, so its friction law is the law (13) with the
set-valued ``sign`` replaced by ``tanh(x3/epsilon)`` (the magnitude and its slope are
:func:`rotor_gym.friction.stribeck_magnitude` and ``stribeck_magnitude_slope``)::

    Tfl_eps(v) = (Tsl + T1 tanh(w1|v|/2) + T2 tanh(w2|v|/2)) tanh(v/epsilon) + bl v.

Smoothing is legitimate *here*: it is the comparison observer's model, not the plant
(``RotorFriction-v0`` keeps the exact set-valued law, with exact stick). It is also the
EKF's limitation: ``Tfl_eps`` has no stick, it creeps with ``x3 ~ epsilon
artanh(k_theta x1/Tsl)`` where the plant is at rest exactly, and its slope
``Tsl/epsilon`` near zero is stiff, so the estimate converges only to a residual that
the smoothing induces (it shrinks with ``epsilon``; the SPR observer has none).

Continuous-discrete EKF, batch-friendly: the prediction integrates the model and its
variational equation ``Phi' = J(x) Phi`` with ``substeps`` classical RK4 steps per period
(``u`` held), ``P^- = Phi P Phi^T + Qd`` with ``Qd = diag(process_std**2) dt``; the
update uses ``y = x1`` with variance ``meas_std**2`` (Joseph form).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.rotor.estimator import (
    check_batch_signal,
    check_dt,
    check_params,
    check_state,
)
from rotor_gym.friction import stribeck_magnitude, stribeck_magnitude_slope
from rotor_gym.params import DEFAULT_PARAMS, RotorParams
from rotor_gym.validation import real_number

__all__ = ["SmoothedFrictionEKF", "smoothed_friction", "smoothed_friction_slope"]


def smoothed_friction(
    v: ArrayLike, params: RotorParams = DEFAULT_PARAMS, epsilon: float = 0.05
) -> NDArray[np.float64]:
    """``Tfl_eps(v)``: the law (13) with ``sign(v)`` replaced by ``tanh(v/epsilon)`` [Nm]."""
    vv = np.asarray(v, dtype=np.float64)
    return np.asarray(stribeck_magnitude(vv, params) * np.tanh(vv / epsilon) + params.bl * vv)


def smoothed_friction_slope(
    v: ArrayLike, params: RotorParams = DEFAULT_PARAMS, epsilon: float = 0.05
) -> NDArray[np.float64]:
    """``d Tfl_eps / dv`` (continuous: the ``|v|`` kink of the magnitude is multiplied by
    ``tanh(v/epsilon)``, which vanishes at 0)."""
    vv = np.asarray(v, dtype=np.float64)
    mag = stribeck_magnitude(vv, params)
    dmag = stribeck_magnitude_slope(vv, params)
    s = np.tanh(vv / epsilon)
    return np.asarray(dmag * np.abs(s) + mag * (1.0 - s * s) / epsilon + params.bl)


def _stds(name: str, value: float | ArrayLike) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {value!r}") from None
    if arr.size == 1:
        arr = np.full(3, float(arr[0]))
    if arr.size != 3 or not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ValueError(f"{name} must be 3 finite numbers >= 0, got {value!r}")
    return arr


class SmoothedFrictionEKF:
    """Extended Kalman filter on the smoothed-friction rotor (see the module docstring).

    Parameters
    ----------
    params : RotorParams
        The filter's model.
    dt : float
        Sampling period [s].
    epsilon : float
        Smoothing speed of ``tanh(x3/epsilon)`` [rad/s].
    substeps : int
        RK4 steps per period. The smoothed law is stiff near ``x3 = 0`` (slope
        ``Tsl/(epsilon Jl)`` [1/s]); ``h = dt/substeps`` must keep ``h`` times it below
        RK4's stability limit 2.78 (checked).
    process_std : float or sequence of 3 float
        Process-noise standard deviations on ``(x1', x2', x3')`` (continuous spectral
        densities ``std**2``). Default: ``(1e-3, 0.1, Tsl/Jl)``, i.e. model error mostly
        in the lower disc's friction.
    meas_std : float
        Standard deviation of the noise on ``y`` [rad] assumed by the filter.
    P0 : float or sequence of 3 float
        Initial standard deviations of the estimate (default 3 per state: the paper's
        ``x_hat(0) = (3, 3, 3)`` against ``x(0) = 0``).

    Raises
    ------
    ValueError
        On bad parameters or a step that RK4 cannot integrate stably.
    """

    name = "ekf"
    measurement = "y"

    def __init__(
        self,
        params: RotorParams = DEFAULT_PARAMS,
        dt: float = 0.01,
        *,
        epsilon: float = 0.05,
        substeps: int = 10,
        process_std: float | ArrayLike | None = None,
        meas_std: float = 1e-3,
        P0: float | ArrayLike = 3.0,
    ) -> None:
        p = check_params(params)
        self.params = p
        self.dt = check_dt(dt)
        self.epsilon = real_number("epsilon", epsilon, positive=True)
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)):
            raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.substeps = int(substeps)
        self.h = self.dt / self.substeps
        stiff = (p.Tsl + max(p.T1, 0.0) + max(p.T2, 0.0)) / (self.epsilon * p.Jl)
        if self.h * stiff > 2.5:
            raise ValueError(
                f"h = dt/substeps = {self.h:.3g} s is too large for the smoothed friction "
                f"(stiffness {stiff:.3g} 1/s): RK4 needs h*stiffness < 2.78; use substeps >= "
                f"{math.ceil(self.dt * stiff / 2.5)}"
            )
        if process_std is None:
            process_std = (1e-3, 0.1, p.Tsl / p.Jl)
        self.process_std = _stds("process_std", process_std)
        self.meas_std = real_number("meas_std", meas_std, positive=True)
        self.P0_std = _stds("P0", P0)
        self.Qd = np.diag(self.process_std**2) * self.dt
        self._a21 = -p.k_theta / p.Ju
        self._a22 = -p.bup / p.Ju
        self._b2 = p.km / p.Ju
        self._a31 = p.k_theta / p.Jl
        self._inv_jl = 1.0 / p.Jl
        self._x = np.zeros(3)
        self._P = np.diag(self.P0_std**2)

    @property
    def x_hat(self) -> NDArray[np.float64]:
        """Current estimate (a copy)."""
        return self._x.copy()

    @property
    def covariance(self) -> NDArray[np.float64]:
        """Current error covariance ``P`` (a copy), shape ``(..., 3, 3)``."""
        return self._P.copy()

    def rhs(self, x: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Smoothed model ``f(x, u)``, ``x`` of shape ``(..., 3)``, ``u`` of shape ``(...)``."""
        f = np.empty_like(x)
        f[..., 0] = x[..., 1] - x[..., 2]
        f[..., 1] = self._b2 * u + self._a21 * x[..., 0] + self._a22 * x[..., 1]
        f[..., 2] = self._a31 * x[..., 0] - self._inv_jl * smoothed_friction(
            x[..., 2], self.params, self.epsilon
        )
        return f

    def _jac_times(self, x: NDArray[np.float64], Phi: NDArray[np.float64]) -> NDArray[np.float64]:
        """``J(x) Phi`` for ``Phi`` of shape ``(..., 3, 3)``."""
        s = smoothed_friction_slope(x[..., 2], self.params, self.epsilon)
        out = np.empty_like(Phi)
        out[..., 0, :] = Phi[..., 1, :] - Phi[..., 2, :]
        out[..., 1, :] = self._a21 * Phi[..., 0, :] + self._a22 * Phi[..., 1, :]
        out[..., 2, :] = (
            self._a31 * Phi[..., 0, :] - (self._inv_jl * s)[..., None] * Phi[..., 2, :]
        )
        return out

    def reset(self, x0_hat: ArrayLike, first_measurement: ArrayLike) -> NDArray[np.float64]:
        """Restart at ``x0_hat`` with covariance ``diag(P0**2)``; then correct with
        ``y(t_0)`` (a measurement update at ``t_0``)."""
        x = check_state(x0_hat)
        y0 = check_batch_signal(first_measurement, "first_measurement", x.shape[:-1], 1)
        self._x, self._P = self._start(x, y0[..., 0])
        return self._x.copy()

    def restart(self, index: ArrayLike, x0_hat: ArrayLike, first_measurement: ArrayLike) -> None:
        """Restart the filters ``index`` of a batch ``(N, 3)`` as :meth:`reset` would
        start them, leaving the others unchanged (one filter per episode of a vector env).

        Parameters
        ----------
        index : array_like of int, shape (k,)
            Rows of the batch.
        x0_hat : array_like, shape (k, 3)
            Their initial estimates.
        first_measurement : array_like, shape (k, 1) or (k,)
            Their measurements ``y(t_0)``.

        Raises
        ------
        ValueError
            On a batch that is not ``(N, 3)``, bad rows, shapes or values (nothing changed).
        """
        if self._x.ndim != 2:
            raise ValueError(f"restart needs a batch of shape (N, 3), have {self._x.shape}")
        n = self._x.shape[0]
        try:
            idx = np.asarray(index, dtype=np.intp).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"index must be integers, got {index!r}") from None
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise ValueError(f"index must lie in [0, {n}), got {idx.tolist()}")
        x = check_state(x0_hat)
        if x.shape != (idx.size, 3):
            raise ValueError(f"x0_hat must have shape ({idx.size}, 3), got {x.shape}")
        y0 = check_batch_signal(first_measurement, "first_measurement", (idx.size,), 1)
        x_new, P_new = self._start(x, y0[..., 0])
        self._x[idx] = x_new
        self._P[idx] = P_new

    def _start(
        self, x: NDArray[np.float64], y: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Initial estimate and covariance at ``t_0``: ``diag(P0**2)``, corrected by ``y``."""
        P = np.broadcast_to(np.diag(self.P0_std**2), (*x.shape[:-1], 3, 3)).copy()
        return self._corrected(x, P, y)

    def _corrected(
        self, x: NDArray[np.float64], P: NDArray[np.float64], y: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Measurement update of ``(x, P)`` with ``y``."""
        S = P[..., 0, 0] + self.meas_std**2
        Kg = P[..., :, 0] / S[..., None]  # (..., 3)
        innov = y - x[..., 0]
        x = x + Kg * innov[..., None]
        # Joseph form: (I - K C) P (I - K C)^T + K R K^T, C = e1
        IKC = np.broadcast_to(np.eye(3), P.shape).copy()
        IKC[..., :, 0] -= Kg
        P = IKC @ P @ np.swapaxes(IKC, -1, -2) + (self.meas_std**2) * (
            Kg[..., :, None] * Kg[..., None, :]
        )
        return x, 0.5 * (P + np.swapaxes(P, -1, -2))

    def update(self, u: ArrayLike, measurement: ArrayLike) -> NDArray[np.float64]:
        """Predict over ``dt`` (RK4 on the model and ``Phi``), correct with ``y``."""
        batch = self._x.shape[:-1]
        u_ = check_batch_signal(u, "u", batch, 1)[..., 0]
        y_ = check_batch_signal(measurement, "measurement", batch, 1)[..., 0]
        x = self._x
        Phi = np.broadcast_to(np.eye(3), (*batch, 3, 3)).copy()
        h = self.h
        for _ in range(self.substeps):
            k1 = self.rhs(x, u_)
            K1 = self._jac_times(x, Phi)
            x2 = x + 0.5 * h * k1
            k2 = self.rhs(x2, u_)
            K2 = self._jac_times(x2, Phi + 0.5 * h * K1)
            x3 = x + 0.5 * h * k2
            k3 = self.rhs(x3, u_)
            K3 = self._jac_times(x3, Phi + 0.5 * h * K2)
            x4 = x + h * k3
            k4 = self.rhs(x4, u_)
            K4 = self._jac_times(x4, Phi + h * K3)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            Phi = Phi + (h / 6.0) * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
        P = Phi @ self._P @ np.swapaxes(Phi, -1, -2) + self.Qd
        self._x, self._P = self._corrected(x, P, y_)
        return self._x.copy()
