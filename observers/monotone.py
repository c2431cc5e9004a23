"""Maximal monotone scalar maps ``rho`` and their exact resolvents.

The Lur'e systems (4) of the paper have a maximal monotone, possibly set-valued map
``rho`` in the feedback path. Everything the observer needs from ``rho`` is

* an evaluation: the minimal-norm selection ``rho°(z)`` and, for set-valued points, the
  interval ``rho(z) = [lo, hi]``;
* the resolvent ``(I + b*rho)^-1``: for ``b > 0`` the unique ``z`` with
  ``a - z in b*rho(z)``. Monotonicity makes it single valued and 1-Lipschitz, and the
  implicit integrators of :mod:`observers.discrete` reduce every step to one call of it,
  which is what removes chattering: a stick phase is decided exactly (``z == 0.0``), not
  approached by a switching sequence.

The maps here are scalar (``dim == 1``) and act elementwise on arrays of any shape, so a
batch of observers shares one call.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["DryFriction", "LinearMap", "MonotoneMap", "check_resolvent_args"]


@runtime_checkable
class MonotoneMap(Protocol):
    """A maximal monotone scalar map ``rho: R -> 2^R`` (the ``rho`` of (4)).

    Implementations act elementwise on arrays; ``dim`` is the dimension ``l`` of the
    argument ``Hx`` (1 for every map in this package).
    """

    @property
    def dim(self) -> int:
        """Dimension ``l`` of the argument of ``rho``."""
        ...

    def __call__(self, z: ArrayLike) -> NDArray[np.float64]:
        """Minimal-norm element of ``rho(z)`` (elementwise)."""
        ...

    def interval(self, z: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The set ``rho(z)`` as ``(lo, hi)`` (equal where ``rho`` is single valued)."""
        ...

    def resolvent(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
        """Exact resolvent: the unique ``z`` with ``a - z in b*rho(z)``, for ``b > 0``."""
        ...


def check_resolvent_args(
    a: ArrayLike, b: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Validate and broadcast the arguments of a resolvent ``(I + b*rho)^-1 (a)``.

    Parameters
    ----------
    a : array_like
        Resolvent argument(s); must be finite.
    b : array_like
        Step(s), broadcastable against ``a``; must be finite and ``> 0``.

    Returns
    -------
    a, b : ndarray
        Float arrays of the common broadcast shape.

    Raises
    ------
    ValueError
        If ``a`` is not finite, ``b`` is not finite and positive, or they do not broadcast.
    """
    a_arr = np.asarray(a, dtype=np.float64)
    b_arr = np.asarray(b, dtype=np.float64)
    try:
        a_arr, b_arr = np.broadcast_arrays(a_arr, b_arr)
    except ValueError:
        raise ValueError(
            f"resolvent arguments do not broadcast: a {a_arr.shape}, b {b_arr.shape}"
        ) from None
    if not np.all(np.isfinite(a_arr)):
        raise ValueError("resolvent argument a must be finite")
    if not (np.all(np.isfinite(b_arr)) and np.all(b_arr > 0.0)):
        raise ValueError("resolvent step b must be finite and > 0")
    return a_arr, b_arr


def _finite_nonneg(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return v


class LinearMap:
    """The single-valued monotone map ``rho(z) = slope*z``, ``slope >= 0``.

    ``slope = 0`` gives the zero map, for which the Lur'e system is linear.

    Parameters
    ----------
    slope : float
        Non-negative gain.

    Raises
    ------
    ValueError
        If ``slope`` is negative or not finite (the map would not be monotone).
    """

    def __init__(self, slope: float = 0.0) -> None:
        self.slope = _finite_nonneg("LinearMap slope", slope)

    @property
    def dim(self) -> int:
        """Always 1."""
        return 1

    def __repr__(self) -> str:
        return f"LinearMap(slope={self.slope!r})"

    def __call__(self, z: ArrayLike) -> NDArray[np.float64]:
        """``slope*z``."""
        return self.slope * np.asarray(z, dtype=np.float64)

    def interval(self, z: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(slope*z, slope*z)``."""
        w = self(z)
        return w, w.copy()

    def resolvent(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
        """``a / (1 + b*slope)``."""
        a_arr, b_arr = check_resolvent_args(a, b)
        return a_arr / (1.0 + b_arr * self.slope)


class DryFriction:
    """Coulomb plus viscous friction ``rho(z) = level*Sign(z) + viscous*z``.

    ``Sign(0) = [-1, 1]``, so ``rho(0) = [-level, level]``: the simplest set-valued
    maximal monotone map (figure 1b of the paper), used as a generic test case.

    Parameters
    ----------
    level : float
        Coulomb level (``>= 0``).
    viscous : float
        Viscous slope (``>= 0``).

    Raises
    ------
    ValueError
        If a parameter is negative or not finite.
    """

    def __init__(self, level: float = 1.0, viscous: float = 0.0) -> None:
        self.level = _finite_nonneg("DryFriction level", level)
        self.viscous = _finite_nonneg("DryFriction viscous", viscous)

    @property
    def dim(self) -> int:
        """Always 1."""
        return 1

    def __repr__(self) -> str:
        return f"DryFriction(level={self.level!r}, viscous={self.viscous!r})"

    def __call__(self, z: ArrayLike) -> NDArray[np.float64]:
        """Minimal-norm selection: ``level*sign(z) + viscous*z`` (``0`` at ``z == 0``)."""
        zz = np.asarray(z, dtype=np.float64)
        return self.level * np.sign(zz) + self.viscous * zz

    def interval(self, z: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``[-level, level]`` at ``z == 0``, the point ``rho(z)`` elsewhere."""
        zz = np.asarray(z, dtype=np.float64)
        w = self(zz)
        stuck = zz == 0.0
        return np.where(stuck, -self.level, w), np.where(stuck, self.level, w)

    def resolvent(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
        """Exact resolvent: ``0.0`` if ``|a| <= b*level``, else
        ``sign(a)*(|a| - b*level)/(1 + b*viscous)``."""
        a_arr, b_arr = check_resolvent_args(a, b)
        excess = np.abs(a_arr) - b_arr * self.level
        return np.where(excess > 0.0, np.sign(a_arr) * excess / (1.0 + b_arr * self.viscous), 0.0)
