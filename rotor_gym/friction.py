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
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from rotor_gym.params import DEFAULT_PARAMS, RotorParams

__all__ = [
    "SlipBranch",
    "StribeckCoefficients",
    "StribeckSlope",
    "friction_interval",
    "friction_resolvent",
    "friction_slope",
    "friction_torque",
    "loop_transform",
    "slip_branch",
    "stribeck_coefficients",
    "stribeck_magnitude",
    "stribeck_magnitude_slope",
    "stribeck_min_slope",
    "transformed_friction",
]


class StribeckCoefficients(NamedTuple):
    """The law (13) in its overflow-free ``tanh`` form, for ``w != 0``::

        Tfl(w) = (tsl + t1 tanh(c1 |w|) + t2 tanh(c2 |w|)) sign(w) + bl w

    with ``c1 = w1/2``, ``c2 = w2/2`` (``1 - 2/(1+exp(z)) = tanh(z/2)``). The one place where
    the law's coefficients are formed; the steppers and estimators read them from here.
    """

    tsl: float
    t1: float
    t2: float
    c1: float
    c2: float
    bl: float

    def hump(self, v: float) -> float:
        """``tsl + t1 tanh(c1 v) + t2 tanh(c2 v)``: the magnitude (13) as a smooth function
        of ``v = s*w`` on the branch ``sign(w) = s`` (``v`` may dip below 0 at a Runge-Kutta
        stage that overshoots a stop; the branch continues smoothly there) [Nm]."""
        return self.tsl + self.t1 * math.tanh(self.c1 * v) + self.t2 * math.tanh(self.c2 * v)

    def magnitude(self, speed: float) -> float:
        """Scalar slip magnitude ``tsl + t1 tanh(c1 |v|) + t2 tanh(c2 |v|)`` (13) [Nm]."""
        return self.hump(abs(speed))

    def slip_torque(self, speed: float, s: float) -> float:
        """Scalar ``Tfl(speed)`` on the slip branch ``sign(speed) = s`` (13) [Nm], i.e.
        ``hump(s*speed)*s + bl*speed`` (also defined at ``speed = 0``, the limit of the
        branch, used when a disc leaves rest in direction ``s``)."""
        return self.hump(s * speed) * s + self.bl * speed


def stribeck_coefficients(params: RotorParams = DEFAULT_PARAMS) -> StribeckCoefficients:
    """Coefficients of (13) in ``tanh`` form, see :class:`StribeckCoefficients`."""
    p = params
    return StribeckCoefficients(p.Tsl, p.T1, p.T2, 0.5 * p.w1, 0.5 * p.w2, p.bl)


class SlipBranch(NamedTuple):
    """Coefficients of ``Tfl(w)/J`` on the slip branch ``sign(w) = s`` (13)::

        Tfl(w)/J = g0 + g1 tanh(c1 s w) + g2 tanh(c2 s w) + gb w

    ``g0 = s Tsl/J``, ``g1 = s T1/J``, ``g2 = s T2/J``, ``c1 = w1/2``, ``c2 = w2/2``,
    ``gb = bl/J``: what a Runge-Kutta stage of the slip phase evaluates (``J = Jl`` for
    the lower disc, ``J = 1`` for the torque itself).
    """

    g0: float
    g1: float
    g2: float
    c1: float
    c2: float
    gb: float


def slip_branch(
    params: RotorParams = DEFAULT_PARAMS, s: float = 1.0, inertia: float = 1.0
) -> SlipBranch:
    """Per-branch coefficients of ``Tfl/inertia`` for ``s = +1`` or ``-1``, see
    :class:`SlipBranch`."""
    if s not in (1.0, -1.0):
        raise ValueError(f"slip direction s must be +1 or -1, got {s!r}")
    c = stribeck_coefficients(params)
    return SlipBranch(
        s * (c.tsl / inertia),
        s * (c.t1 / inertia),
        s * (c.t2 / inertia),
        c.c1,
        c.c2,
        c.bl / inertia,
    )


def stribeck_magnitude(
    speed: ArrayLike, params: RotorParams = DEFAULT_PARAMS
) -> NDArray[np.float64]:
    """``Tsl + T1 tanh(w1|v|/2) + T2 tanh(w2|v|/2)``: the slip friction magnitude (13) [Nm],
    so that ``Tfl(v) = magnitude * sign(v) + bl v`` for ``v != 0``. Vectorised."""
    c = stribeck_coefficients(params)
    a = np.abs(np.asarray(speed, dtype=np.float64))
    return np.asarray(c.tsl + c.t1 * np.tanh(c.c1 * a) + c.t2 * np.tanh(c.c2 * a))


def stribeck_magnitude_slope(
    speed: ArrayLike, params: RotorParams = DEFAULT_PARAMS
) -> NDArray[np.float64]:
    """Derivative of :func:`stribeck_magnitude` with respect to ``|v|``:
    ``T1 (w1/2)(1 - tanh^2(w1|v|/2)) + T2 (w2/2)(1 - tanh^2(w2|v|/2))``. Vectorised."""
    p = params
    a = np.abs(np.asarray(speed, dtype=np.float64))
    return np.asarray(
        0.5 * p.T1 * p.w1 * _sech2(0.5 * p.w1 * a) + 0.5 * p.T2 * p.w2 * _sech2(0.5 * p.w2 * a)
    )


def _sech2(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """``sech^2(z) = 4 e/(1+e)^2``, ``e = exp(-2|z|)``: accurate to round-off relative to
    itself for every ``z`` (``1 - tanh^2`` cancels once ``tanh`` rounds towards 1)."""
    e = np.exp(-2.0 * np.abs(z))
    return np.asarray(4.0 * e / ((1.0 + e) * (1.0 + e)))


def friction_torque(
    omega: ArrayLike, params: RotorParams = DEFAULT_PARAMS
) -> NDArray[np.float64] | float:
    """Single-valued part of the friction law (13).

    Returns ``Tfl(omega)`` for ``omega != 0`` and ``0`` at ``omega == 0``, where the law is
    the whole interval ``[-Tsl, Tsl]`` (see :func:`friction_interval`).
    """
    w = np.asarray(omega, dtype=np.float64)
    out = stribeck_magnitude(w, params) * np.sign(w) + params.bl * w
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
    out = stribeck_magnitude_slope(omega, params) + params.bl
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class StribeckSlope:
    """Most negative slope of ``Tfl`` on ``omega != 0`` and where it is attained."""

    slope: float
    omega: float


def _slope_derivative(w: float, p: RotorParams) -> float:
    """``d^2 Tfl/dw^2`` for ``w > 0``: ``-2 sum_k T_k c_k^2 sech^2(c_k w) tanh(c_k w)``."""
    out = 0.0
    for t, c in ((p.T1, 0.5 * p.w1), (p.T2, 0.5 * p.w2)):
        e = math.exp(-2.0 * c * w)  # sech^2 = 4e/(1+e)^2, tanh = (1-e)/(1+e): no underflow
        out -= 2.0 * t * c * c * (4.0 * e / ((1.0 + e) * (1.0 + e))) * ((1.0 - e) / (1.0 + e))
    return out


def stribeck_min_slope(params: RotorParams = DEFAULT_PARAMS) -> StribeckSlope:
    """Most negative slope ``inf_{w != 0} dTfl/dw`` of the friction law (13), exact.

    For ``w > 0`` (the slope is even) ``s(w) = sum_k T_k c_k sech^2(c_k w) + bl`` with
    ``c_k = w_k/2``. Each term of ``s'(w)`` is ``-T_k`` times a positive bump
    ``c_k^2 phi(c_k w)``, ``phi = sech^2 tanh``, and ``log phi(e^x)`` is concave, so
    ``s'`` has at most one root on ``(0, inf)``. The infimum is therefore the smallest of
    ``s(0+) = T1 c1 + T2 c2 + bl``, ``s(inf) = bl`` and ``s`` at that root, which is
    bracketed by the signs of ``s'`` near 0 and far out and located by Brent's method to
    round-off (``StribeckSlope.omega``: where it is attained, ``0.0`` or ``inf`` for the
    limits). For Table I this is ``-0.0208614`` at ``|w| = 1.3369`` rad/s: the paper's
    ``m = -0.02`` is rounded towards zero, and with it ``Tfl - m*w`` is *not* monotone
    near ``|w| = 1.34`` rad/s.
    """
    p = params
    cands = [
        StribeckSlope(0.5 * (p.T1 * p.w1 + p.T2 * p.w2) + p.bl, 0.0),
        StribeckSlope(p.bl, math.inf),
    ]
    rates = [0.5 * w for w, t in ((p.w1, p.T1), (p.w2, p.T2)) if w > 0.0 and t != 0.0]
    if len(rates) == 2 and p.T1 * p.T2 < 0.0 and rates[0] != rates[1]:
        lo = 1e-8 / max(rates)  # c w <= 1e-8: s' has the sign of -(T1 c1^3 + T2 c2^3)
        hi = 30.0 / min(rates)  # the faster term is below e^-60 of the slower one
        glo, ghi = _slope_derivative(lo, p), _slope_derivative(hi, p)
        if glo < 0.0 < ghi:  # s decreases, then increases: an interior minimum
            w = float(brentq(_slope_derivative, lo, hi, args=(p,), xtol=1e-300, rtol=1e-15))
            cands.append(StribeckSlope(float(friction_slope(w, p)), w))
    return min(cands, key=lambda c: c.slope)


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
