"""Compiled kernel of the exact event-driven stepper (12)-(13) for N rotors.

:class:`CompiledRotorStepper` has the interface of
:class:`rotor_gym.batched.BatchedRotorStepper` (``advance(X, u, dt)`` on a ``(4, N)``
state) and runs the algorithm of the scalar :class:`rotor_gym.simulation.RotorStepper`
for every rotor in one compiled call (numba, ``cache=True``, ``nogil``):

* **fast pass** (control periods of one sub-step, the default ``dt = max_step``):
  branch-free loops over the rotors, vectorised by LLVM, take the two common cases of
  ``RotorStepper.step``: a slip step without a stop and without steep Stribeck terms (its
  RK4 fast path; the slipping rotors are gathered first when they are fewer than half),
  and a stick step that cannot reach the static level (end value within the level, and
  ``x2`` keeping its sign or the closed-form extremum of ``x1`` clearly below the level).
  The other rotors are flagged;
* **event pass**: every flagged rotor (and every rotor when ``dt`` needs several
  sub-steps) runs the complete scalar algorithm (modal stick solution with Newton
  breakaway times, RK4 slip with Hermite-started Newton stop times, the steep-Stribeck
  split, up to 64 switches per period), a line-by-line port of ``RotorStepper``.

The one difference from ``RotorStepper`` is ``tanh``: the Stribeck terms (13) use
:func:`fast_tanh` (pure arithmetic, so the fast pass vectorises; a ``libm`` call in a
loop keeps LLVM from vectorising it), within 3 ulp of ``math.tanh``. The states agree with
the scalar stepper to round-off (~1e-15 per period, ``tests/test_plant_kernel.py``);
stick decisions are the same exact tests (``x3 == 0.0`` stays exactly zero). Both passes
use the same functions, so which pass a rotor takes never changes its result (tested
bit for bit).

Without numba, or with ``ROTOR_GYM_JIT=0`` in the environment, :func:`plant_kernel` returns
``None`` and :func:`make_batched_stepper` gives the numpy
:class:`~rotor_gym.batched.BatchedRotorStepper` (same physics, slower).
"""

from __future__ import annotations

import cmath
import math
import os
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotor_gym.batched import BatchedRotorStepper
from rotor_gym.params import DEFAULT_PARAMS, RotorParams
from rotor_gym.roots import hermite_root
from rotor_gym.simulation import DEFAULT_MAX_STEP, STEEP_TOL, RotorStepper

__all__ = [
    "CompiledRotorStepper",
    "fast_tanh",
    "jit_enabled",
    "make_batched_stepper",
    "plant_kernel",
]

F64 = NDArray[np.float64]
_EPS = 2.220446049250313e-16
_MAX_EVENTS = 64  # per control period and rotor, as in RotorStepper

# the coefficient vector (filled in CompiledRotorStepper.__init__)
_A21, _A22, _B2, _A31, _K, _TSL, _C1, _C2 = 0, 1, 2, 3, 4, 5, 6, 7
_G0, _G1, _G2, _GB, _STEEP, _W1, _W2, _REP = 8, 9, 10, 11, 12, 13, 14, 15
_REAL = 16  # 1.0: real distinct stick eigenvalues
_NCOEF = 17


# ---------------------------------------------------------------------- the kernel
# Plain Python, compiled by numba (see plant_kernel()): every helper is rebound to its
# compiled version, so they call each other compiled (and _slip recursively, as there).


def fast_tanh(x: float) -> float:
    """``tanh(x)`` in pure arithmetic (no ``libm`` call, so loops over it vectorise),
    within 3 ulp of ``math.tanh`` (``tests/test_plant_kernel.py``).

    ``tanh|x| = -m/(2 + m)`` with ``m = expm1(-2|x|)`` (no cancellation, also for tiny
    ``x``); ``expm1(y) = 2^n (expm1(r) + 1) - 1`` with ``n = round(y / ln 2)``, the
    reduced ``r = y - n ln 2`` (Cody-Waite, ``|r| <= ln(2)/2``), ``expm1(r)`` by its Taylor
    polynomial to ``r^14`` (truncation below 1e-18 relative) and ``2^n`` (``-58 <= n <=
    0``) built from the bits of ``-n`` by exact selects. ``|x| >= 20`` gives ``+-1.0``
    (``math.tanh`` rounds to 1.0 from 19.06); NaN gives NaN."""
    a = abs(x)
    a = a if a < 20.0 else 20.0  # (NaN -> 20.0: the arithmetic below stays defined)
    y = -2.0 * a
    n = math.floor(y * 1.4426950408889634 + 0.5)
    r = (y - n * 6.93147180369123816490e-01) - n * 1.90821492927058770002e-10
    p = 1.0 / 87178291200.0
    p = 1.0 / 6227020800.0 + r * p
    p = 1.0 / 479001600.0 + r * p
    p = 1.0 / 39916800.0 + r * p
    p = 1.0 / 3628800.0 + r * p
    p = 1.0 / 362880.0 + r * p
    p = 1.0 / 40320.0 + r * p
    p = 1.0 / 5040.0 + r * p
    p = 1.0 / 720.0 + r * p
    p = 1.0 / 120.0 + r * p
    p = 1.0 / 24.0 + r * p
    p = 1.0 / 6.0 + r * p
    p = 0.5 + r * p
    pm1 = r + r * (r * p)  # expm1(r)
    m = int(-n)
    sc = 0.5 if m & 1 else 1.0
    sc *= 0.25 if m & 2 else 1.0
    sc *= 0.0625 if m & 4 else 1.0
    sc *= 0.00390625 if m & 8 else 1.0
    sc *= 1.52587890625e-05 if m & 16 else 1.0
    sc *= 2.3283064365386963e-10 if m & 32 else 1.0
    em = sc * pm1 + (sc - 1.0)  # expm1(y)
    t = -em / (2.0 + em)
    return math.copysign(t, x) if x == x else x  # (NaN in, NaN out)


def _rk4(
    c: Any, x1: float, x2: float, x3: float, u: float, s: float, h: float
) -> tuple[float, float, float, float, float, float, float, float]:
    """``RotorStepper._rk4``: one RK4 step in slip direction ``s``; the new state, the
    last-stage derivatives, the ``theta_l`` increment and ``x3'`` at the start."""
    a21, a22, b2, a31, c1, c2, gb = c[_A21], c[_A22], c[_B2], c[_A31], c[_C1], c[_C2], c[_GB]
    g0 = c[_G0] if s > 0.0 else -c[_G0]
    g1 = c[_G1] if s > 0.0 else -c[_G1]
    g2 = c[_G2] if s > 0.0 else -c[_G2]
    bu = b2 * u
    # (12): x1' = x2 - x3, x2' = a21 x1 + a22 x2 + b2 u, x3' = a31 x1 - Tfl(x3)/Jl, with
    # Tfl/Jl (13) on the branch sign(x3) = s: g0 + g1 tanh(c1 s x3) + g2 tanh(c2 s x3) + gb x3
    k1a = x2 - x3
    k1b = a21 * x1 + a22 * x2 + bu
    v = s * x3
    k1c = a31 * x1 - (g0 + g1 * fast_tanh(c1 * v) + g2 * fast_tanh(c2 * v) + gb * x3)
    hh = 0.5 * h
    y1, y2, y3 = x1 + hh * k1a, x2 + hh * k1b, x3 + hh * k1c
    k2a = y2 - y3
    k2b = a21 * y1 + a22 * y2 + bu
    v = s * y3
    k2c = a31 * y1 - (g0 + g1 * fast_tanh(c1 * v) + g2 * fast_tanh(c2 * v) + gb * y3)
    y1, y2, y3 = x1 + hh * k2a, x2 + hh * k2b, x3 + hh * k2c
    k3a = y2 - y3
    k3b = a21 * y1 + a22 * y2 + bu
    v = s * y3
    k3c = a31 * y1 - (g0 + g1 * fast_tanh(c1 * v) + g2 * fast_tanh(c2 * v) + gb * y3)
    y1, y2, y3 = x1 + h * k3a, x2 + h * k3b, x3 + h * k3c
    k4a = y2 - y3
    k4b = a21 * y1 + a22 * y2 + bu
    v = s * y3
    k4c = a31 * y1 - (g0 + g1 * fast_tanh(c1 * v) + g2 * fast_tanh(c2 * v) + gb * y3)
    h6 = h / 6.0
    return (
        x1 + h6 * (k1a + 2.0 * (k2a + k3a) + k4a),
        x2 + h6 * (k1b + 2.0 * (k2b + k3b) + k4b),
        x3 + h6 * (k1c + 2.0 * (k2c + k3c) + k4c),
        k4a,
        k4b,
        k4c,
        h6 * (x3 + 2.0 * (x3 + hh * k1c) + 2.0 * (x3 + hh * k2c) + y3),
        k1c,
    )


_rk4_inlined = _rk4  # compiled with inline="always" for the fast pass (plant_kernel)


def _pieces(c: Any, x3: float, n3: float, f0: float, d3: float, h: float) -> int:
    """``RotorStepper._pieces``: equal pieces a slip step needs for the steepness rule."""
    v = abs(f0) if abs(f0) > abs(d3) else abs(d3)
    v *= h
    v *= v
    e = v * v * h
    if e <= c[_STEEP]:
        return 1
    m = 0.0 if x3 * n3 <= 0.0 else min(abs(x3), abs(n3))
    t1 = fast_tanh(c[_C1] * m)
    t2 = fast_tanh(c[_C2] * m)
    e *= c[_W1] * (1.0 - t1 * t1) + c[_W2] * (1.0 - t2 * t2)
    if e <= STEEP_TOL:
        return 1
    return min(1 << 16, math.ceil((e / STEEP_TOL) ** 0.2 * 1.05))


def _slip(
    c: Any, x1: float, x2: float, x3: float, u: float, s: float, h: float
) -> tuple[float, float, float, float, float]:
    """``RotorStepper._slip`` (with ``_slip_pieces``): advance in slip for at most ``h``;
    ``(x1, x2, x3, dtheta_l, tau)``, ``tau < h`` where ``x3`` reached zero."""
    n1, n2, n3, _, _, d3, dth, f0 = _rk4(c, x1, x2, x3, u, s, h)
    v2 = f0 * f0 + d3 * d3
    h2 = h * h
    if v2 * v2 * (h2 * h2 * h) > c[_STEEP]:
        q = _pieces(c, x3, n3, f0, d3, h)
        if q > 1:
            hq = h / q
            t = 0.0
            acc = 0.0
            for j in range(q):
                x1, x2, x3, d, tau = _slip(c, x1, x2, x3, u, s, hq)
                acc += d
                if tau < hq:
                    return x1, x2, x3, acc, t + tau
                t += hq
                if j == q - 2:
                    hq = h - t
            return x1, x2, x3, acc, h
    if s * n3 > 0.0:
        return n1, n2, n3, dth, h
    if x3 == 0.0:
        return n1, n2, 0.0, dth, h
    t = h * hermite_root(x3, f0 * h, n3, d3 * h)
    lo, hi = 0.0, h
    m1, m2, mth = n1, n2, dth
    for _ in range(60):
        m1, m2, m3, e1, e2, e3, mth, _ = _rk4(c, x1, x2, x3, u, s, t)
        if s * m3 > 0.0:
            lo = t
        elif m3 != 0.0:
            hi = t
        else:
            return m1, m2, 0.0, mth, t
        delta = m3 / e3 if e3 != 0.0 else math.inf
        tn = t - delta
        if abs(delta) <= 1e-10 * h and lo <= tn <= hi:
            return m1 - delta * e1, m2 - delta * e2, 0.0, mth - delta * m3, tn
        if not (lo < tn < hi):
            tn = 0.5 * (lo + hi)
            if hi - lo <= 1e-15 * h:
                return m1, m2, 0.0, mth, t
        t = tn
    return m1, m2, 0.0, mth, t


def _stick_eval(
    c: Any, lam1: complex, lam2: complex, x1eq: float, mc1: complex, mc2: complex, t: float
) -> tuple[float, float, float]:
    """``RotorStepper._stick_eval``: ``(x1(t), x2(t), x2'(t))`` of the stick solution."""
    if c[_REP] != 0.0:
        lam = lam1
        e = cmath.exp(lam * t)
        x1 = x1eq + ((mc1 + mc2 * t) * e).real
        x2 = ((lam * (mc1 + mc2 * t) + mc2) * e).real
        dx2 = ((lam * lam * (mc1 + mc2 * t) + 2.0 * lam * mc2) * e).real
        return x1, x2, dx2
    e1 = cmath.exp(lam1 * t)
    e2 = cmath.exp(lam2 * t)
    return (
        x1eq + (mc1 * e1 + mc2 * e2).real,
        (lam1 * mc1 * e1 + lam2 * mc2 * e2).real,
        (lam1 * lam1 * mc1 * e1 + lam2 * lam2 * mc2 * e2).real,
    )


def _stick_root(
    c: Any, lam1: complex, lam2: complex, x1eq: float, mc1: complex, mc2: complex,
    which: int, sg: float, hi: float, t0: float, gtol: float,
) -> float:  # fmt: skip
    """:func:`rotor_gym.roots.newton_time` on ``[0, hi]`` for the two functions of
    ``RotorStepper._stick``: ``which == 0`` the extremum of ``x1`` (``sg x2(t)``),
    ``which == 1`` the threshold (``sg k x1(t) - Tsl``)."""
    k, tsl = c[_K], c[_TSL]
    lo = 0.0
    t = min(max(t0, lo), hi)
    for _ in range(60):
        a, v, acc = _stick_eval(c, lam1, lam2, x1eq, mc1, mc2, t)
        if which == 0:
            g, dg = sg * v, sg * acc
        else:
            g, dg = sg * k * a - tsl, sg * k * v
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


def _extremum_clear(
    c: Any, lam1: complex, lam2: complex, x1eq: float, mc1: complex, mc2: complex, h: float
) -> bool:
    """Real distinct eigenvalues: whether the extremum of ``x1`` inside ``[0, h]``, at the
    closed-form ``te = log(-lam2 mc2 / (lam1 mc1)) / (lam1 - lam2)``, stays clearly below
    the static level (relative margin 1e-9, far above round-off). Then the threshold is
    not touched and ``_stick`` needs no Newton iteration (the pre-filter of
    ``BatchedRotorStepper._extremum_may_hit``; same result)."""
    l1, l2, q1, q2 = lam1.real, lam2.real, mc1.real, mc2.real
    te = math.log(-(l2 * q2) / (l1 * q1)) / (l1 - l2)
    if not abs(te) < math.inf:  # (NaN or inf: no closed form)
        return False
    te = min(max(te, 0.0), h)
    xe = _stick_eval(c, lam1, lam2, x1eq, mc1, mc2, te)[0]
    return abs(c[_K] * xe) < c[_TSL] * (1.0 - 1e-9)


def _stick(
    c: Any, lam1: complex, lam2: complex, x1: float, x2: float, u: float, h: float
) -> tuple[float, float, float]:
    """``RotorStepper._stick``: advance in stick for at most ``h``; ``(x1, x2, tau)``,
    ``tau < h`` at breakaway."""
    k, tsl = c[_K], c[_TSL]
    x1eq = -c[_B2] * u / c[_A21]
    d1 = x1 - x1eq
    if c[_REP] != 0.0:
        mc1 = complex(d1)
        mc2 = x2 - lam1 * d1
    else:
        mc1 = (x2 - lam2 * d1) / (lam1 - lam2)
        mc2 = d1 - mc1
    e1, e2, _ = _stick_eval(c, lam1, lam2, x1eq, mc1, mc2, h)
    scale = abs(x1eq) + abs(mc1) + abs(mc2)
    side = 0.0
    if abs(k * e1) > tsl:
        side = 1.0 if e1 > 0.0 else -1.0
    elif x2 * e2 < 0.0:
        # x1 has an extremum inside: is the threshold touched (and left again)?
        if c[_REAL] != 0.0 and _extremum_clear(c, lam1, lam2, x1eq, mc1, mc2, h):
            return e1, e2, h
        vscale = abs(lam1 * mc1) + abs(lam2 * mc2)
        sg = 1.0 if x2 < 0.0 else -1.0
        te = _stick_root(c, lam1, lam2, x1eq, mc1, mc2, 0, sg, h, 0.5 * h, 8.0 * _EPS * vscale)
        xe, _, _ = _stick_eval(c, lam1, lam2, x1eq, mc1, mc2, te)
        if abs(k * xe) > tsl:
            side = 1.0 if xe > 0.0 else -1.0
            h = te
    if side == 0.0:
        return e1, e2, h
    g0 = side * k * x1 - tsl
    gh = side * k * _stick_eval(c, lam1, lam2, x1eq, mc1, mc2, h)[0] - tsl
    t0 = h * (-g0) / (gh - g0) if gh != g0 else 0.0
    gtol = 8.0 * _EPS * (k * scale + tsl)
    tau = _stick_root(c, lam1, lam2, x1eq, mc1, mc2, 1, side, h, t0, gtol)
    a, v, _ = _stick_eval(c, lam1, lam2, x1eq, mc1, mc2, tau)
    return a, v, tau


def _mode(c: Any, x1: float, x3: float) -> float:
    """``RotorStepper.mode``: ``0.0`` stick, ``+1.0``/``-1.0`` slip direction."""
    if x3 > 0.0:
        return 1.0
    if x3 < 0.0:
        return -1.0
    if abs(c[_K] * x1) <= c[_TSL]:
        return 0.0
    return 1.0 if x1 > 0.0 else -1.0


def _step_one(
    c: Any, lam1: complex, lam2: complex, x1: float, x2: float, x3: float,
    u: float, n_sub: int, h: float,
) -> tuple[float, float, float, float, bool]:  # fmt: skip
    """``RotorStepper.step`` without its fast path: ``n_sub`` sub-steps ``h`` with every
    switch; ``(x1, x2, x3, dtheta_l, ok)``, ``ok`` False after 64 switches in a sub-step."""
    k, tsl = c[_K], c[_TSL]
    mode = _mode(c, x1, x3)
    dtheta = 0.0
    for _ in range(n_sub):
        rem = h
        done = False
        for _event in range(_MAX_EVENTS):
            if mode == 0.0:
                x1, x2, tau = _stick(c, lam1, lam2, x1, x2, u, rem)
                if tau < rem:
                    mode = 1.0 if x1 > 0.0 else -1.0
            else:
                x1, x2, x3, dth, tau = _slip(c, x1, x2, x3, u, mode, rem)
                dtheta += dth
                if tau < rem:
                    if abs(k * x1) <= tsl:
                        mode = 0.0
                    else:
                        mode = 1.0 if x1 > 0.0 else -1.0
            if tau >= rem or rem - tau <= 1e-15:
                done = True
                break
            rem -= tau
        if not done:
            return x1, x2, x3, dtheta, False
    return x1, x2, x3, dtheta, True


def _slip_rows(
    c: Any, x1r: Any, x2r: Any, x3r: Any, u: Any, thr: Any, flag: Any, h: float,
    fast_t: float,
) -> None:  # fmt: skip
    """``RotorStepper.step``'s fast path for every element of the rows, in place and
    branch-free (the loop vectorises): a slip step without a stop and without steepness
    is taken (``flag = 0``), any other element keeps its state (``flag = 1``, ``thr = 0``)."""
    for i in range(x1r.size):
        x1 = x1r[i]
        x2 = x2r[i]
        x3 = x3r[i]
        s = 1.0 if x3 > 0.0 else -1.0
        n1, n2, n3, _, _, k4c, dth, k1c = _rk4_inlined(c, x1, x2, x3, u[i], s, h)
        ok = (x3 != 0.0) & (s * n3 > 0.0)
        ok &= (-fast_t < k1c) & (k1c < fast_t) & (-fast_t < k4c) & (k4c < fast_t)
        x1r[i] = n1 if ok else x1
        x2r[i] = n2 if ok else x2
        x3r[i] = n3 if ok else x3
        thr[i] = dth if ok else 0.0
        flag[i] = 0.0 if ok else 1.0  # (float: an int store here stalls the loop)


def _stick_end(
    b2: float, a21: float, l1: float, l2: float, dl: float, E1: float, E2: float,
    x1: float, x2: float, u: float,
) -> tuple[float, float, float, float, float]:  # fmt: skip
    """Modal coefficients ``(x1eq, mc1, mc2)`` and the end ``(x1, x2)`` of a stick step
    with ``E = exp(l h)`` (real distinct eigenvalues ``l1``, ``l2``, ``dl = l1 - l2``):
    ``_stick`` and ``_stick_eval`` in real arithmetic, which is their complex arithmetic
    with zero imaginary parts, bit for bit."""
    x1eq = -b2 * u / a21
    d1 = x1 - x1eq
    mc1 = (x2 - l2 * d1) / dl
    mc2 = d1 - mc1
    return x1eq, mc1, mc2, x1eq + (mc1 * E1 + mc2 * E2), l1 * mc1 * E1 + l2 * mc2 * E2


def _fast_pass(
    c: Any, l1: float, l2: float, E1: float, E2: float, X: Any, u: Any, h: float,
    fast_t: float, stick: bool, flag: Any,
) -> int:  # fmt: skip
    """The two common cases of a one-sub-step period for all rotors, in branch-free loops
    that vectorise (the slipping rotors gathered when they are fewer than half): slip
    without stop or steepness (``RotorStepper.step``'s fast path)
    and, with ``stick`` (real distinct eigenvalues ``l1``, ``l2``; ``E = exp(l h)``),
    stick within the level (``_stick`` without an event; real arithmetic, which is the
    complex arithmetic of ``_stick_eval`` with zero imaginary parts, bit for bit; a stuck
    rotor whose ``x1`` has an extremum inside is kept when :func:`_extremum_clear`, in a
    scalar loop). Rotors in no such case keep their state and get ``flag = 1``; returns
    their number."""
    n = X.shape[1]
    b2, a21, k, tsl = c[_B2], c[_A21], c[_K], c[_TSL]
    x1r, x2r, x3r, thr = X[0], X[1], X[2], X[3]
    dl = l1 - l2
    # slip and stick in separate loops (one fused loop ran 4x slower)
    slipping = 0
    for i in range(n):
        slipping += 0 if x3r[i] == 0.0 else 1
    if 2 * slipping >= n:  # mostly slip: every rotor through the loop, in place
        _slip_rows(c, x1r, x2r, x3r, u, thr, flag, h, fast_t)
    else:  # gather the slipping rotors into contiguous rows, then scatter back
        idx = np.empty(slipping, dtype=np.int64)
        G = np.empty((6, slipping))
        j = 0
        for i in range(n):
            thr[i] = 0.0
            flag[i] = 1.0
            if x3r[i] != 0.0:
                idx[j] = i
                j += 1
        for j in range(slipping):
            i = idx[j]
            G[0, j] = x1r[i]
            G[1, j] = x2r[i]
            G[2, j] = x3r[i]
            G[3, j] = u[i]
        _slip_rows(c, G[0], G[1], G[2], G[3], G[4], G[5], h, fast_t)
        for j in range(slipping):
            i = idx[j]
            x1r[i] = G[0, j]
            x2r[i] = G[1, j]
            x3r[i] = G[2, j]
            thr[i] = G[4, j]
            flag[i] = G[5, j]
    if stick:
        for i in range(n):  # stick: the modal solution over h (as _stick, _stick_eval)
            x1 = x1r[i]
            x2 = x2r[i]
            _, _, _, e1, e2 = _stick_end(b2, a21, l1, l2, dl, E1, E2, x1, x2, u[i])
            ok = (x3r[i] == 0.0) & (abs(k * x1) <= tsl)
            ok &= (abs(k * e1) <= tsl) & (x2 * e2 >= 0.0)
            x1r[i] = e1 if ok else x1
            x2r[i] = e2 if ok else x2
            flag[i] = 0.0 if ok else flag[i]
        lam1, lam2 = complex(l1), complex(l2)
        for i in range(n):  # stuck with an extremum inside: the closed-form test (scalar)
            x1 = x1r[i]
            x2 = x2r[i]
            if flag[i] != 0.0 and x3r[i] == 0.0 and abs(k * x1) <= tsl:
                x1eq, mc1, mc2, e1, e2 = _stick_end(b2, a21, l1, l2, dl, E1, E2, x1, x2, u[i])
                if abs(k * e1) <= tsl and x2 * e2 < 0.0:
                    if _extremum_clear(c, lam1, lam2, x1eq, complex(mc1), complex(mc2), h):
                        x1r[i] = e1
                        x2r[i] = e2
                        flag[i] = 0.0
    m = 0.0
    for i in range(n):
        m += flag[i]
    return int(m)


def _advance(
    c: Any, lam: Any, X: Any, u: Any, n_sub: int, h: float, fast_t: float,
    E: Any, flag: Any,
) -> int:  # fmt: skip
    """Advance all rotors by ``n_sub`` sub-steps ``h`` (in place, ``X[3]`` := the angle
    increment). ``fast_t > 0`` enables the fast pass (one sub-step; ``E``: ``exp(lam h)``).
    Returns -1, or the index of a rotor with more than 64 switches in a sub-step (the
    rotors before it are advanced, it and the rest are not)."""
    n = X.shape[1]
    lam1, lam2 = lam[0], lam[1]
    if fast_t > 0.0:
        real = c[_REAL] != 0.0
        m = _fast_pass(c, lam1.real, lam2.real, E[0].real, E[1].real, X, u, h, fast_t, real, flag)
        if m == 0:
            return -1
    else:
        for i in range(n):
            flag[i] = 1.0
    for i in range(n):
        if flag[i] != 0.0:
            x1, x2, x3, dth, ok = _step_one(
                c, lam1, lam2, X[0, i], X[1, i], X[2, i], u[i], n_sub, h
            )
            if not ok:
                return i
            X[0, i] = x1
            X[1, i] = x2
            X[2, i] = x3
            X[3, i] = dth
    return -1


# ---------------------------------------------------------------------- compilation
# inlined where called (a call inside a loop keeps LLVM from vectorising it)
_INLINE = ("fast_tanh", "_stick_end")
_HELPERS = (
    "fast_tanh", "_rk4", "_pieces", "_slip", "_stick_eval", "_stick_root", "_extremum_clear",
    "_stick_end", "_stick", "_mode", "_step_one", "_slip_rows", "_fast_pass",
)  # fmt: skip
_KERNEL: Callable[..., int] | None = None
_JIT: bool | None = None


def jit_enabled() -> bool:
    """Whether the compiled plant kernel is in use (numba importable, ``ROTOR_GYM_JIT``
    not 0)."""
    plant_kernel()
    return bool(_JIT)


def plant_kernel() -> Callable[..., int] | None:
    """The compiled ``advance(c, lam, X, u, n_sub, h, fast_t, E, flag) -> int`` (see
    :func:`_advance`), or ``None`` without numba or with ``ROTOR_GYM_JIT=0``.

    Compilation is lazy (first call) and cached on disk by numba (``cache=True``).
    """
    global _KERNEL, _JIT
    if _JIT is not None:
        return _KERNEL
    if os.environ.get("ROTOR_GYM_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
        _JIT = False
        return None
    try:
        import numba
    except ImportError as exc:  # a broken install: say so once, keep working
        warnings.warn(
            f"numba is not importable ({exc}); the vector env falls back to the numpy "
            "stepper (same physics, slower). Install numba to restore speed.",
            RuntimeWarning,
            stacklevel=3,
        )
        _JIT = False
        return None
    jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
    g = globals()
    g["hermite_root"] = jit(hermite_root)
    g["_rk4_inlined"] = inline(_rk4)
    for name in _HELPERS:
        g[name] = (inline if name in _INLINE else jit)(g[name])
    _KERNEL = jit(_advance)
    _JIT = True
    return _KERNEL


class CompiledRotorStepper:
    """Exact event-driven stepper for N rotors sharing one parameter set, compiled.

    Same interface and results as :class:`rotor_gym.batched.BatchedRotorStepper`
    (``advance(X, u, dt)``, ``X (4, N)`` float64 C-contiguous), the algorithm of
    :class:`rotor_gym.simulation.RotorStepper` per rotor (module docstring).

    Parameters
    ----------
    params : RotorParams, optional
        Rotor parameters (Table I by default), shared by all rotors.
    max_step : float, optional
        Largest sub-step [s] of a control period (default 0.01 s).

    Attributes
    ----------
    fast_pass : bool
        ``True`` (default): the vectorised fast pass takes the common cases. ``False``
        runs every rotor through the event pass (the same results bit for bit, slower;
        for tests and diagnosis).

    Raises
    ------
    ValueError
        If ``params`` is not a :class:`RotorParams` or ``max_step`` is not finite and > 0.
    RuntimeError
        If the compiled kernel is not available (see :func:`plant_kernel`).
    """

    def __init__(
        self, params: RotorParams = DEFAULT_PARAMS, max_step: float = DEFAULT_MAX_STEP
    ) -> None:
        kernel = plant_kernel()
        if kernel is None:
            raise RuntimeError(
                "the compiled plant kernel is not available (numba missing or "
                "ROTOR_GYM_JIT=0); use rotor_gym.batched.BatchedRotorStepper"
            )
        self._kernel = kernel
        sc = self._scalar = RotorStepper(params, max_step)  # validates, holds coefficients
        self.params = sc.params
        self.max_step = sc.max_step
        c = np.zeros(_NCOEF)
        c[[_A21, _A22, _B2, _A31, _K, _TSL, _C1, _C2]] = (
            sc.a21, sc.a22, sc.b2, sc.a31, sc.k_theta, sc.tsl, sc.c1, sc.c2,
        )  # fmt: skip
        c[[_G0, _G1, _G2, _GB]] = (sc._g0, sc._g1, sc._g2, sc._gb)
        c[[_STEEP, _W1, _W2, _REP]] = (sc._steep_lim, sc._w1, sc._w2, float(sc.repeated))
        c[_REAL] = float(not sc.repeated and sc.lam1.imag == 0.0 and sc.lam2.imag == 0.0)
        c.setflags(write=False)
        self._c = c
        self._lam = np.array([sc.lam1, sc.lam2], dtype=np.complex128)
        self._E = np.zeros(2, dtype=np.complex128)
        self._dt = math.nan  # the control period the cached values below are for
        self._nsub, self._h, self._fast_t = 1, 0.0, 0.0
        self._flag = np.zeros(0)
        self.fast_pass = True

    def _period(self, dt: float) -> None:
        """Sub-steps, their length, the fast-path bound and ``exp(lam h)`` for ``dt``
        (the numbers ``RotorStepper.step`` forms)."""
        sc = self._scalar
        n_sub = max(1, math.ceil(dt / sc.h_max - 1e-9))
        h = dt / n_sub
        self._nsub, self._h, self._dt = n_sub, h, dt
        # fast pass only where RotorStepper.step has its fast path (dt <= h_max)
        self._fast_t = (sc._steep_lim / dt**5) ** 0.25 if dt <= sc.h_max else 0.0
        self._E[:] = (cmath.exp(sc.lam1 * h), cmath.exp(sc.lam2 * h))

    def advance(self, X: F64, u: F64, dt: float) -> None:
        """Advance all rotors in place by the control period ``dt`` with ``u`` [V] held.

        As :meth:`rotor_gym.batched.BatchedRotorStepper.advance` (rows ``x1, x2, x3``
        updated, row 3 overwritten with the lower-disc angle increment). No validation
        (hot path).

        Raises
        ------
        RuntimeError
            More than 64 stick/slip switches in one sub-step (a Zeno guard).
        """
        if dt != self._dt:
            self._period(float(dt))
        n = X.shape[1]
        if self._flag.size < n:
            self._flag = np.zeros(n)
        bad = self._kernel(
            self._c, self._lam, X, u, self._nsub, self._h, self._fast_t if self.fast_pass else 0.0,
            self._E, self._flag,
        )  # fmt: skip
        if bad >= 0:
            raise RuntimeError(
                f"rotor {bad}: more than {_MAX_EVENTS} stick/slip switches in one step"
            )


def make_batched_stepper(
    params: RotorParams = DEFAULT_PARAMS, max_step: float = DEFAULT_MAX_STEP, kind: str = "auto"
) -> CompiledRotorStepper | BatchedRotorStepper:
    """A batched stepper: ``kind="auto"`` the fastest available
    (:class:`CompiledRotorStepper`, or :class:`rotor_gym.batched.BatchedRotorStepper`
    without the kernel), ``"compiled"`` or ``"numpy"`` that one.

    Raises
    ------
    ValueError
        For another ``kind`` (or invalid ``params``/``max_step``).
    RuntimeError
        For ``kind="compiled"`` without the kernel.
    """
    if kind not in ("auto", "compiled", "numpy"):
        raise ValueError(f"stepper must be 'auto', 'compiled' or 'numpy', got {kind!r}")
    if kind == "compiled" or (kind == "auto" and plant_kernel() is not None):
        return CompiledRotorStepper(params, max_step)
    return BatchedRotorStepper(params, max_step)
