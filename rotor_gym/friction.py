"""The set-valued Stribeck friction law (13) of the lower disc and its loop transformation.

For ``w != 0``::

    Tfl(w) = (Tsl + T1*(1 - 2/(1+exp(w1|w|))) + T2*(1 - 2/(1+exp(w2|w|)))) sign(w) + bl*w

and ``Tfl(0) = [-Tsl, Tsl]`` (stick). Using ``1 - 2/(1+exp(z)) = tanh(z/2)`` the law is
evaluated in the overflow-free form ``T1*tanh(w1|w|/2)``.

``Tfl`` is not monotone (Stribeck effect). With ``m`` not larger than its most negative
slope, the loop-transformed map ``T~fl(w) = Tfl(w) - m*w`` (14) is maximal monotone, so its
resolvent ``(I + b*T~fl)^-1`` is single valued and computed exactly here (stick decided by
``|a| <= b*Tsl``, slip by a monotone scalar equation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

from rotor_gym.params import DEFAULT_PARAMS, RotorParams

__all__ = [
    "StribeckSlope",
    "friction_interval",
    "friction_resolvent",
    "friction_slope",
    "friction_torque",
    "loop_transform",
    "stribeck_min_slope",
    "transformed_friction",
]


def _magnitude(speed: NDArray[np.float64], p: RotorParams) -> NDArray[np.float64]:
    """``Tsl + T1 tanh(w1|v|/2) + T2 tanh(w2|v|/2)``: the slip friction magnitude (13)."""
    a = np.abs(speed)
    return p.Tsl + p.T1 * np.tanh(0.5 * p.w1 * a) + p.T2 * np.tanh(0.5 * p.w2 * a)


def friction_torque(
    omega: ArrayLike, params: RotorParams = DEFAULT_PARAMS
) -> NDArray[np.float64] | float:
    """Single-valued part of the friction law (13).

    Returns ``Tfl(omega)`` for ``omega != 0`` and ``0`` at ``omega == 0``, where the law is
    the whole interval ``[-Tsl, Tsl]`` (see :func:`friction_interval`).
    """
    w = np.asarray(omega, dtype=np.float64)
    out = _magnitude(w, params) * np.sign(w) + params.bl * w
    return float(out) if out.ndim == 0 else out


def friction_interval(
    omega: ArrayLike, params: RotorParams = DEFAULT_PARAMS
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The set ``Tfl(omega)`` as ``(lower, upper)``: a point for ``omega != 0``,
    ``[-Tsl, Tsl]`` at ``omega == 0``."""
    w = np.asarray(omega, dtype=np.float64)
    t = np.asarray(friction_torque(w, params))
    stuck = w == 0.0
    return np.where(stuck, -params.Tsl, t), np.where(stuck, params.Tsl, t)


def friction_slope(
    omega: ArrayLike, params: RotorParams = DEFAULT_PARAMS
) -> NDArray[np.float64] | float:
    """Derivative ``dTfl/domega`` for ``omega != 0`` (even in ``omega``)."""
    p = params
    a = np.abs(np.asarray(omega, dtype=np.float64))
    t1 = np.tanh(0.5 * p.w1 * a)
    t2 = np.tanh(0.5 * p.w2 * a)
    out = 0.5 * p.T1 * p.w1 * (1.0 - t1 * t1) + 0.5 * p.T2 * p.w2 * (1.0 - t2 * t2) + p.bl
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class StribeckSlope:
    """Most negative slope of ``Tfl`` on ``omega != 0`` and where it is attained."""

    slope: float
    omega: float


def stribeck_min_slope(params: RotorParams = DEFAULT_PARAMS) -> StribeckSlope:
    """Most negative slope ``min_{w != 0} dTfl/dw`` of the friction law (13).

    Found by a dense grid over the range where the Stribeck terms vary, refined with a
    bounded scalar minimisation. For Table I this is ``-0.0208614`` at ``|w| = 1.3369``
    rad/s: the paper's ``m = -0.02`` is rounded towards zero, and with it ``Tfl - m*w`` is
    *not* monotone near ``|w| = 1.34`` rad/s. If
    the law has no interior minimum, the smallest grid value is returned.
    """
    p = params
    rates = [w for w in (p.w1, p.w2) if w > 0.0]
    top = 40.0 / min(rates) if rates else 1.0  # tanh saturated far beyond this speed
    grid = np.linspace(0.0, top, 20001)[1:]
    s = np.asarray(friction_slope(grid, p))
    i = int(np.argmin(s))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    if hi > lo:
        res = minimize_scalar(
            lambda w: float(friction_slope(w, p)),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-12},
        )
        if res.fun <= s[i]:
            return StribeckSlope(float(res.fun), float(res.x))
    return StribeckSlope(float(s[i]), float(grid[i]))


def loop_transform(params: RotorParams = DEFAULT_PARAMS, m: float | None = None) -> float:
    """Slope ``m`` of the loop transformation (14), checked to make ``Tfl - m*w`` monotone.

    With ``m=None`` returns ``min(0, most negative slope of Tfl)`` computed from the law.
    An explicit ``m`` larger than that slope raises ``ValueError`` (the transformed map
    would not be monotone and the SPR observer theory would not apply).
    """
    m_min = min(0.0, stribeck_min_slope(params).slope)
    if m is None:
        return m_min
    m = float(m)
    if not math.isfinite(m):
        raise ValueError(f"loop-transformation slope m must be finite, got {m!r}")
    if m > m_min:
        raise ValueError(
            f"m = {m:.6g} does not make Tfl - m*w monotone: the most negative slope of "
            f"the friction law is {m_min:.6g} (m must be <= it)"
        )
    return m


def transformed_friction(
    omega: ArrayLike, params: RotorParams = DEFAULT_PARAMS, m: float | None = None
) -> NDArray[np.float64] | float:
    """Single-valued part of ``T~fl(w) = Tfl(w) - m*w`` (14); ``[-Tsl, Tsl]`` at 0."""
    mm = loop_transform(params, m)
    w = np.asarray(omega, dtype=np.float64)
    out = np.asarray(friction_torque(w, params)) - mm * w
    return float(out) if out.ndim == 0 else out


def _slope0(p: RotorParams, m: float) -> float:
    """Slope at ``0+`` of ``T1 tanh(w1 z/2) + T2 tanh(w2 z/2) + (bl - m) z``."""
    return 0.5 * (p.T1 * p.w1 + p.T2 * p.w2) + p.bl - m


def _resolvent_scalar(a: float, b: float, p: RotorParams, m: float) -> float:
    """Scalar :func:`friction_resolvent`: same equation, same safeguarded Newton."""
    if not (b > 0.0 and math.isfinite(b)):
        raise ValueError("resolvent step b must be finite and > 0")
    if not math.isfinite(a):
        raise ValueError("resolvent argument must be finite")
    r = abs(a) - b * p.Tsl
    if r <= 0.0:
        return 0.0  # stick, decided exactly
    c1, c2, t1c, t2c, c = 0.5 * p.w1, 0.5 * p.w2, p.T1, p.T2, p.bl - m
    lo, hi = 0.0, r
    z = r / (1.0 + b * max(_slope0(p, m), 0.0))
    for _ in range(100):
        t1 = math.tanh(c1 * z)
        t2 = math.tanh(c2 * z)
        g = z + b * (t1c * t1 + t2c * t2 + c * z) - r
        if g < 0.0:
            lo = z
        elif g > 0.0:
            hi = z
        else:
            break
        dg = 1.0 + b * (t1c * c1 * (1.0 - t1 * t1) + t2c * c2 * (1.0 - t2 * t2) + c)
        zn = z - g / dg if dg > 0.0 else 0.5 * (lo + hi)
        if not (lo < zn < hi):
            zn = 0.5 * (lo + hi)
        if abs(zn - z) <= 4e-16 * max(1.0, z):
            z = zn
            break
        z = zn
    return z if a > 0.0 else -z


def friction_resolvent(
    a: ArrayLike, b: float | ArrayLike, params: RotorParams = DEFAULT_PARAMS, m: float = 0.0
) -> NDArray[np.float64] | float:
    """Resolvent ``w = (I + b*T~fl)^-1 (a)``: the unique ``w`` with ``a - w in b*T~fl(w)``.

    ``T~fl = Tfl - m*w`` must be monotone (``m`` from :func:`loop_transform`) and ``b > 0``.
    Stick is decided exactly: ``|a| <= b*Tsl`` gives ``w = 0.0``. Otherwise ``w`` has the
    sign of ``a`` and solves ``|w| + b*(Tsl + T1 tanh + T2 tanh + (bl - m)|w|) = |a|``, a
    strictly increasing scalar equation solved by safeguarded Newton to round-off.
    Vectorised over ``a`` (and ``b``).
    """
    p = params
    a_arr = np.asarray(a, dtype=np.float64)
    b_arr = np.broadcast_to(np.asarray(b, dtype=np.float64), a_arr.shape)
    if a_arr.size == 1:
        # scalar path (the single-env observer): plain floats, ~50x faster than arrays
        w1 = _resolvent_scalar(float(a_arr.reshape(-1)[0]), float(b_arr.reshape(-1)[0]), p, m)
        return w1 if a_arr.ndim == 0 else np.full(a_arr.shape, w1)
    if np.any(~(b_arr > 0.0)) or not np.all(np.isfinite(b_arr)):
        raise ValueError("resolvent step b must be finite and > 0")
    if not np.all(np.isfinite(a_arr)):
        raise ValueError("resolvent argument must be finite")
    s = np.sign(a_arr)
    excess = np.abs(a_arr) - b_arr * p.Tsl  # > 0 means slip
    w = np.zeros_like(a_arr)
    slip = excess > 0.0
    if np.any(slip):
        r = excess[slip]
        bb = b_arr[slip]
        c = p.bl - m
        # g(z) = z + b*(T1 tanh(w1 z/2) + T2 tanh(w2 z/2) + c z) - r, g(0) = -r < 0,
        # g increasing (monotone T~), and g(r) >= 0 because T~(z) >= Tsl for z > 0.
        lo = np.zeros_like(r)
        hi = r.copy()
        z = r / (1.0 + bb * max(_slope0(p, m), 0.0))  # exact for small r (linearisation)
        for _ in range(100):
            t1 = np.tanh(0.5 * p.w1 * z)
            t2 = np.tanh(0.5 * p.w2 * z)
            g = z + bb * (p.T1 * t1 + p.T2 * t2 + c * z) - r
            dg = 1.0 + bb * (
                0.5 * p.T1 * p.w1 * (1.0 - t1 * t1) + 0.5 * p.T2 * p.w2 * (1.0 - t2 * t2) + c
            )
            lo = np.where(g < 0.0, z, lo)
            hi = np.where(g > 0.0, z, hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                zn = z - g / dg
            bad = ~((zn > lo) & (zn < hi)) | ~(dg > 0.0)
            zn = np.where(bad, 0.5 * (lo + hi), zn)
            if np.all(np.abs(zn - z) <= 4e-16 * np.maximum(1.0, np.abs(z))):
                z = zn
                break
            z = zn
        w[slip] = z
    out = s * w
    return float(out) if out.ndim == 0 else out
