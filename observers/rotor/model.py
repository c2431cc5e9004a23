"""The rotor of the paper as a Lur'e system (12)-(14) and its cached LMI design.

The model matrices and the friction law come from :mod:`rotor_gym` (``lure_matrices``,
``loop_transform``, ``transformed_friction``, ``friction_resolvent``); this module only
wraps them in the generic :class:`~observers.lure.LureSystem` interface with
``rho = T~fl`` (14). The paper's printed gains and their check are in
:mod:`observers.rotor.paper`.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.implicit_kernel import StribeckForm
from observers.lmi import SPRDesign, certify_spr_gains, design_spr_observer
from observers.lure import LureSystem
from observers.monotone import check_resolvent_args
from rotor_gym.friction import (
    friction_interval,
    friction_resolvent,
    loop_transform,
    stribeck_coefficients,
    transformed_friction,
)
from rotor_gym.lure import lure_matrices
from rotor_gym.params import DEFAULT_PARAMS, RotorParams

__all__ = ["RotorFriction", "rotor_certificate", "rotor_design", "rotor_lure_system"]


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

    def stribeck_form(self) -> StribeckForm:
        """``T~fl`` as ``(Tsl, T1, w1/2, T2, w2/2, bl - m)`` for the compiled observer step
        (:mod:`observers.implicit_kernel`; same coefficients as :meth:`resolvent`)."""
        c = stribeck_coefficients(self.params)
        return StribeckForm(c.tsl, c.t1, c.t2, c.c1, c.c2, c.bl - self.m)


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


@functools.lru_cache(maxsize=32)
def _rotor_certificate_cached(
    params: RotorParams,
    m: float,
    L: tuple[float, ...],
    K: tuple[float, ...],
    solver: str,
) -> SPRDesign:
    system = rotor_lure_system(params, m)
    return certify_spr_gains(
        system,
        np.reshape(L, (system.n, system.n_outputs)),
        np.reshape(K, (system.n_nonlinear, system.n_outputs)),
        solver=solver,
    )


def rotor_certificate(
    L: ArrayLike,
    K: ArrayLike,
    params: RotorParams = DEFAULT_PARAMS,
    m: float | None = None,
    *,
    solver: str = "CLARABEL",
) -> SPRDesign:
    """Cached :func:`~observers.lmi.certify_spr_gains` for *given* gains on the rotor.

    The best SPR certificate ``P`` (largest certified rate) for ``L, K`` on the
    loop-transformed rotor (14) with ``y = x1``; cached on the parameters, the resolved
    ``m`` and the gain values, so that making many environments with the same user gains
    solves the SDPs once.

    Parameters
    ----------
    L : array_like, shape (3, 1)
        Output-injection gain of (5).
    K : array_like, shape (1, 1)
        Gain inside the friction of (5).
    params : RotorParams
        Model parameters.
    m : float, optional
        Loop-transformation slope (``None``: computed).
    solver : str
        cvxpy solver.

    Returns
    -------
    SPRDesign
        With ``L``, ``K`` as given.

    Raises
    ------
    InfeasibleDesignError
        If the gains are not SPR for any ``P`` (the observer's convergence is not
        guaranteed).
    SolverAccuracyError, ValueError
        As :func:`~observers.lmi.certify_spr_gains` (``ValueError`` also for wrong shapes
        or non-finite gains).
    """
    if not isinstance(params, RotorParams):
        raise ValueError(f"params must be RotorParams, got {type(params).__name__}")
    m_value = loop_transform(params, m)  # normalise the cache key (None -> computed slope)
    system = rotor_lure_system(params, m_value)
    L_arr = np.asarray(L, dtype=np.float64)
    K_arr = np.asarray(K, dtype=np.float64)
    if L_arr.size != system.n or K_arr.size != system.n_nonlinear:
        raise ValueError(
            f"L must have shape ({system.n}, 1) and K shape (1, 1), got {L_arr.shape} and "
            f"{K_arr.shape}"
        )
    if not (np.all(np.isfinite(L_arr)) and np.all(np.isfinite(K_arr))):
        raise ValueError("L and K must be finite")
    key_L = tuple(float(v) for v in L_arr.ravel())
    key_K = tuple(float(v) for v in K_arr.ravel())
    return _rotor_certificate_cached(params, m_value, key_L, key_K, str(solver))
