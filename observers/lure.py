"""Lur'e systems with a maximal monotone feedback nonlinearity, the class (4) of the paper.

.. math::

    \\dot x \\in A x + B u - G \\rho(H x), \\qquad y = C x,              \\qquad (4)

with ``x`` in R^n, ``u`` in R^m, ``y`` in R^p, ``G`` (n x l) of full column rank, ``H``
(l x n) and ``rho: R^l -> 2^{R^l}`` maximal monotone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.monotone import MonotoneMap
from observers.validation import as_matrix

if TYPE_CHECKING:
    import control

__all__ = ["LureSystem", "as_matrix"]  # as_matrix lives in observers.validation


@dataclass(frozen=True, eq=False)
class LureSystem:
    """The Lur'e system (4): ``x' in A x + B u - G rho(H x)``, ``y = C x``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        System matrix (``A~ = A - m G H`` after a loop transformation (14)).
    B : array_like, shape (n, m)
        Input matrix (a 1-D array is a column).
    C : array_like, shape (p, n)
        Output matrix (a 1-D array is a row).
    G : array_like, shape (n, l)
        Nonlinearity input matrix, full column rank.
    H : array_like, shape (l, n)
        Nonlinearity argument matrix.
    rho : MonotoneMap
        Maximal monotone map with ``rho.dim == l``.

    Raises
    ------
    ValueError
        On non-finite entries, inconsistent shapes, a rank-deficient ``G``, or a ``rho``
        that is not a :class:`~observers.monotone.MonotoneMap` of dimension ``l``.
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    G: NDArray[np.float64]
    H: NDArray[np.float64]
    rho: MonotoneMap = field(repr=True)

    def __post_init__(self) -> None:
        A = as_matrix(self.A, "A", (None, None))
        n = A.shape[0]
        if A.shape != (n, n):
            raise ValueError(f"A must be square, got shape {A.shape}")
        B = as_matrix(self.B, "B", (n, None))
        C = as_matrix(self.C, "C", (None, n))
        G = as_matrix(self.G, "G", (n, None))
        l = G.shape[1]
        H = as_matrix(self.H, "H", (l, n))
        if np.linalg.matrix_rank(G) < l:
            raise ValueError("G must have full column rank")
        if not isinstance(self.rho, MonotoneMap):
            raise ValueError(
                "rho must implement the MonotoneMap protocol (dim, __call__, interval, "
                f"resolvent), got {type(self.rho).__name__}"
            )
        if self.rho.dim != l:
            raise ValueError(f"rho.dim = {self.rho.dim} but G has {l} columns")
        for name, value in (("A", A), ("B", B), ("C", C), ("G", G), ("H", H)):
            object.__setattr__(self, name, value)

    @classmethod
    def from_statespace(
        cls,
        sys: control.StateSpace,
        G: ArrayLike | None,
        H: ArrayLike | None,
        rho: MonotoneMap | None,
        *,
        slope: float = 0.0,
    ) -> LureSystem:
        """The system (4) from a python-control model of its linear part.

        ``LureSystem.from_statespace(control.ss(A, B, C, 0), G, H, rho)`` equals
        ``LureSystem(A, B, C, G, H, rho)``; ``slope=m`` applies the loop transformation
        (14), ``A - m G H`` (``rho`` is then the transformed map). Needs the extra
        ``[control]``; see :func:`observers.statespace.lure_from_statespace` for the
        parameters and errors (a discrete-time ``sys``, ``D != 0``, a missing ``G``,
        ``H`` or ``rho``, wrong shapes).
        """
        from observers.statespace import lure_from_statespace

        return lure_from_statespace(sys, G, H, rho, slope=slope)

    @property
    def n(self) -> int:
        """State dimension."""
        return int(self.A.shape[0])

    @property
    def n_inputs(self) -> int:
        """Input dimension ``m``."""
        return int(self.B.shape[1])

    @property
    def n_outputs(self) -> int:
        """Output dimension ``p``."""
        return int(self.C.shape[0])

    @property
    def n_nonlinear(self) -> int:
        """Dimension ``l`` of the argument of ``rho``."""
        return int(self.G.shape[1])
