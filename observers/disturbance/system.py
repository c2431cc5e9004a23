"""The Lur'e system (4) augmented by constant disturbance states.

With ``q`` unknown constant inputs ``d`` entering through ``E`` (n x q), the augmented
state ``z = (x, d)`` obeys (4) with::

    A_a = [[A, E], [0, 0]],  B_a = [B; 0],  G_a = [G; 0],  H_a = [H, 0],  C_a = [C, 0].

A disturbance column is *matched* with the nonlinearity when ``E_j = G t`` (an unknown
torque on the disc the friction acts on); its direction ``e_{n+j}`` in the augmented
error is one of the *matched directions* ``N``, which no gains can make decay
(:mod:`observers.disturbance.certificate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.lure import LureSystem
from observers.validation import as_matrix, real_number

__all__ = ["AugmentedLureSystem", "augment_disturbances", "orthonormal_complement"]


@dataclass(frozen=True, eq=False)
class AugmentedLureSystem:
    """A Lur'e system (4) augmented by constant disturbance states (see module docstring).

    Attributes
    ----------
    system : LureSystem
        The augmented system in ``z = (x, d)`` (``n + q`` states).
    base : LureSystem
        The plant model without disturbances (its ``C`` may differ from the augmented one).
    E : ndarray, shape (n, q)
        Disturbance input matrix.
    matched : tuple of int
        Indices ``j`` of the disturbances with ``E_j`` in the range of ``G`` (matched with
        the nonlinearity: their error cannot be made to decay, see
        :mod:`observers.disturbance.certificate`).
    """

    system: LureSystem
    base: LureSystem
    E: NDArray[np.float64]
    matched: tuple[int, ...]

    @property
    def n_state(self) -> int:
        """Dimension ``n`` of the plant state."""
        return self.base.n

    @property
    def n_disturbance(self) -> int:
        """Number ``q`` of disturbance states."""
        return int(self.E.shape[1])

    @property
    def null_directions(self) -> NDArray[np.float64]:
        """Orthonormal ``N`` (``n + q`` x ``r``): the matched-disturbance directions."""
        N = np.zeros((self.system.n, len(self.matched)))
        for col, j in enumerate(self.matched):
            N[self.n_state + j, col] = 1.0
        return N

    def split(self, z: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Split an augmented state ``(..., n + q)`` into ``x (..., n)`` and ``d (..., q)``."""
        zz = np.asarray(z, dtype=np.float64)
        if zz.ndim < 1 or zz.shape[-1] != self.system.n:
            raise ValueError(f"z must have shape (..., {self.system.n}), got {zz.shape}")
        return zz[..., : self.n_state].copy(), zz[..., self.n_state :].copy()

    def join(self, x: ArrayLike, d: ArrayLike | None = None) -> NDArray[np.float64]:
        """The augmented state ``(x, d)`` (``d`` defaults to zero), batch shapes broadcast."""
        xx = np.asarray(x, dtype=np.float64)
        if xx.ndim < 1 or xx.shape[-1] != self.n_state:
            raise ValueError(f"x must have shape (..., {self.n_state}), got {xx.shape}")
        q = self.n_disturbance
        dd = np.zeros((*xx.shape[:-1], q)) if d is None else np.asarray(d, dtype=np.float64)
        if dd.shape[-1:] != (q,):
            raise ValueError(f"d must have shape (..., {q}), got {dd.shape}")
        xx, dd = np.broadcast_arrays(xx[..., :, None], dd[..., None, :])
        return np.concatenate((xx[..., :, 0], dd[..., 0, :]), axis=-1)


def orthonormal_complement(N: NDArray[np.float64]) -> NDArray[np.float64]:
    """An orthonormal basis ``U`` (n x (n - r)) of the complement of the orthonormal ``N``
    (n x r); the identity when ``r = 0``."""
    n, r = N.shape
    if r == 0:
        return np.eye(n)
    u, _, _ = np.linalg.svd(N, full_matrices=True)
    return np.ascontiguousarray(u[:, r:])


def augment_disturbances(
    base: LureSystem, E: ArrayLike, *, C: ArrayLike | None = None, tol: float = 1e-12
) -> AugmentedLureSystem:
    """Augment ``base`` by ``q`` constant disturbances ``d`` entering through ``E``.

    Parameters
    ----------
    base : LureSystem
        Plant model (``A``, ``B``, ``C``, ``G``, ``H``, ``rho``), ``n`` states.
    E : array_like, shape (n, q)
        Disturbance input matrix (a 1-D array is one column).
    C : array_like, shape (p, n), optional
        Measured outputs of the plant state (default ``base.C``); the disturbances are
        never measured (``C_a = [C, 0]``).
    tol : float
        Relative tolerance for deciding that a column of ``E`` lies in the range of ``G``.

    Returns
    -------
    AugmentedLureSystem

    Raises
    ------
    ValueError
        If ``base`` is not a :class:`LureSystem`, ``E`` or ``C`` has a wrong shape or
        non-finite entries, or ``E`` is rank deficient.
    """
    if not isinstance(base, LureSystem):
        raise ValueError(f"base must be a LureSystem, got {type(base).__name__}")
    n = base.n
    E_ = as_matrix(E, "E", (n, None))
    q = E_.shape[1]
    if np.linalg.matrix_rank(E_) < q:
        raise ValueError("E must have full column rank (one column per disturbance)")
    C_ = base.C if C is None else as_matrix(C, "C", (None, n))
    real_number("tol", tol, positive=True)
    G = base.G
    Gp = np.linalg.pinv(G)
    matched = tuple(
        j
        for j in range(q)
        if np.linalg.norm(E_[:, j] - G @ (Gp @ E_[:, j])) <= tol * np.linalg.norm(E_[:, j])
    )
    l = base.n_nonlinear
    A_a = np.block([[base.A, E_], [np.zeros((q, n + q))]])
    B_a = np.vstack((base.B, np.zeros((q, base.n_inputs))))
    C_a = np.hstack((C_, np.zeros((C_.shape[0], q))))
    G_a = np.vstack((G, np.zeros((q, l))))
    H_a = np.hstack((base.H, np.zeros((l, q))))
    system = LureSystem(A_a, B_a, C_a, G_a, H_a, base.rho)
    E_.setflags(write=False)
    return AugmentedLureSystem(system=system, base=base, E=E_, matched=matched)
