"""Independent verification of the SPR conditions (3)/(6) for observer gains.

The observer (5) converges (Theorem III.4) when the triple ``(A - LC, G, H - KC)`` is
strictly positive real (3)::

    P = P^T > 0,   (A - LC)^T P + P (A - LC) = -Q < 0,   G^T P = H - KC.        (3), (6)

:func:`verify_spr` checks given ``(L, K, P)`` numerically, independent of how they were
found (LMI solver, paper, hand): it forms ``Q``, its eigenvalues and those of ``P``, and
the residual of the equality. :func:`lyapunov_matrices` and :func:`equality_residual`
are the two computations it shares with the semi-definite certificate of
:mod:`observers.disturbance.certificate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.bound import certified_rates
from observers.validation import as_matrix

__all__ = [
    "SPRReport",
    "equality_residual",
    "lyapunov_matrices",
    "observer_matrices",
    "verify_spr",
]


@dataclass(frozen=True, eq=False)
class SPRReport:
    """Outcome of :func:`verify_spr`.

    Attributes
    ----------
    P, Q : ndarray, shape (n, n)
        The (symmetrised) ``P`` checked and ``Q = -((A-LC)^T P + P (A-LC))``.
    eig_P, eig_Q : ndarray, shape (n,)
        Eigenvalues, ascending.
    equality_residual : float
        ``||G^T P - (H - KC)||_F`` (absolute).
    relative_residual : float
        ``equality_residual / max(||H - KC||_F, tiny)``.
    tol : float
        Relative tolerance used for the equality.
    is_spr : bool
        ``eig_P[0] > 0 and eig_Q[0] > 0 and relative_residual <= tol``.
    margin_P, margin_Q : float
        ``lambda_min(P)`` and ``lambda_min(Q)`` (positive for SPR).
    equality_slack : float
        ``tol - relative_residual`` (non-negative when the equality holds to ``tol``).
    eigenvalue_rate, generalized_rate : float
        ``lambda_min(Q)/lambda_max(P)`` and ``lambda_min(Q, P)``: certified decay rates of
        ``V = e^T P e`` (and of ``|e|^2``); ``nan`` unless ``P`` and ``Q`` are positive
        definite. The ``|e|`` rate is half of them.
    decay_rate : float
        ``generalized_rate / 2``: the certified exponential rate of ``|e(t)|``.
    lyapunov_residual : float
        ``||Q_claimed - Q||_F`` when a claimed ``Q`` was passed, else ``nan``.
    """

    P: NDArray[np.float64]
    Q: NDArray[np.float64]
    eig_P: NDArray[np.float64]
    eig_Q: NDArray[np.float64]
    equality_residual: float
    relative_residual: float
    tol: float
    is_spr: bool
    margin_P: float
    margin_Q: float
    equality_slack: float
    eigenvalue_rate: float
    generalized_rate: float
    decay_rate: float
    lyapunov_residual: float

    def __bool__(self) -> bool:
        return self.is_spr


def observer_matrices(
    A: ArrayLike, L: ArrayLike, C: ArrayLike, H: ArrayLike, K: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Validate shapes and return ``(L, K, A - LC, H - KC)``, the pieces of the observer (5).

    Parameters
    ----------
    A : array_like, shape (n, n)
    L : array_like, shape (n, p)
        A 1-D ``L`` is a column.
    C : array_like, shape (p, n)
    H : array_like, shape (l, n)
    K : array_like, shape (l, p)
        A scalar is accepted when ``l == p == 1``.

    Returns
    -------
    L, K, F, M : ndarray
        ``L`` (n, p), ``K`` (l, p), ``F = A - L C`` (n, n), ``M = H - K C`` (l, n).

    Raises
    ------
    ValueError
        On inconsistent shapes or non-finite entries.
    """
    A_ = as_matrix(A, "A", (None, None))
    n = A_.shape[0]
    if A_.shape != (n, n):
        raise ValueError(f"A must be square, got shape {A_.shape}")
    C_ = as_matrix(C, "C", (None, n))
    p = C_.shape[0]
    H_ = as_matrix(H, "H", (None, n))
    l = H_.shape[0]
    L_ = as_matrix(L, "L", (n, p))
    K_ = as_matrix(K, "K", (l, p))
    return L_, K_, A_ - L_ @ C_, H_ - K_ @ C_


def lyapunov_matrices(
    F: NDArray[np.float64], P: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The symmetric part of ``P`` and ``Q = -(F^T P + P F)`` (symmetrised), ``F = A - LC``:
    the matrices of the Lyapunov equation in (3)/(6)."""
    P_ = 0.5 * (P + P.T)
    Q = -(F.T @ P_ + P_ @ F)
    return P_, 0.5 * (Q + Q.T)


def equality_residual(
    G: NDArray[np.float64], P: NDArray[np.float64], M: NDArray[np.float64]
) -> tuple[float, float]:
    """Residual of the equality ``G^T P = M`` (``M = H - KC``) of (3)/(6b): the absolute
    ``||G^T P - M||_F`` and the relative ``||G^T P - M||_F / max(||M||_F, tiny)``."""
    res = float(np.linalg.norm(G.T @ P - M))
    return res, res / max(float(np.linalg.norm(M)), np.finfo(float).tiny)


def verify_spr(
    A: ArrayLike,
    L: ArrayLike,
    C: ArrayLike,
    G: ArrayLike,
    H: ArrayLike,
    K: ArrayLike,
    P: ArrayLike,
    *,
    tol: float = 1e-8,
    Q_claimed: ArrayLike | None = None,
) -> SPRReport:
    """Check that ``(A - LC, G, H - KC)`` is SPR with certificate ``P`` (conditions (3)/(6)).

    Parameters
    ----------
    A : array_like, shape (n, n)
        System matrix (``A~`` after the loop transformation (14)).
    L : array_like, shape (n, p)
        Output-injection gain of the observer (5).
    C : array_like, shape (p, n)
        Output matrix.
    G : array_like, shape (n, l)
        Nonlinearity input matrix.
    H : array_like, shape (l, n)
        Nonlinearity argument matrix.
    K : array_like, shape (l, p)
        Gain inside the nonlinearity of the observer (5).
    P : array_like, shape (n, n)
        Candidate certificate; its symmetric part is checked.
    tol : float
        Relative tolerance on the equality ``G^T P = H - KC`` (exact equality cannot be
        expected in floating point).
    Q_claimed : array_like, optional
        A ``Q`` reported elsewhere (e.g. the paper); its distance to the computed ``Q`` is
        returned as ``lyapunov_residual``.

    Returns
    -------
    SPRReport
        Eigenvalues, residuals, margins, certified rates and the verdict ``is_spr``.

    Raises
    ------
    ValueError
        On inconsistent shapes, non-finite entries, a non-symmetric ``P`` (beyond
        round-off) or a negative ``tol``.
    """
    if not (math.isfinite(tol) and tol >= 0.0):
        raise ValueError(f"tol must be finite and >= 0, got {tol!r}")
    _, _, F, M = observer_matrices(A, L, C, H, K)
    n = F.shape[0]
    G_ = as_matrix(G, "G", (n, M.shape[0]))
    P_ = as_matrix(P, "P", (n, n))
    asym = float(np.linalg.norm(P_ - P_.T))
    if asym > 1e-9 * max(1.0, float(np.linalg.norm(P_))):
        raise ValueError(f"P must be symmetric (||P - P^T|| = {asym:.3g})")
    P_, Q = lyapunov_matrices(F, P_)
    eig_P = np.asarray(np.linalg.eigvalsh(P_), dtype=np.float64)
    eig_Q = np.asarray(np.linalg.eigvalsh(Q), dtype=np.float64)
    res, rel = equality_residual(G_, P_, M)
    is_spr = bool(eig_P[0] > 0.0 and eig_Q[0] > 0.0 and rel <= tol)
    if eig_P[0] > 0.0 and eig_Q[0] > 0.0:
        sigma_e, sigma_g = certified_rates(P_, Q)
    else:
        sigma_e = sigma_g = math.nan
    lyap = math.nan
    if Q_claimed is not None:
        lyap = float(np.linalg.norm(as_matrix(Q_claimed, "Q_claimed", (n, n)) - Q))
    for arr in (P_, Q, eig_P, eig_Q):
        arr.setflags(write=False)
    return SPRReport(
        P=P_,
        Q=Q,
        eig_P=eig_P,
        eig_Q=eig_Q,
        equality_residual=res,
        relative_residual=rel,
        tol=float(tol),
        is_spr=is_spr,
        margin_P=float(eig_P[0]),
        margin_Q=float(eig_Q[0]),
        equality_slack=float(tol - rel),
        eigenvalue_rate=sigma_e,
        generalized_rate=sigma_g,
        decay_rate=0.5 * sigma_g,
        lyapunov_residual=lyap,
    )
