"""Root finders of the event-driven steppers, scalar and batched side by side.

Both steppers locate switching instants (breakaway ``|k_theta x1| = Tsl``, stop
``x3 = 0``) inside a step. The scalar :class:`~rotor_gym.simulation.RotorStepper` calls the
plain-float functions, the batched :class:`~rotor_gym.batched.BatchedRotorStepper` their
element-wise numpy counterparts; each pair is one algorithm:

* :func:`newton_time` / :func:`newton_time_batched`: safeguarded Newton for a bracketed
  sign change (bisection whenever a Newton step leaves the bracket), stopped at round-off
  or once the value is within its own rounding error;
* :func:`hermite_root` / :func:`hermite_root_batched`: root in ``[0, 1]`` of the cubic
  Hermite interpolant of a step's end values and slopes, the start of the event Newton
  iteration on the Runge-Kutta step length.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

__all__ = ["hermite_root", "hermite_root_batched", "newton_time", "newton_time_batched"]

F64 = NDArray[np.float64]


def newton_time(
    fun: Callable[[float], tuple[float, float]],
    lo: float,
    hi: float,
    t0: float,
    gtol: float = 0.0,
) -> float:
    """Root of ``fun`` (returns value, derivative) in ``[lo, hi]`` where it changes sign
    from ``<= 0`` at ``lo`` to ``> 0`` at ``hi``: safeguarded Newton to round-off.

    ``gtol`` is the rounding error of ``fun`` itself: once ``|g| <= gtol`` the root is as
    accurate as the function can tell, and iterating further only chases noise."""
    t = min(max(t0, lo), hi)
    for _ in range(60):
        g, dg = fun(t)
        if abs(g) <= gtol and g != 0.0:
            return t
        if g > 0.0:
            hi = t
        elif g < 0.0:
            lo = t
        else:
            return t
        tn = t - g / dg if dg != 0.0 else 0.5 * (lo + hi)
        if not (lo < tn < hi):
            tn = 0.5 * (lo + hi)
        if abs(tn - t) <= 2e-16 * max(1.0, t) or hi - lo <= 1e-15 * max(1.0, hi):
            return tn
        t = tn
    return t


def newton_time_batched(
    fun: Callable[[F64], tuple[F64, F64, F64]], lo: F64, hi: F64, t0: F64
) -> F64:
    """Element-wise :func:`newton_time`: roots of ``fun`` in ``[lo, hi]``.

    ``fun(t)`` returns the value, its derivative and a bound on the rounding error of the
    value (the ``gtol`` of :func:`newton_time`). An element stops at an exact zero, or with
    the Newton iterate once the update or the bracket is at round-off, or once the value is
    within its own rounding error (then no iteration can improve the root, which is
    determined to ``error / |derivative|``; the scalar version returns the current iterate
    there, this one the next). ``fun`` is evaluated on the whole set (it is small: the
    rotors with an event); finished elements are frozen.
    """
    lo = lo.copy()
    hi = hi.copy()
    t = np.minimum(np.maximum(t0, lo), hi)
    active = np.ones(t.shape, dtype=np.bool_)
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(60):
            g, dg, gerr = fun(t)
            pos = g > 0.0
            neg = g < 0.0
            hi = np.where(active & pos, t, hi)
            lo = np.where(active & neg, t, lo)
            moving = active & (pos | neg)  # g == 0: the root itself
            mid = 0.5 * (lo + hi)
            tn = np.where(dg != 0.0, t - g / dg, mid)
            tn = np.where((lo < tn) & (tn < hi), tn, mid)
            done = np.abs(tn - t) <= 2e-16 * np.maximum(1.0, t)
            done |= hi - lo <= 1e-15 * np.maximum(1.0, hi)
            done |= np.abs(g) <= gerr
            t = np.where(moving, tn, t)
            active = moving & ~done
            if not active.any():
                break
    return t


def hermite_root(p0: float, m0: float, p1: float, m1: float) -> float:
    """Root in ``[0, 1]`` of the cubic Hermite polynomial with values ``p0, p1`` and
    (scaled) slopes ``m0, m1`` at 0 and 1, where ``p0`` and ``p1`` differ in sign (or
    ``p1 == 0``). Newton from the secant guess, safeguarded by bisection, to ``1e-12``."""
    lo, hi = 0.0, 1.0
    s = 1.0 if p0 > 0.0 else -1.0
    t = p0 / (p0 - p1) if p0 != p1 else 1.0
    for _ in range(12):
        t2 = t * t
        t3 = t2 * t
        h00 = 2.0 * t3 - 3.0 * t2 + 1.0
        h10 = t3 - 2.0 * t2 + t
        h01 = 1.0 - h00
        h11 = t3 - t2
        g = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
        dg = (
            (6.0 * t2 - 6.0 * t) * (p0 - p1)
            + (3.0 * t2 - 4.0 * t + 1.0) * m0
            + (3.0 * t2 - 2.0 * t) * m1
        )
        if s * g > 0.0:
            lo = t
        else:
            hi = t
        tn = t - g / dg if dg != 0.0 else 0.5 * (lo + hi)
        if not (lo < tn < hi):
            tn = 0.5 * (lo + hi)
        if abs(tn - t) < 1e-12:
            return tn
        t = tn
    return t


def hermite_root_batched(p0: F64, m0: F64, p1: F64, m1: F64) -> F64:
    """Element-wise :func:`hermite_root`, bit for bit.

    Small sets (the usual case: the rotors whose ``x3`` reaches zero within a sub-step)
    take the scalar code in a loop. Larger ones run the same iteration vectorised, with
    the scalar operations in the scalar order (IEEE arithmetic, so the same numbers), for
    up to :data:`_VECTOR_ITERATIONS` iterations; the few elements not converged by then
    are finished by the scalar code. The batched stepper's event starts are therefore the
    scalar stepper's."""
    m = p0.size
    if m <= _LOOP_MAX:
        it = zip(p0.tolist(), m0.tolist(), p1.tolist(), m1.tolist(), strict=True)
        return np.array([hermite_root(a, b, c, d) for a, b, c, d in it], dtype=np.float64)
    out = np.empty(m)
    lo = np.zeros(m)
    hi = np.ones(m)
    s = np.where(p0 > 0.0, 1.0, -1.0)
    active = np.ones(m, dtype=np.bool_)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(p0 != p1, p0 / (p0 - p1), 1.0)
        for _ in range(_VECTOR_ITERATIONS):
            t2 = t * t
            t3 = t2 * t
            h00 = 2.0 * t3 - 3.0 * t2 + 1.0
            h10 = t3 - 2.0 * t2 + t
            h01 = 1.0 - h00
            h11 = t3 - t2
            g = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
            dg = (
                (6.0 * t2 - 6.0 * t) * (p0 - p1)
                + (3.0 * t2 - 4.0 * t + 1.0) * m0
                + (3.0 * t2 - 2.0 * t) * m1
            )
            up = s * g > 0.0
            lo = np.where(up, t, lo)
            hi = np.where(up, hi, t)
            mid = 0.5 * (lo + hi)
            tn = np.where(dg != 0.0, t - g / dg, mid)
            tn = np.where((lo < tn) & (tn < hi), tn, mid)
            conv = active & (np.abs(tn - t) < 1e-12)
            out[conv] = tn[conv]
            active &= ~conv
            if not active.any():
                return out
            t = tn
    for i in np.flatnonzero(active).tolist():
        out[i] = hermite_root(float(p0[i]), float(m0[i]), float(p1[i]), float(m1[i]))
    return out


#: Sets up to this size take the scalar loop in :func:`hermite_root_batched`.
_LOOP_MAX = 48
#: Vectorised iterations before the stragglers take the scalar code.
_VECTOR_ITERATIONS = 4
