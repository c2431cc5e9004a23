"""Small pure reward helpers (dm_control style): bounded, documented, easy to recombine."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, overload

import numpy as np
from numpy.typing import NDArray

__all__ = ["exp_in_place", "exp_rows", "stick_slip_reward"]


@overload
def stick_slip_reward(
    speed: float,
    target: float,
    action: float,
    width: float,
    effort_weight: float,
    exp: Callable[[float], float] = ...,
) -> float: ...
@overload
def stick_slip_reward(
    speed: NDArray[np.float64],
    target: float,
    action: NDArray[np.float64],
    width: float,
    effort_weight: float,
    exp: Callable[[NDArray[np.float64]], NDArray[np.float64]] = ...,
) -> NDArray[np.float64]: ...
def stick_slip_reward(
    speed: Any,
    target: float,
    action: Any,
    width: float,
    effort_weight: float,
    exp: Callable[[Any], Any] = math.exp,
) -> Any:
    """Reward of ``RotorFriction-v0``: Gaussian tracking of the lower-disc speed minus a
    small effort cost, ``exp(-0.5 ((speed - target)/width)^2) - effort_weight * a^2``,
    bounded in ``[-effort_weight, 1]``.

    Plain floats with ``math.exp`` (the single env's hot path) or float64 arrays of
    sub-envs with ``exp=exp_in_place``; the same operations in the same order, and the
    same ``exp``, so both agree bit for bit."""
    z = speed - target  # arrays: new, then updated in place (same numbers as floats)
    z /= width
    e = -0.5 * z
    e *= z
    r = exp(e)  # (the batched env passes an in-place exp)
    r -= effort_weight * action * action
    return r


def exp_rows(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``x := exp(x)`` element by element, in place, with the C library's ``exp`` (what
    ``math.exp`` calls): numpy's vectorised ``exp`` differs from it in the last bit for a
    few per cent of arguments, so batched rewards computed with it would not be the single
    env's. Compiled by :mod:`rotor_gym.plant_kernel` (a loop of ``libm`` calls)."""
    for i in range(x.size):
        x[i] = math.exp(x[i])
    return x


def exp_in_place(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`exp_rows` on the stepper's executor (compiled where numba is available):
    the batched envs' ``exp`` for :func:`stick_slip_reward`, equal to ``math.exp`` bit for
    bit."""
    from rotor_gym.plant_kernel import kernel

    return kernel().exp_rows(x)
