"""Small pure reward helpers (dm_control style): bounded, documented, easy to recombine."""

from __future__ import annotations

import math

__all__ = ["gaussian_tracking", "quadratic_effort", "stick_slip_reward"]


def gaussian_tracking(speed: float, target: float, width: float) -> float:
    """``exp(-0.5 ((speed - target)/width)^2)`` in ``(0, 1]``; 1 exactly on target."""
    z = (speed - target) / width
    return math.exp(-0.5 * z * z)


def quadratic_effort(action: float) -> float:
    """``a^2`` for the normalised action ``a`` in ``[-1, 1]``: in ``[0, 1]``."""
    return action * action


def stick_slip_reward(
    speed: float, target: float, action: float, width: float, effort_weight: float
) -> float:
    """Reward of ``RotorFriction-v0``: tracking of the lower-disc speed minus a small effort
    cost, ``gaussian_tracking - effort_weight * a^2``, bounded in
    ``[-effort_weight, 1]``."""
    z = (speed - target) / width  # inlined gaussian_tracking/quadratic_effort: hot path
    return math.exp(-0.5 * z * z) - effort_weight * action * action
