"""Guaranteed exponential bounds on the observation error (Theorem III.4 and (8)).

Derivation
----------
Along the error dynamics (7), ``e' = (A - LC) e - G (w - w^)`` with ``w in rho(Hx)`` and
``w^ in rho(Hx^ + K(y - Cx^))``. With ``V = e^T P e`` and the SPR conditions (3)/(6),
``(A - LC)^T P + P (A - LC) = -Q`` and ``G^T P = H - KC``::

    V' = -e^T Q e - 2 ((H - KC) e)^T (w - w^) <= -e^T Q e,

because ``(H - KC) e = Hx - (Hx^ + K(y - Cx^))`` is the difference of the two arguments
of ``rho`` and ``rho`` is monotone (1). Two lower bounds of ``e^T Q e`` in terms of ``V``:

* ``e^T Q e >= lambda_min(Q) |e|^2 >= (lambda_min(Q)/lambda_max(P)) V``  ("eigenvalue" rate
  ``sigma_e = lambda_min(Q)/lambda_max(P)``);
* ``e^T Q e >= lambda_min(Q, P) V`` with the generalized eigenvalue
  ``lambda_min(Q, P) = min_e e^T Q e / e^T P e = lambda_min(P^{-1/2} Q P^{-1/2}) >= sigma_e``
  ("generalized" rate ``sigma_g``, the tightest constant in ``V' <= -sigma V``).

Grönwall gives ``V(t) <= V(0) exp(-sigma t)`` and ``lambda_min(P) |e(t)|^2 <= V(t)``, so::

    |e(t)|^2 <= (e(0)^T P e(0) / lambda_min(P)) * exp(-sigma t).

The printed bound (8) of the paper reads
``lambda_min(P) e^T e <= e(0)^T P e(0) exp(-(1/2) lambda_min(Q)/lambda_min(P) t)``. Its
exponent ``lambda_min(Q)/(2 lambda_min(P))`` can exceed both ``sigma_e`` and ``sigma_g``
(whenever ``lambda_max(P) > 2 lambda_min(P)`` it can exceed ``sigma_e``), and then it is
*not* implied by ``V' <= -e^T Q e``; :func:`printed_bound_8` evaluates it so that the
counterexample in the tests and docs can be checked.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from observers.validation import as_matrix

__all__ = ["certified_rates", "error_bound", "printed_bound_8"]

RateKind = Literal["eigenvalue", "generalized"]


def _pq(P: ArrayLike, Q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    P_ = as_matrix(P, "P", (None, None))
    n = P_.shape[0]
    if P_.shape != (n, n):
        raise ValueError(f"P must be square, got shape {P_.shape}")
    Q_ = as_matrix(Q, "Q", (n, n))
    P_ = 0.5 * (P_ + P_.T)
    Q_ = 0.5 * (Q_ + Q_.T)
    if np.linalg.eigvalsh(P_)[0] <= 0.0:
        raise ValueError("P must be symmetric positive definite")
    if np.linalg.eigvalsh(Q_)[0] <= 0.0:
        raise ValueError("Q must be symmetric positive definite")
    return P_, Q_


def certified_rates(P: ArrayLike, Q: ArrayLike) -> tuple[float, float]:
    """Decay rates of ``V = e^T P e`` certified by ``V' <= -e^T Q e``.

    Parameters
    ----------
    P, Q : array_like, shape (n, n)
        Symmetric positive definite matrices of the SPR conditions (3)/(6).

    Returns
    -------
    sigma_e : float
        ``lambda_min(Q) / lambda_max(P)``.
    sigma_g : float
        ``lambda_min(Q, P)`` (generalized eigenvalue), ``>= sigma_e``. Both are rates of
        ``V`` and of ``|e|^2``; ``|e|`` decays at half of them.

    Raises
    ------
    ValueError
        If ``P`` or ``Q`` is not symmetric positive definite or the shapes differ.
    """
    P_, Q_ = _pq(P, Q)
    eP = np.linalg.eigvalsh(P_)
    eQ = np.linalg.eigvalsh(Q_)
    sigma_g = float(sla.eigh(Q_, P_, eigvals_only=True)[0])
    return float(eQ[0] / eP[-1]), sigma_g


def _times_and_e0(t: ArrayLike, e0: ArrayLike, n: int) -> tuple[NDArray[np.float64], NDArray]:
    tt = np.asarray(t, dtype=np.float64)
    if not np.all(np.isfinite(tt)) or np.any(tt < 0.0):
        raise ValueError("times t must be finite and >= 0 (t = 0 is the initial time)")
    e = np.asarray(e0, dtype=np.float64)
    if e.shape != (n,) or not np.all(np.isfinite(e)):
        raise ValueError(f"e0 must be a finite vector of shape ({n},), got shape {e.shape}")
    return tt, e


def error_bound(
    t: ArrayLike,
    e0: ArrayLike,
    P: ArrayLike,
    Q: ArrayLike,
    *,
    rate: RateKind = "generalized",
    squared: bool = False,
) -> NDArray[np.float64] | float:
    """Guaranteed bound on the observation error implied by Theorem III.4.

    .. math::

        |e(t)|^2 \\le \\frac{e(0)^T P e(0)}{\\lambda_{min}(P)} \\exp(-\\sigma t),

    with ``sigma = lambda_min(Q, P)`` (``rate="generalized"``, the default) or the more
    conservative ``sigma = lambda_min(Q)/lambda_max(P)`` (``rate="eigenvalue"``); see the
    module docstring for the derivation from ``V = e^T P e`` and ``V' <= -e^T Q e``. This
    is the corrected form of the paper's (8).

    ``|e(t)|`` decays at ``sigma/2``: with the default that is exactly the certified rate
    ``SPRDesign.decay_rate`` of :func:`observers.design_spr_observer` (4.20 1/s for the
    rotor); with ``rate="eigenvalue"`` it is ``SPRDesign.eigenvalue_rate/2``, which can be
    far smaller when ``P`` is ill-conditioned (0.0996 1/s for the rotor, ``cond P = 99``).

    Parameters
    ----------
    t : array_like
        Times since the initial time, ``>= 0``.
    e0 : array_like, shape (n,)
        Initial error ``x(0) - x^(0)``.
    P, Q : array_like, shape (n, n)
        SPR certificate (3)/(6), symmetric positive definite.
    rate : {"generalized", "eigenvalue"}
        Which certified rate to use (default ``"generalized"``, consistent with
        ``SPRDesign.decay_rate``).
    squared : bool
        Return the bound on ``|e(t)|^2`` instead of on ``|e(t)|``.

    Returns
    -------
    float or ndarray
        The bound, shaped like ``t``.

    Raises
    ------
    ValueError
        On negative or non-finite ``t``, a wrong ``e0`` shape, non-SPD ``P``/``Q``, or an
        unknown ``rate``.
    """
    if rate not in ("eigenvalue", "generalized"):
        raise ValueError(f"rate must be 'eigenvalue' or 'generalized', got {rate!r}")
    P_, Q_ = _pq(P, Q)
    tt, e = _times_and_e0(t, e0, P_.shape[0])
    sigma_e, sigma_g = certified_rates(P_, Q_)
    sigma = sigma_e if rate == "eigenvalue" else sigma_g
    sq = float(e @ P_ @ e) / float(np.linalg.eigvalsh(P_)[0]) * np.exp(-sigma * tt)
    out = sq if squared else np.sqrt(sq)
    return float(out) if np.ndim(out) == 0 else out


def printed_bound_8(
    t: ArrayLike, e0: ArrayLike, P: ArrayLike, Q: ArrayLike, *, squared: bool = False
) -> NDArray[np.float64] | float:
    """The bound (8) as printed in the paper (NOT implied by the theory in general).

    .. math::

        \\lambda_{min}(P)\\, e^T e \\le e(0)^T P e(0)
        \\exp\\left(-\\tfrac12 \\frac{\\lambda_{min}(Q)}{\\lambda_{min}(P)} t\\right)  \\qquad (8)

    Provided only to compare with :func:`error_bound`; see the module docstring.

    Parameters
    ----------
    t : array_like
        Times ``>= 0``.
    e0 : array_like, shape (n,)
        Initial error.
    P, Q : array_like, shape (n, n)
        Symmetric positive definite.
    squared : bool
        Return the bound on ``e^T e`` instead of ``|e|``.

    Returns
    -------
    float or ndarray
        The printed bound, shaped like ``t``.

    Raises
    ------
    ValueError
        As :func:`error_bound`.
    """
    P_, Q_ = _pq(P, Q)
    tt, e = _times_and_e0(t, e0, P_.shape[0])
    lp = float(np.linalg.eigvalsh(P_)[0])
    lq = float(np.linalg.eigvalsh(Q_)[0])
    sq = float(e @ P_ @ e) / lp * np.exp(-0.5 * lq / lp * tt)
    out = sq if squared else np.sqrt(sq)
    return float(out) if np.ndim(out) == 0 else out
