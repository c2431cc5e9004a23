"""Lur'e form (4)/(14) of the rotor: ``x' in A x + B u - G rho(H x)``, ``y = C x``."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from rotor_gym.params import DEFAULT_PARAMS, RotorParams

__all__ = ["LureMatrices", "lure_matrices"]


class LureMatrices(NamedTuple):
    """The matrices of (12)/(14). ``A`` is ``A~ = A - m G H`` when built with ``m != 0``."""

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    G: NDArray[np.float64]
    H: NDArray[np.float64]
    m: float


def lure_matrices(params: RotorParams = DEFAULT_PARAMS, m: float = 0.0) -> LureMatrices:
    """Return ``(A, B, C, G, H)`` of the rotor (12) in Lur'e form, loop-transformed by ``m``.

    ``rho = Tfl`` (13) when ``m = 0``; with the slope ``m`` of the loop transformation (14),
    ``A~ = A - m G H`` and ``rho = Tfl - m*w`` (see :func:`rotor_gym.loop_transform`).
    Shapes: A (3,3), B (3,1), C (1,3), G (3,1), H (1,3).
    """
    p = params
    A = np.array(
        [
            [0.0, 1.0, -1.0],
            [-p.k_theta / p.Ju, -p.bup / p.Ju, 0.0],
            [p.k_theta / p.Jl, 0.0, 0.0],
        ]
    )
    B = np.array([[0.0], [p.km / p.Ju], [0.0]])
    C = np.array([[1.0, 0.0, 0.0]])
    G = np.array([[0.0], [0.0], [1.0 / p.Jl]])
    H = np.array([[0.0, 0.0, 1.0]])
    m = float(m)
    return LureMatrices(A - m * (G @ H), B, C, G, H, m)
