"""The paper's LMITOOL result (section V) and how consistent its 3-digit rounding is.

Records the printed ``P, Q, L, K`` and slope ``m`` of the paper and quantifies, in
:func:`paper_consistency`, how well the rounded numbers satisfy the SPR conditions (6)
for the rotor of :mod:`observers.rotor.model`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from observers.lmi import InfeasibleDesignError, SPRDesign, certify_spr_gains
from observers.lure import LureSystem
from observers.rotor.model import RotorFriction
from observers.spr import SPRReport, verify_spr
from rotor_gym.friction import loop_transform
from rotor_gym.lure import lure_matrices
from rotor_gym.params import DEFAULT_PARAMS, RotorParams

__all__ = [
    "PAPER_K",
    "PAPER_L",
    "PAPER_M",
    "PAPER_P",
    "PAPER_Q",
    "PaperConsistency",
    "paper_consistency",
]

#: The paper's P, Q, L, K (section V, LMITOOL, printed to 3 digits) and its slope m.
PAPER_P = np.array([[0.804, 0.029, 0.066], [0.029, 0.110, -0.000], [0.066, -0.000, 0.032]])
PAPER_Q = np.array([[0.548, -0.000, -0.000], [-0.000, 0.970, -0.036], [-0.000, -0.036, 0.092]])
PAPER_L = np.array([[2.476], [5.199], [-26.220]])
PAPER_K = np.array([[-2.025]])
PAPER_M = -0.02
for _a in (PAPER_P, PAPER_Q, PAPER_L, PAPER_K):
    _a.setflags(write=False)


@dataclass(frozen=True, eq=False)
class PaperConsistency:
    """How consistent the paper's printed ``P, Q, L, K`` are (see :func:`paper_consistency`).

    Attributes
    ----------
    m_paper, m_computed : float
        ``-0.02`` and the most negative slope of (13).
    GtP, H_minus_KC : ndarray, shape (3,)
        ``G^T P`` for the printed ``P`` and ``H - KC`` for the printed ``K``.
    rounded : SPRReport
        :func:`verify_spr` of the printed ``L, K, P`` with ``m = -0.02``
        (``Q_claimed`` = printed ``Q``).
    rounded_computed_m : SPRReport
        Same with the computed ``m``.
    P33_implied : float
        ``Jl``: the value (6b) forces on ``P[2, 2]`` (printed: 0.032).
    P_lyapunov : ndarray, shape (3, 3)
        Solution of ``(A~ - LC)^T P + P (A~ - LC) = -Q_printed`` with ``m = -0.02``.
    lyapunov_equality_residual : float
        ``||G^T P_lyapunov - (H - KC)||`` (small: the printed Q is consistent).
    lyapunov_equality_residual_computed_m : float
        Same with the computed ``m``.
    paper_rate_rounded : float
        Certified ``|e|`` rate ``lambda_min(Q, P)/2`` from the printed ``P, Q``.
    paper_eigenvalue_rate_rounded : float
        ``lambda_min(Q)/lambda_max(P)`` from the printed ``P, Q`` (rate of ``|e|^2``).
    resolved : SPRDesign or None
        Best certificate for the paper's ``L, K`` with an exactly re-solved ``P`` and the
        computed ``m`` (``None`` if they are not SPR for any ``P``).
    resolved_paper_m : SPRDesign or None
        Same with ``m = -0.02`` (then ``T~fl`` is not monotone, so this certifies the
        linear part only).
    """

    m_paper: float
    m_computed: float
    GtP: NDArray[np.float64]
    H_minus_KC: NDArray[np.float64]
    rounded: SPRReport
    rounded_computed_m: SPRReport
    P33_implied: float
    P_lyapunov: NDArray[np.float64]
    lyapunov_equality_residual: float
    lyapunov_equality_residual_computed_m: float
    paper_rate_rounded: float
    paper_eigenvalue_rate_rounded: float
    resolved: SPRDesign | None
    resolved_paper_m: SPRDesign | None


def _linear_system(params: RotorParams, m: float) -> LureSystem:
    """The rotor matrices for an arbitrary ``m`` (no monotonicity check of ``T~fl``)."""
    mats = lure_matrices(params, m)
    rho = RotorFriction(params)  # placeholder map; only the matrices are used
    return LureSystem(mats.A, mats.B, mats.C, mats.G, mats.H, rho)


def paper_consistency(params: RotorParams = DEFAULT_PARAMS) -> PaperConsistency:
    """Quantify the consistency of the paper's printed ``P, Q, L, K`` (section V).

    Checks the SPR conditions (6) with the 3-digit values, solves the Lyapunov equation
    with the printed ``Q`` for an unrounded ``P``, and re-solves the LMI in ``P`` for the
    printed gains (with the paper's ``m = -0.02`` and with the computed slope).

    Parameters
    ----------
    params : RotorParams
        Model parameters (the paper's numbers refer to Table I).

    Returns
    -------
    PaperConsistency
        All numbers; see its attributes.
    """
    m_c = loop_transform(params)
    reports = {}
    lyap_res = {}
    P_lyap = np.zeros((3, 3))
    for key, m in (("paper", PAPER_M), ("computed", m_c)):
        mats = lure_matrices(params, m)
        reports[key] = verify_spr(
            mats.A, PAPER_L, mats.C, mats.G, mats.H, PAPER_K, PAPER_P, Q_claimed=PAPER_Q
        )
        F = mats.A - PAPER_L @ mats.C
        Pl = sla.solve_continuous_lyapunov(F.T, -PAPER_Q)
        Pl = 0.5 * (Pl + Pl.T)
        lyap_res[key] = float(np.linalg.norm(mats.G.T @ Pl - (mats.H - PAPER_K @ mats.C)))
        if key == "paper":
            P_lyap = Pl
    resolved: dict[str, SPRDesign | None] = {}
    for key, m in (("paper", PAPER_M), ("computed", m_c)):
        try:
            resolved[key] = certify_spr_gains(_linear_system(params, m), PAPER_L, PAPER_K)
        except InfeasibleDesignError:
            resolved[key] = None
    mats = lure_matrices(params, PAPER_M)
    sigma_g = float(sla.eigh(PAPER_Q, PAPER_P, eigvals_only=True)[0])
    eP = np.linalg.eigvalsh(PAPER_P)
    eQ = np.linalg.eigvalsh(PAPER_Q)
    return PaperConsistency(
        m_paper=PAPER_M,
        m_computed=m_c,
        GtP=(mats.G.T @ PAPER_P).ravel(),
        H_minus_KC=(mats.H - PAPER_K @ mats.C).ravel(),
        rounded=reports["paper"],
        rounded_computed_m=reports["computed"],
        P33_implied=params.Jl,
        P_lyapunov=P_lyap,
        lyapunov_equality_residual=lyap_res["paper"],
        lyapunov_equality_residual_computed_m=lyap_res["computed"],
        paper_rate_rounded=0.5 * sigma_g,
        paper_eigenvalue_rate_rounded=float(eQ[0] / eP[-1]),
        resolved=resolved["computed"],
        resolved_paper_m=resolved["paper"],
    )
