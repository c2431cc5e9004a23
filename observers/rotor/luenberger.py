"""A linear Luenberger observer that ignores the friction of the lower disc.

The comparison observer of the ablation: the rotor (12) *without* the friction torque
``Tfl`` of the lower disc (optionally keeping its viscous part ``bl x3``), a linear
model ``x' = A0 x + B u``, ``y = C x``, discretised exactly with the zero-order hold
(``Ad = exp(A0 dt)``, ``Bd = int_0^dt exp(A0 s) ds B``, the input is piecewise constant)
and run as a *current* estimator::

    x^-_{k+1} = Ad x_k + Bd u_k,              x_{k+1} = x^-_{k+1} + L (y_{k+1} - C x^-_{k+1}).

The gain ``L`` is computed, never typed in: by discrete pole placement of the error
matrix ``(I - L C) Ad`` (poles ``exp(p dt)`` for continuous-time poles ``p``; by default
the eigenvalues of the SPR observer's linear error dynamics ``A~ - L_spr C``, so the two
observers differ only in the friction model) or as the steady-state Kalman gain of the
discretised model (``design="kalman"``, Van Loan discretisation of the process noise).

Why it cannot converge on the rotor: the plant has the friction the model lacks, so the
error ``e = x - x_hat`` obeys ``e_{k+1} = (I - L C) Ad e_k - (I - L C) d_k`` with
``d_k = int_0^dt exp(A0 (dt - s)) G Tfl(x3(t_k + s)) ds`` (``G = (0, 0, 1/Jl)``). The
friction torque never vanishes for long (``|Tfl| >= Tsl``-ish while slipping, up to
``Tsl`` while stuck), so ``e`` is driven forever: it stays bounded (the error matrix is
Schur) by ``max |Tfl|`` times a computable gain (:meth:`residual_bound`)
but does not go to zero.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray
from scipy.signal import cont2discrete, place_poles

from observers.rotor.estimator import (
    check_batch_signal,
    check_dt,
    check_params,
    check_state,
)
from rotor_gym.lure import lure_matrices
from rotor_gym.params import DEFAULT_PARAMS, RotorParams

__all__ = ["LuenbergerObserver", "frictionless_model", "zoh"]

Design = Literal["place", "kalman"]


def frictionless_model(
    params: RotorParams = DEFAULT_PARAMS, *, include_viscous: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(A0, B, C)`` of the rotor (12) with the lower-disc friction removed.

    Parameters
    ----------
    params : RotorParams
        Model parameters.
    include_viscous : bool
        Keep the viscous part ``bl x3`` of the friction law (13) (default: drop ``Tfl``
        entirely).

    Returns
    -------
    A0 : ndarray, shape (3, 3)
    B : ndarray, shape (3, 1)
    C : ndarray, shape (1, 3)
    """
    p = check_params(params)
    mats = lure_matrices(p)
    A0 = mats.A.copy()
    if include_viscous:
        A0[2, 2] -= p.bl / p.Jl
    return A0, mats.B.copy(), mats.C.copy()


def zoh(A: ArrayLike, B: ArrayLike, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact zero-order-hold discretisation ``(Ad, Bd)`` (``scipy.signal.cont2discrete``).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    dt : float
        Sampling period, ``> 0``.

    Returns
    -------
    Ad : ndarray, shape (n, n)
        ``exp(A dt)``.
    Bd : ndarray, shape (n, m)
        ``int_0^dt exp(A s) ds B``.
    """
    A_ = np.asarray(A, dtype=np.float64)
    B_ = np.asarray(B, dtype=np.float64)
    C0 = np.zeros((1, A_.shape[0]))
    D0 = np.zeros((1, B_.shape[1]))
    Ad, Bd, _, _, _ = cont2discrete((A_, B_, C0, D0), check_dt(dt), method="zoh")
    return np.asarray(Ad, dtype=np.float64), np.asarray(Bd, dtype=np.float64)


def _van_loan(A: NDArray[np.float64], Qc: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
    """``Qd = int_0^dt exp(A s) Qc exp(A s)^T ds`` (Van Loan's method)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = Qc
    M[n:, n:] = A.T
    E = sla.expm(M * dt)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    return 0.5 * (Qd + Qd.T)


def _spr_poles(params: RotorParams) -> NDArray[np.complex128]:
    """Eigenvalues of the SPR observer's linear error dynamics ``A~ - L C``."""
    from observers.rotor.model import rotor_design, rotor_lure_system

    system = rotor_lure_system(params)
    design = rotor_design(params)
    return np.linalg.eigvals(system.A - design.L @ system.C).astype(np.complex128)


def _vector(name: str, value: ArrayLike, size: int, positive: bool) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {value!r}") from None
    if arr.size == 1:
        arr = np.full(size, float(arr[0]))
    if arr.size != size or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {size} finite numbers, got {value!r}")
    if positive and np.any(arr < 0.0):
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return arr


class LuenbergerObserver:
    """Linear current estimator on the frictionless rotor model (see the module docstring).

    Parameters
    ----------
    params : RotorParams
        The observer's model.
    dt : float
        Sampling period [s] (the ZOH discretisation step).
    design : {"place", "kalman"}
        Discrete pole placement (default) or steady-state Kalman gain.
    poles : sequence of float or complex, optional
        Continuous-time error poles ``p`` [1/s] for ``design="place"`` (3 values with
        negative real parts, complex ones in conjugate pairs; a complex pole is given as a
        Python ``complex`` or as a ``[re, im]`` pair). Default: the eigenvalues of the SPR
        design's ``A~ - L C`` (:func:`observers.rotor_design`).
    process_std : float or sequence of 3 float
        ``design="kalman"``: standard deviations of white process noise on
        ``(x1', x2', x3')`` (continuous-time spectral densities ``std**2``). The default
        puts the unmodelled friction on the lower disc: ``(0, 0.1, Tsl/Jl)``.
    meas_std : float
        ``design="kalman"``: standard deviation of the measurement noise on ``y`` [rad].
    include_viscous : bool
        Keep the viscous friction ``bl x3`` in the model.

    Raises
    ------
    ValueError
        On bad parameters, poles that are not in the open left half plane or not closed
        under conjugation, or a failed design.
    """

    name = "luenberger"
    measurement = "y"

    def __init__(
        self,
        params: RotorParams = DEFAULT_PARAMS,
        dt: float = 0.01,
        *,
        design: Design = "place",
        poles: Sequence[Any] | NDArray[Any] | None = None,
        process_std: float | ArrayLike | None = None,
        meas_std: float = 1e-3,
        include_viscous: bool = False,
    ) -> None:
        self.params = check_params(params)
        self.dt = check_dt(dt)
        if design not in ("place", "kalman"):
            raise ValueError(f"design must be 'place' or 'kalman', got {design!r}")
        self.design = design
        self.include_viscous = bool(include_viscous)
        A0, B, C = frictionless_model(self.params, include_viscous=self.include_viscous)
        self.A0, self.B, self.C = A0, B, C
        self.Ad, self.Bd = zoh(A0, B, self.dt)
        if design == "place":
            p = self._poles(poles)
            zp = np.exp(p * self.dt)
            # eig((I - L C) Ad) = eig(Ad - L (C Ad)): place the poles of (Ad^T, (C Ad)^T)
            res = place_poles(self.Ad.T, (C @ self.Ad).T, zp)
            self.L = np.asarray(res.gain_matrix, dtype=np.float64).T.reshape(3, 1)
            self.poles = p
        else:
            if poles is not None:
                raise ValueError("poles are only used with design='place'")
            if process_std is None:
                process_std = (0.0, 0.1, self.params.Tsl / self.params.Jl)
            q = _vector("process_std", process_std, 3, positive=True)
            r = float(meas_std)
            if not (np.isfinite(r) and r > 0.0):
                raise ValueError(f"meas_std must be finite and > 0, got {meas_std!r}")
            Qd = _van_loan(A0, np.diag(q**2), self.dt) + 1e-15 * np.eye(3)
            Pm = sla.solve_discrete_are(self.Ad.T, C.T, Qd, np.array([[r * r]]))
            S = C @ Pm @ C.T + r * r
            self.L = (Pm @ C.T) / S
            self.poles = np.log(np.linalg.eigvals(self.error_matrix).astype(np.complex128))
            self.poles = self.poles / self.dt
        rho = float(np.max(np.abs(np.linalg.eigvals(self.error_matrix))))
        if not rho < 1.0:
            raise ValueError(f"observer design is not stable (spectral radius {rho:.6g})")
        self.spectral_radius = rho
        self._x = np.zeros(3)
        self._Ad_T = np.ascontiguousarray(self.Ad.T)
        self._Bd_row = self.Bd[:, 0].copy()
        self._L_row = self.L[:, 0].copy()

    def _poles(self, poles: Sequence[Any] | NDArray[Any] | None) -> NDArray[np.complex128]:
        if poles is None:
            return _spr_poles(self.params)
        if isinstance(poles, (str, bytes)) or not isinstance(poles, (Sequence, np.ndarray)):
            raise ValueError(f"poles must be a sequence of 3 numbers, got {poles!r}")
        raw: list[Any] = list(np.ravel(poles)) if isinstance(poles, np.ndarray) else list(poles)
        vals: list[complex] = []
        for p in raw:
            if isinstance(p, (list, tuple)):
                if len(p) != 2:
                    raise ValueError(f"a complex pole must be [re, im], got {p!r}")
                vals.append(complex(float(p[0]), float(p[1])))
            else:
                try:
                    vals.append(complex(p))
                except (TypeError, ValueError):
                    raise ValueError(f"poles must be numbers, got {p!r}") from None
        arr = np.array(vals, dtype=np.complex128)
        if arr.size != 3 or not np.all(np.isfinite(arr)):
            raise ValueError(f"need 3 finite poles, got {poles!r}")
        if np.any(arr.real >= 0.0):
            raise ValueError(f"poles must have negative real parts, got {arr.tolist()}")
        if not np.allclose(np.sort_complex(arr), np.sort_complex(arr.conj())):
            raise ValueError(f"complex poles must come in conjugate pairs, got {arr.tolist()}")
        return arr

    @property
    def error_matrix(self) -> NDArray[np.float64]:
        """``(I - L C) Ad``: the estimation error's transition matrix without friction."""
        return (np.eye(3) - self.L @ self.C) @ self.Ad

    @property
    def x_hat(self) -> NDArray[np.float64]:
        """Current estimate (a copy)."""
        return self._x.copy()

    def friction_gain(self, n_nodes: int = 16, n_terms: int = 20000) -> float:
        """``sum_j int_0^dt |((I - L C) Ad)^j (I - L C) exp(A0 s) G|_2 ds``.

        With ``|Tfl| <= T`` along the run, the friction input of one period is
        ``(I - L C) d_k``, ``d_k = int_0^dt exp(A0 (dt - s)) G Tfl(x3(t_k + s)) ds``, so the
        part of the error it causes is at most ``T`` times this gain (the integral is
        evaluated by ``n_nodes``-point Gauss-Legendre quadrature).
        """
        n = self.A0.shape[0]
        G = np.zeros(n)
        G[2] = 1.0 / self.params.Jl
        nodes, weights = np.polynomial.legendre.leggauss(int(n_nodes))
        s = 0.5 * self.dt * (nodes + 1.0)
        w = 0.5 * self.dt * weights
        I_LC = np.eye(n) - self.L @ self.C
        V = np.stack([I_LC @ (sla.expm(self.A0 * si) @ G) for si in s], axis=1)  # (n, q)
        M = self.error_matrix
        total = 0.0
        for _ in range(int(n_terms)):
            term = float(np.sum(w * np.linalg.norm(V, axis=0)))
            total += term
            if term < 1e-16 * total:
                break
            V = M @ V
        return total

    def residual_bound(self, max_friction: float) -> float:
        """Bound on ``|e|`` once the initial error has decayed, for ``|Tfl| <= max_friction``.

        ``|e_k| <= |M^k e_0| + max_friction * friction_gain()`` with
        ``M = (I - L C) Ad`` (Schur); the first term vanishes geometrically.
        """
        m = float(max_friction)
        if not (np.isfinite(m) and m >= 0.0):
            raise ValueError(f"max_friction must be finite and >= 0, got {max_friction!r}")
        return m * self.friction_gain()

    def reset(self, x0_hat: ArrayLike, first_measurement: ArrayLike) -> NDArray[np.float64]:
        """Restart at ``x0_hat``; the first sample of ``y`` is only checked.

        The current estimator corrects with ``y_{k+1}`` in :meth:`update`; ``x0_hat`` is
        the estimate at ``t_0`` as given (like the SPR observer's ``x_hat(0)``).
        """
        x = check_state(x0_hat)
        check_batch_signal(first_measurement, "first_measurement", x.shape[:-1], 1)
        self._x = x
        return self._x.copy()

    def update(self, u: ArrayLike, measurement: ArrayLike) -> NDArray[np.float64]:
        """Predict with the ZOH model over ``dt``, correct with ``y(t_k + dt)``."""
        batch = self._x.shape[:-1]
        u_ = check_batch_signal(u, "u", batch, 1)
        y_ = check_batch_signal(measurement, "measurement", batch, 1)
        xm = self._x @ self._Ad_T + u_ * self._Bd_row
        innov = y_[..., 0] - xm[..., 0]
        self._x = xm + innov[..., None] * self._L_row
        return self._x.copy()
