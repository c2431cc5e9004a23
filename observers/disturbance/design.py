"""LMI design of the disturbance-augmented observer (semi-definite SPR) with cvxpy.

With ``Lbar = P L`` the certificate of :mod:`observers.disturbance.certificate` is linear
in ``(P, Lbar, K)``::

    P >= eps I,                                   G_a^T P = H_a - K C_a,          (6b)
    A_a^T P + P A_a - C_a^T Lbar^T - Lbar C_a + C_z^T C_z + 2 alpha U U^T P U U^T
        + eps U U^T <= 0,                                                        (6a')
    Q N = 0  (linear: A_a^T P N - C_a^T Lbar^T N + P A_a N = 0, since C_a N = 0),

which gives ``Q = -((A_a - L C_a)^T P + P (A_a - L C_a)) >= 0`` with null space exactly
``N`` and ``U^T Q U >= eps I > 0`` (``C_z`` and ``alpha`` only add to it; ``C_z N = 0`` is
required, so weigh plant-state errors only). ``alpha`` is a bandwidth knob on the
complement, not a certified rate of ``|e|``.

Among the certified gains, :func:`design_disturbance_observer` picks the least
H2-type cost of the linear part (a Kalman-like trade-off between disturbance drift and
measurement noise, see its docstring).

Exact feasibility, as in :mod:`observers.lmi`: every solver point is moved to the nearest
point (least-norm, in ``(P, Lbar, K)``) of the affine set of the two equalities, so that
``G^T P = H - KC`` and ``Q N = 0`` hold to round-off; the inequalities are then checked
on the recomputed matrices with half the requested margin, whatever the solver said.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.disturbance.certificate import (
    DisturbanceCertificate,
    verify_disturbance_certificate,
)
from observers.disturbance.system import AugmentedLureSystem, orthonormal_complement
from observers.lmi import InfeasibleDesignError, SolverAccuracyError, cvxpy_with
from observers.validation import as_matrix, real_number

__all__ = ["DisturbanceObserverDesign", "design_disturbance_observer"]


@dataclass(frozen=True, eq=False)
class DisturbanceObserverDesign:
    """Gains of the disturbance-augmented observer with their verified certificate.

    Iterating yields ``(L, K, P)``.

    Attributes
    ----------
    L : ndarray, shape (n + q, p)
    K : ndarray, shape (1, p)
    P : ndarray, shape (n + q, n + q)
    Q : ndarray, shape (n + q, n + q)
        Positive semi-definite, null space the matched directions.
    alpha : float
        The bandwidth knob of the LMI (``U^T Q U >= 2 alpha U^T P U + ...``).
    condition_number : float
        ``lambda_max(P)/lambda_min(P)``.
    poles : ndarray
        Eigenvalues of ``A_a - L C_a`` (the linear part of the error dynamics).
    solver, status : str
        cvxpy solver and the status of the returned point.
    certificate : DisturbanceCertificate
        Independent verification of the returned ``(L, K, P)``.
    """

    L: NDArray[np.float64]
    K: NDArray[np.float64]
    P: NDArray[np.float64]
    Q: NDArray[np.float64]
    alpha: float
    condition_number: float
    poles: NDArray[np.complex128]
    solver: str
    status: str
    certificate: DisturbanceCertificate

    def __iter__(self) -> Iterator[NDArray[np.float64]]:
        return iter((self.L, self.K, self.P))


def _sym_basis(n: int) -> list[NDArray[np.float64]]:
    basis = []
    for i in range(n):
        for j in range(i, n):
            S = np.zeros((n, n))
            S[i, j] = S[j, i] = 1.0 if i == j else math.sqrt(0.5)
            basis.append(S)
    return basis


def _project_affine(
    aug: AugmentedLureSystem,
    P: NDArray[np.float64],
    Lb: NDArray[np.float64],
    K: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Least-norm move of ``(P, Lbar, K)`` onto ``G^T P = H - KC``, ``Q N = 0``."""
    s = aug.system
    n, p, l = s.n, s.n_outputs, s.n_nonlinear
    A, C, G, H = s.A, s.C, s.G, s.H
    N = aug.null_directions
    basis = _sym_basis(n)
    n_p, n_l, n_k = len(basis), n * p, l * p

    def residual(Pm: NDArray, Lm: NDArray, Km: NDArray, affine: bool) -> NDArray:
        r1 = G.T @ Pm + Km @ C - (H if affine else 0.0)
        r2 = A.T @ Pm @ N - C.T @ Lm.T @ N + Pm @ A @ N
        return np.concatenate((r1.ravel(), r2.ravel()))

    cols = []
    for S in basis:
        cols.append(residual(S, np.zeros((n, p)), np.zeros((l, p)), False))
    for k in range(n_l):
        E = np.zeros(n * p)
        E[k] = 1.0
        cols.append(residual(np.zeros((n, n)), E.reshape(n, p), np.zeros((l, p)), False))
    for k in range(n_k):
        E = np.zeros(l * p)
        E[k] = 1.0
        cols.append(residual(np.zeros((n, n)), np.zeros((n, p)), E.reshape(l, p), False))
    J = np.stack(cols, axis=1)
    r = residual(P, Lb, K, True)
    delta = -np.linalg.lstsq(J, r, rcond=None)[0]
    dP = sum(c * S for c, S in zip(delta[:n_p], basis, strict=True))
    dL = delta[n_p : n_p + n_l].reshape(n, p)
    dK = delta[n_p + n_l :].reshape(l, p)
    return P + dP, Lb + dL, K + dK


class _Problem:
    def __init__(
        self,
        aug: AugmentedLureSystem,
        weights: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
        eps: float,
        solver: str,
        solver_options: Mapping[str, Any] | None,
        verify_tol: float,
    ) -> None:
        cp = cvxpy_with(solver)
        self.cp, self.aug, self.eps, self.solver = cp, aug, eps, solver
        self.Bw, self.R12, self.Cz = weights
        self.solver_options = dict(solver_options or {})
        self.verify_tol = verify_tol

    def solve(self, alpha: float) -> tuple[str, Any]:
        cp, s = self.cp, self.aug.system
        n, p, l = s.n, s.n_outputs, s.n_nonlinear
        N = self.aug.null_directions
        U = orthonormal_complement(N)
        Pi = U @ U.T
        P = cp.Variable((n, n), symmetric=True)
        Lb = cp.Variable((n, p))
        K = cp.Variable((l, p))
        Z = cp.Variable((p, p), symmetric=True)
        lin = s.A.T @ P + P @ s.A - s.C.T @ Lb.T - Lb @ s.C
        Mx = lin + self.Cz.T @ self.Cz + 2.0 * alpha * (Pi @ P @ Pi) + self.eps * Pi
        cons = [
            s.G.T @ P == s.H - K @ s.C,
            0.5 * (Mx + Mx.T) << 0,
            P >> self.eps * np.eye(n),
            cp.bmat([[Z, self.R12 @ Lb.T], [Lb @ self.R12, P]]) >> 0,
        ]
        if N.size:
            cons.append(s.A.T @ P @ N - s.C.T @ Lb.T @ N + P @ s.A @ N == 0)
        cost = cp.trace(self.Bw.T @ P @ self.Bw) + cp.trace(Z)
        prob = cp.Problem(cp.Minimize(cost), cons)
        try:
            prob.solve(solver=self.solver, **self.solver_options)
        except cp.error.SolverError as exc:
            return f"solver_error: {exc}", None
        status = str(prob.status)
        if status == "infeasible" or P.value is None:
            return status, None
        Pv, Lbv, Kv = (np.asarray(v.value, dtype=np.float64) for v in (P, Lb, K))
        Kv = Kv.reshape(l, p)
        if not all(np.all(np.isfinite(a)) for a in (Pv, Lbv, Kv)):
            return status, None
        Pv, Lbv, Kv = _project_affine(self.aug, 0.5 * (Pv + Pv.T), Lbv, Kv)
        try:
            Lv = np.linalg.solve(Pv, Lbv)
        except np.linalg.LinAlgError:
            return status, None
        cert = verify_disturbance_certificate(self.aug, Lv, Kv, Pv, tol=self.verify_tol)
        half = 0.5 * self.eps
        ok = cert.holds and cert.margin_P >= half
        if ok:
            Qu = U.T @ (cert.Q - self.Cz.T @ self.Cz - 2.0 * alpha * Pi @ cert.P @ Pi) @ U
            ok = bool(np.linalg.eigvalsh(Qu)[0] >= half)
        return (status if ok else f"{status} (verification failed)"), (Lv, Kv, cert, ok)


def _weight(value: ArrayLike | None, name: str, size: int) -> NDArray[np.float64]:
    if value is None:
        return np.ones(size)
    try:
        arr = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real vector of length {size}, got {value!r}") from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ValueError(
            f"{name} must be a finite non-negative vector of length {size}, got {value!r}"
        )
    return arr


def design_disturbance_observer(
    aug: AugmentedLureSystem,
    *,
    process_noise: ArrayLike | None = None,
    measurement_noise: ArrayLike | None = None,
    performance: ArrayLike | None = None,
    alpha: float = 0.0,
    eps: float = 1e-7,
    solver: str = "CLARABEL",
    solver_options: Mapping[str, Any] | None = None,
    verify_tol: float = 1e-8,
) -> DisturbanceObserverDesign:
    """Design ``L, K`` of the disturbance-augmented observer by the semi-definite SPR LMI.

    Among all gains with the certificate (module docstring), the LMI picks the one
    of least H2-type cost of the *linear* error dynamics, as a Kalman filter would:
    ``min trace(W^T P W) + trace(Z)`` subject to ``[[Z, R^(1/2) Lbar^T],
    [Lbar R^(1/2), P]] >= 0`` and ``Q >= C_z^T C_z`` on top of the certificate
    (``W = diag(process_noise)``, ``R^(1/2) = diag(measurement_noise)``, ``C_z`` the
    ``performance`` rows). For a linear ``rho`` this bounds the squared H2 norm from
    white process and measurement noise of those intensities to ``C_z e``; with the
    friction it is the tuning objective, while the certificate is a hard constraint.

    Parameters
    ----------
    aug : AugmentedLureSystem
        The augmented system (:func:`augment_disturbances`).
    process_noise : array_like, shape (n + q,), optional
        Intensities of white noise driving each augmented state (for the disturbance
        states: how fast the disturbances may drift). Default: ones.
    measurement_noise : array_like, shape (p,), optional
        Standard deviations of the output noise. Default: ones.
    performance : array_like, shape (r, n + q), optional
        Error combinations ``C_z e`` whose energy is weighed. Default: the plant state
        (``[I_n, 0]``).
    alpha : float
        Extra bandwidth knob ``>= 0``: ``U^T Q U >= 2 alpha U^T P U + ...`` on the
        complement of the matched directions (not a certified rate of ``|e|``).
    eps : float
        Strictness margin (``P >= eps I`` and on the complement).
    solver : str
        cvxpy SDP solver.
    solver_options : mapping, optional
        Passed to ``Problem.solve``.
    verify_tol : float
        Relative tolerance of the independent check.

    Returns
    -------
    DisturbanceObserverDesign

    Raises
    ------
    InfeasibleDesignError
        If the LMI is infeasible.
    SolverAccuracyError
        If the solver fails or its point does not pass
        :func:`verify_disturbance_certificate`.
    ValueError
        On invalid arguments.
    """
    if not isinstance(aug, AugmentedLureSystem):
        raise ValueError(f"aug must be an AugmentedLureSystem, got {type(aug).__name__}")
    s = aug.system
    if s.n_nonlinear != 1:
        raise ValueError(f"a scalar nonlinearity is needed (l = 1), got l = {s.n_nonlinear}")
    alpha = real_number("alpha", alpha, nonneg=True)
    eps = real_number("eps", eps, positive=True)
    verify_tol = real_number("verify_tol", verify_tol, nonneg=True)
    Bw = np.diag(_weight(process_noise, "process_noise", s.n))
    R12 = np.diag(_weight(measurement_noise, "measurement_noise", s.n_outputs))
    if performance is None:
        Cz = np.hstack((np.eye(aug.n_state), np.zeros((aug.n_state, aug.n_disturbance))))
    else:
        Cz = np.array(as_matrix(performance, "performance", (None, s.n)))
        if np.any(Cz @ aug.null_directions != 0.0):
            raise ValueError(
                "performance must not weigh the matched disturbance states (C_z N = 0): "
                "their error cannot be dissipated"
            )
    prob = _Problem(aug, (Bw, R12, Cz), eps, solver, solver_options, verify_tol)
    status, out = prob.solve(alpha)
    if out is None and status in ("infeasible", "infeasible_inaccurate"):
        raise InfeasibleDesignError(
            f"the semi-definite SPR LMI is infeasible at alpha = {alpha:.6g} "
            f"(solver {solver} status {status!r})"
        )
    if out is None or not out[3]:
        detail = ""
        if out is not None:
            c = out[2]
            detail = (
                f"; verification: lambda_min(P) = {c.margin_P:.3g}, lambda_min(U^T Q U) = "
                f"{c.margin_Q:.3g}, equality residual = {c.equality_residual:.3g}, "
                f"null residual = {c.null_residual:.3g}"
            )
        raise SolverAccuracyError(
            f"solver {solver} returned status '{status}' at alpha = {alpha:.6g}{detail}"
        )
    Lv, Kv, cert, _ = out
    arrays = [np.array(a, dtype=np.float64) for a in (Lv, Kv, cert.P, cert.Q)]
    for a in arrays:
        a.setflags(write=False)
    return DisturbanceObserverDesign(
        L=arrays[0],
        K=arrays[1],
        P=arrays[2],
        Q=arrays[3],
        alpha=alpha,
        condition_number=float(np.linalg.eigvalsh(cert.P)[-1] / cert.margin_P),
        poles=np.linalg.eigvals(s.A - arrays[0] @ s.C).astype(np.complex128),
        solver=solver,
        status=status,
        certificate=cert,
    )
