"""The semi-definite SPR certificate of a disturbance-augmented observer, checked.

Why the strict SPR condition (6) cannot hold
--------------------------------------------
Let a disturbance column be *matched* with the nonlinearity, ``E_j = G t``, and let
``v = e_{n+j}`` be its direction in the augmented error
(:mod:`observers.disturbance.system`). ``C_a v = 0`` and ``H_a v = 0``, so
``(A_a - L C_a) v = A_a v = G t`` and, for any ``P`` with ``G^T P = H_a - K C_a``,

    v^T Q v = -2 v^T P (A_a - L C_a) v = -2 t (G^T P v) = -2 t (H_a - K C_a) v = 0.

``Q`` is never positive definite: no gains make ``(A_a - L C_a, G_a, H_a - K C_a)``
strictly positive real. This is not a weakness of the LMI: while the disc sticks, a
constant torque on it is absorbed by the set-valued stick friction and is unobservable
from any output, so no observer can make the error of ``d_j`` decay at a certified rate.

The certificate shipped instead (semi-definite SPR)
---------------------------------------------------
With ``N`` the matched directions (orthonormal, ``n_a x r``) and ``U`` an orthonormal
basis of their complement, ``P`` certifies the gains ``(L, K)`` when::

    P > 0,   G_a^T P = H_a - K C_a,                                              (6b)
    Q = -((A_a - L C_a)^T P + P (A_a - L C_a)) >= 0,   Q N = 0,   U^T Q U > 0.

Along the error dynamics (7), with the monotonicity of ``rho`` as in Theorem III.4::

    V = e^T P e,   V' = -e^T Q e - 2 ((H_a - K C_a) e)(w - w^) <= -(U^T e)^T Q_U (U^T e),

so (i) ``V`` never increases (every error component stays bounded by
``sqrt(V(0)/lambda_min(P))``), (ii) ``int_0^inf |U^T e|^2 dt <= V(0)/lambda_min(Q_U)``:
the error of the states and of the unmatched disturbances is square-integrable, and for
bounded plant trajectories (bounded ``e'``) it converges to zero (Barbalat), and (iii)
the matched-disturbance error ``e_d`` stays bounded; where ``U^T e`` vanishes the error
dynamics reduce to ``G (t e_d - (w - w^)) = 0``, so a persisting ``e_d != 0`` needs the
two friction values to differ by ``t e_d`` at equal arguments, i.e. plant and observer
both stuck (in slip ``rho`` is single valued there, so ``e_d = 0``). That is an argument
about the limit, not a rate: no exponential rate of the whole error is claimed, none
exists.

The implicit midpoint rule keeps all of it exactly in discrete time
(:mod:`observers.discrete`): ``V_{k+1} - V_k <= -h e_m^T Q e_m`` per step.

:func:`verify_disturbance_certificate` checks given ``(L, K, P)`` numerically, as
:func:`observers.spr.verify_spr` does for (3)/(6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.disturbance.system import AugmentedLureSystem, orthonormal_complement
from observers.spr import equality_residual, lyapunov_matrices, observer_matrices
from observers.validation import as_matrix, real_number

__all__ = ["DisturbanceCertificate", "verify_disturbance_certificate"]


@dataclass(frozen=True, eq=False)
class DisturbanceCertificate:
    """Independent check of the semi-definite SPR certificate (module docstring).

    Attributes
    ----------
    P, Q : ndarray
        ``P`` (symmetrised) and ``Q = -((A-LC)^T P + P (A-LC))``.
    margin_P : float
        ``lambda_min(P)``.
    margin_Q : float
        ``lambda_min(U^T Q U)``: strictness on the complement of the matched directions.
    min_eig_Q : float
        ``lambda_min(Q)`` (``>= -`` round-off; exactly 0 in exact arithmetic when
        disturbances are matched).
    equality_residual : float
        ``||G^T P - (H - KC)||_F / max(||H - KC||_F, tiny)``.
    null_residual : float
        ``||Q N||_F / max(||Q||_F, tiny)``.
    tol : float
        Relative tolerance used for both residuals.
    holds : bool
        ``margin_P > 0``, ``margin_Q > 0``, ``min_eig_Q >= -tol ||Q||`` and both residuals
        ``<= tol``.
    l2_constant : float
        ``1/lambda_min(U^T Q U)``: ``int |U^T e|^2 dt <= l2_constant * V(0)``.
    """

    P: NDArray[np.float64]
    Q: NDArray[np.float64]
    margin_P: float
    margin_Q: float
    min_eig_Q: float
    equality_residual: float
    null_residual: float
    tol: float
    holds: bool
    l2_constant: float


def verify_disturbance_certificate(
    aug: AugmentedLureSystem, L: ArrayLike, K: ArrayLike, P: ArrayLike, *, tol: float = 1e-8
) -> DisturbanceCertificate:
    """Check the semi-definite SPR certificate of gains ``L, K`` with ``P``.

    Parameters
    ----------
    aug : AugmentedLureSystem
        The augmented system.
    L : array_like, shape (n + q, p)
    K : array_like, shape (1, p)
    P : array_like, shape (n + q, n + q)
    tol : float
        Relative tolerance of the equalities ``G^T P = H - KC``, ``Q N = 0`` and of
        ``lambda_min(Q) >= 0``.

    Returns
    -------
    DisturbanceCertificate

    Raises
    ------
    ValueError
        On bad shapes or non-finite entries.
    """
    if not isinstance(aug, AugmentedLureSystem):
        raise ValueError(f"aug must be an AugmentedLureSystem, got {type(aug).__name__}")
    tol = real_number("tol", tol, nonneg=True)
    s = aug.system
    _, _, F, M = observer_matrices(s.A, L, s.C, s.H, K)
    P_, Q = lyapunov_matrices(F, as_matrix(P, "P", (s.n, s.n)))
    N = aug.null_directions
    U = orthonormal_complement(N)
    tiny = np.finfo(float).tiny
    _, eq = equality_residual(s.G, P_, M)
    nq = float(np.linalg.norm(Q @ N) / max(np.linalg.norm(Q), tiny)) if N.size else 0.0
    mP = float(np.linalg.eigvalsh(P_)[0])
    mQ = float(np.linalg.eigvalsh(U.T @ Q @ U)[0])
    eQ = float(np.linalg.eigvalsh(Q)[0])
    holds = mP > 0.0 and mQ > 0.0 and eQ >= -tol * np.linalg.norm(Q) and eq <= tol and nq <= tol
    return DisturbanceCertificate(
        P=P_,
        Q=Q,
        margin_P=mP,
        margin_Q=mQ,
        min_eig_Q=eQ,
        equality_residual=eq,
        null_residual=nq,
        tol=tol,
        holds=bool(holds),
        l2_constant=1.0 / mQ if mQ > 0.0 else math.inf,
    )
