"""The rotor of the paper as a Lur'e system (12)-(14), the paper's gains, and their check.

The model matrices and the friction law come from :mod:`rotor_gym` (``lure_matrices``,
``loop_transform``, ``transformed_friction``, ``friction_resolvent``); this module only
wraps them in the generic :class:`~observers.lure.LureSystem` interface with
``rho = T~fl`` (14), and records the paper's LMITOOL result (section V) with the numbers
that quantify how consistent its 3-digit rounding is.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from observers.lmi import (
    InfeasibleDesignError,
    SPRDesign,
    certify_spr_gains,
    design_spr_observer,
)
from observers.lure import LureSystem
from observers.monotone import check_resolvent_args
from observers.spr import SPRReport, verify_spr
from rotor_gym.friction import (
    friction_interval,
    friction_resolvent,
    loop_transform,
    transformed_friction,
)
from rotor_gym.lure import lure_matrices
from rotor_gym.params import DEFAULT_PARAMS, RotorParams

__all__ = [
    "PAPER_K",
    "PAPER_L",
    "PAPER_M",
    "PAPER_P",
    "PAPER_Q",
    "PaperConsistency",
    "RotorFriction",
    "paper_consistency",
    "rotor_design",
    "rotor_lure_system",
]

#: The paper's P, Q, L, K (section V, LMITOOL, printed to 3 digits) and its slope m.
PAPER_P = np.array([[0.804, 0.029, 0.066], [0.029, 0.110, -0.000], [0.066, -0.000, 0.032]])
PAPER_Q = np.array([[0.548, -0.000, -0.000], [-0.000, 0.970, -0.036], [-0.000, -0.036, 0.092]])
PAPER_L = np.array([[2.476], [5.199], [-26.220]])
PAPER_K = np.array([[-2.025]])
PAPER_M = -0.02
for _a in (PAPER_P, PAPER_Q, PAPER_L, PAPER_K):
    _a.setflags(write=False)


class RotorFriction:
    """The loop-transformed friction ``T~fl(w) = Tfl(w) - m w`` (13)-(14) as a monotone map.

    Parameters
    ----------
    params : RotorParams
        Model parameters (Table I by default).
    m : float, optional
        Loop-transformation slope; ``None`` computes the most negative slope of (13)
        (:func:`rotor_gym.loop_transform`). A value that leaves ``T~fl`` non-monotone
        (e.g. the paper's ``-0.02`` for Table I) raises ``ValueError``.

    Raises
    ------
    ValueError
        If ``m`` does not make ``T~fl`` monotone.
    """

    def __init__(self, params: RotorParams = DEFAULT_PARAMS, m: float | None = None) -> None:
        self.params = params
        self.m = loop_transform(params, m)

    @property
    def dim(self) -> int:
        """Always 1."""
        return 1

    def __repr__(self) -> str:
        return f"RotorFriction(m={self.m!r}, params={self.params!r})"

    def __call__(self, z: ArrayLike) -> NDArray[np.float64]:
        """Minimal-norm selection of ``T~fl(z)`` (``0`` at ``z == 0``)."""
        return np.asarray(transformed_friction(z, self.params, self.m), dtype=np.float64)

    def interval(self, z: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``T~fl(z)`` as ``(lo, hi)``: ``[-Tsl, Tsl]`` at ``z == 0``."""
        zz = np.asarray(z, dtype=np.float64)
        lo, hi = friction_interval(zz, self.params)
        return lo - self.m * zz, hi - self.m * zz

    def resolvent(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
        """Exact ``(I + b T~fl)^-1 (a)`` (:func:`rotor_gym.friction_resolvent`): stick
        ``|a| <= b Tsl`` gives exactly ``0.0``."""
        if np.ndim(a) == 0 and np.ndim(b) == 0:  # single observer: scalar path, validated there
            return np.asarray(friction_resolvent(a, b, self.params, self.m), dtype=np.float64)
        a_arr, b_arr = check_resolvent_args(a, b)
        return np.asarray(friction_resolvent(a_arr, b_arr, self.params, self.m), dtype=np.float64)


def rotor_lure_system(
    params: RotorParams = DEFAULT_PARAMS, m: float | None = None, *, C: ArrayLike | None = None
) -> LureSystem:
    """The rotor (12)-(14) as ``x' in A~ x + B u - G T~fl(H x)``, ``y = C x``.

    Parameters
    ----------
    params : RotorParams
        Model parameters.
    m : float, optional
        Loop-transformation slope (``None``: computed from the friction law).
    C : array_like, optional
        Output matrix; default ``[1, 0, 0]`` (``y = x1``, the paper's choice).

    Returns
    -------
    LureSystem
        With ``A = A~ = A - m G H``, ``rho = RotorFriction(params, m)``.

    Raises
    ------
    ValueError
        If ``m`` does not make the friction monotone or ``C`` has the wrong shape.
    """
    if not isinstance(params, RotorParams):
        raise ValueError(f"params must be RotorParams, got {type(params).__name__}")
    rho = RotorFriction(params, m)
    mats = lure_matrices(params, rho.m)
    C_ = mats.C if C is None else np.asarray(C, dtype=np.float64)
    return LureSystem(mats.A, mats.B, C_, mats.G, mats.H, rho)


@functools.lru_cache(maxsize=32)
def _rotor_design_cached(
    params: RotorParams, m: float, decay_rate: float | None, solver: str
) -> SPRDesign:
    return design_spr_observer(rotor_lure_system(params, m), decay_rate=decay_rate, solver=solver)


def rotor_design(
    params: RotorParams = DEFAULT_PARAMS,
    m: float | None = None,
    *,
    decay_rate: float | None = None,
    solver: str = "CLARABEL",
) -> SPRDesign:
    """Cached :func:`~observers.lmi.design_spr_observer` for the rotor with ``y = x1``.

    ``RotorParams`` is frozen and hashable: results are cached (``functools.lru_cache``)
    on ``(params, m, decay_rate, solver)`` with ``m`` resolved first, so making many
    environments with the same parameters solves the SDPs once. The returned object is
    shared between callers; its arrays are read-only.

    Parameters
    ----------
    params : RotorParams
        Model parameters.
    m : float, optional
        Loop-transformation slope (``None``: computed).
    decay_rate : float, optional
        Imposed certified rate (``None``: maximised with the default back-off).
    solver : str
        cvxpy solver.

    Returns
    -------
    SPRDesign
        Verified gains and certificate.

    Raises
    ------
    InfeasibleDesignError, SolverAccuracyError, ValueError
        As :func:`~observers.lmi.design_spr_observer`.
    """
    if not isinstance(params, RotorParams):
        raise ValueError(f"params must be RotorParams, got {type(params).__name__}")
    m_value = loop_transform(params, m)  # normalise the cache key (None -> computed slope)
    rate = None if decay_rate is None else float(decay_rate)
    return _rotor_design_cached(params, m_value, rate, str(solver))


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
