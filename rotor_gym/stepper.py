"""The exact event-driven stepper of the rotor (12) with the set-valued friction law (13).

This module is the one statement of the algorithm. Its functions are plain Python over
floats and a coefficient vector (:func:`stepper_coefficients`); :mod:`rotor_gym.plant_kernel`
runs them compiled by numba, or as they are without numba (``ROTOR_GYM_JIT=0``). The
scalar :class:`~rotor_gym.simulation.RotorStepper` calls :func:`step`, the batched
:class:`~rotor_gym.batched.BatchedRotorStepper` calls :func:`advance`.

The vector field is smooth inside each of three modes, so the stepper is event driven:

* **stick** (``x3 == 0`` and ``|k_theta x1| <= Tsl``, :func:`stuck`): the lower disc is
  at rest, ``x3`` is exactly ``0.0`` and ``(x1, x2)`` follow a linear ODE with constant
  input, solved in closed form (modal solution of the 2x2 system; real, complex or
  repeated eigenvalues). The stick ends when ``|k_theta x1|`` reaches ``Tsl``; that
  instant is located by safeguarded Newton on the closed-form ``x1(t)`` (to round-off);
* **slip** ``s = +1`` / ``s = -1`` (``sign(x3) = s``, or ``x3 == 0`` with the string
  torque beyond the static level): the smooth ODE with ``Tfl(x3)`` on the branch ``s`` is
  integrated with classical RK4. When ``x3`` reaches zero the stop time is located by
  Newton on the RK4 step length (started at the root of the cubic Hermite interpolant),
  ``x3`` is set to exactly ``0.0`` and the next mode is decided by the stick test.

Each control period ``dt`` (input held) is split into sub-steps of at most ``h_max``
(``max_step``, shortened for stiff parameters: :data:`STIFFNESS_STEP`), and a slip
sub-step that crosses the steep Stribeck region fast is split further
(:data:`STEEP_TOL`), so the accuracy does not depend on ``dt``. The mode is read off the
state at the start of a period; inside it each switch is an explicit transition, so
round-off at a switching instant cannot re-trigger it. Nothing is smoothed:
``sign(x3)`` is never evaluated at ``x3 == 0``.

Two passes, one result: :func:`advance` first takes the two common cases of a
one-sub-step period (slip without stop or steepness, stick within the level) for all
rotors in branch-free loops that vectorise, then runs every other rotor through the full
algorithm (:func:`_period_events`). Both use the same functions, so the pass a rotor takes
never changes its numbers. ``tanh`` of the Stribeck terms is :func:`fast_tanh` (pure
arithmetic, so those loops vectorise; a ``libm`` call keeps LLVM from vectorising them).

Torques on the discs and rotors with parameters of their own: :func:`step_torques` adds
torques on either disc, held over the period, exactly (the lower-disc torque moves the
twist coordinate). :func:`advance` takes one coefficient vector shared by all rotors or
one per rotor (the columns of one ``(N_COEF, N)`` array, so that its fast pass vectorises
in both layouts: :func:`_column`), and optional torques, with the numbers of
:func:`step_torques`: the N-rotor algorithm is written once for every case.
"""

from __future__ import annotations

import cmath
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotor_gym.friction import slip_branch
from rotor_gym.params import RotorParams, check_params
from rotor_gym.validation import real_number

__all__ = [
    "DEFAULT_MAX_STEP",
    "MAX_EVENTS",
    "MAX_SUBSTEPS",
    "STEEP_TOL",
    "STIFFNESS_STEP",
    "advance",
    "check_substeps",
    "fast_tanh",
    "h_max",
    "hermite_root",
    "mode",
    "period_columns",
    "step",
    "step_torques",
    "stepper_coefficients",
    "stuck",
]

#: Largest internal step of the RK4 slip integration [s].
DEFAULT_MAX_STEP = 0.01
#: Stability rule: sub-steps of at most ``STIFFNESS_STEP / rho`` [s], ``rho`` the bound
#: :attr:`RotorParams.stiffness` on the Jacobian of (12) (classical RK4 is stable for
#: ``h |lambda| < 2.78``; 0.1 keeps the linear part accurate to ~1e-7 per step). Table I:
#: rho = 8.9 /s, inactive at 10 ms.
STIFFNESS_STEP = 0.1
#: Accuracy rule where the Stribeck terms are steep: a slip sub-step whose estimate of the
#: local RK4 error of the ``tanh`` terms (:func:`_pieces`) exceeds this [rad/s] is split
#: into equal pieces. The paper run (estimate <= 4.3e-8) stays below it.
STEEP_TOL = 1e-7
#: Error constant of that estimate: Simpson/RK4 ``h^5/2880`` times ``max |tanh^(4)| ~ 4``.
_STEEP_K = 4.0 / 2880.0
#: Zeno guard: stick/slip switches allowed in one sub-step; far above anything physical.
MAX_EVENTS = 64
#: Bounded work per step: sub-steps allowed in one control period.
MAX_SUBSTEPS = 100_000
_EPS = 2.220446049250313e-16

# The coefficient vector of one parameter set (stepper_coefficients), by index:
_A21, _A22, _B2, _A31 = 0, 1, 2, 3  # linear part of (12)
_K, _TSL = 4, 5  # the stick test |k_theta x1| <= Tsl of (13)
# Tfl/Jl of (13) on the branch s = +1, in the order of friction.SlipBranch
# (tsl, t1, t2, c1, c2, bl as in friction.StribeckCoefficients, the torques over Jl)
_G0, _G1, _G2, _C1, _C2, _GB = 6, 7, 8, 9, 10, 11
_STEEP, _W1, _W2 = 12, 13, 14  # the steepness rule (_pieces)
_L1R, _L1I, _L2R, _L2I = 15, 16, 17, 18  # stick eigenvalues lam1, lam2
_REP, _REAL = 19, 20  # 1.0: repeated eigenvalue; 1.0: real distinct eigenvalues
_HMAX = 21  # largest sub-step [s]
_KM = 22  # motor constant km (the added torques of step_torques as a voltage)
N_COEF = 23


def h_max(params: RotorParams, max_step: float) -> float:
    """The largest sub-step used [s]: ``max_step``, or ``STIFFNESS_STEP / rho`` for a stiff
    parameter set (``rho`` = :attr:`RotorParams.stiffness`)."""
    return min(max_step, STIFFNESS_STEP / params.stiffness)


def stepper_coefficients(params: RotorParams, max_step: float = DEFAULT_MAX_STEP) -> NDArray[Any]:
    """The coefficient vector the stepper's functions read, for one parameter set.

    Raises
    ------
    ValueError
        If ``params`` is not a :class:`RotorParams` or ``max_step`` is not finite and > 0.
    """
    p = check_params(params)
    ms = real_number("max_step", max_step, positive=True)
    a21, a22, b2 = -p.k_theta / p.Ju, -p.bup / p.Ju, p.km / p.Ju
    g0, g1, g2, c1, c2, gb = slip_branch(p, 1.0, p.Jl)
    # steepness estimate of the tanh terms: K |T_k/Jl| c_k^4 (see _pieces); the cheap
    # bound v^4 h^5 (w1 + w2) <= STEEP_TOL as v^4 h^5 <= steep
    w1 = _STEEP_K * abs(g1) * c1**4
    w2 = _STEEP_K * abs(g2) * c2**4
    steep = STEEP_TOL / (w1 + w2) if w1 + w2 > 0.0 else math.inf
    # stick subsystem z = (x1, x2): z' = [[0, 1], [a21, a22]] z + [0, b2] u; eigenvalues
    # of s^2 - a22 s - a21 = 0 (a21 < 0, so never zero)
    disc = cmath.sqrt(a22 * a22 + 4.0 * a21)
    lam1, lam2 = 0.5 * (a22 + disc), 0.5 * (a22 - disc)
    repeated = abs(lam1 - lam2) <= 1e-9 * max(1.0, abs(lam1))
    real = not repeated and lam1.imag == 0.0 and lam2.imag == 0.0
    c = np.zeros(N_COEF)
    c[[_A21, _A22, _B2, _A31, _K, _TSL]] = (a21, a22, b2, p.k_theta / p.Jl, p.k_theta, p.Tsl)
    c[[_G0, _G1, _G2, _C1, _C2, _GB]] = (g0, g1, g2, c1, c2, gb)
    c[[_STEEP, _W1, _W2]] = (steep, w1, w2)
    c[[_L1R, _L1I, _L2R, _L2I]] = (lam1.real, lam1.imag, lam2.real, lam2.imag)
    c[[_REP, _REAL]] = (float(repeated), float(real))
    c[_HMAX] = h_max(p, ms)
    c[_KM] = p.km
    c.setflags(write=False)
    return c


def check_substeps(dt: float, h_max: float) -> int:
    """Sub-steps of a control period ``dt`` with sub-steps of at most ``h_max`` [s].

    Raises
    ------
    ValueError
        If that is more than :data:`MAX_SUBSTEPS` (naming ``dt`` and ``max_step``).
    """
    n = dt / h_max
    if not n <= MAX_SUBSTEPS:
        raise ValueError(
            f"dt = {dt!r} s needs {n:.3g} sub-steps of at most {h_max!r} s (max_step, "
            f"shortened for stiff parameters); at most {MAX_SUBSTEPS} per control period "
            "are allowed: use a shorter dt or a longer max_step"
        )
    return max(1, math.ceil(n - 1e-9))


# ---------------------------------------------------------------------- the algorithm


def fast_tanh(x: float) -> float:
    """``tanh(x)`` in pure arithmetic (no ``libm`` call, so loops over it vectorise),
    within 3 ulp of ``math.tanh``.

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


def hermite_root(p0: float, m0: float, p1: float, m1: float) -> float:
    """Root in ``[0, 1]`` of the cubic Hermite polynomial with values ``p0, p1`` and
    (scaled) slopes ``m0, m1`` at 0 and 1, where ``p0`` and ``p1`` differ in sign (or
    ``p1 == 0``). Newton from the secant guess, safeguarded by bisection, to ``1e-12``:
    the start of the stop-time Newton iteration on the RK4 step length."""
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
        if g == 0.0:
            return t
        if s * g > 0.0:
            lo = t
        else:
            hi = t
        tn = t - g / dg if dg != 0.0 else 0.5 * (lo + hi)
        if abs(tn - t) < 1e-12 and lo <= tn <= hi:  # converged (also onto a bracket end)
            return tn
        if not (lo < tn < hi):
            tn = 0.5 * (lo + hi)
        if abs(tn - t) < 1e-12:
            return tn
        t = tn
    return t


def stuck(c: Any, x1: float) -> bool:
    """The static level (13): the string torque ``k_theta x1`` is within ``[-Tsl, Tsl]``."""
    return abs(c[_K] * x1) <= c[_TSL]


def mode(c: Any, x1: float, x3: float) -> float:
    """Mode of a state: ``0.0`` stick, ``+1.0``/``-1.0`` slip direction (at ``x3 == 0``
    beyond the static level: breakaway in the direction of the string torque)."""
    if x3 > 0.0:
        return 1.0
    if x3 < 0.0:
        return -1.0
    if stuck(c, x1):
        return 0.0
    return 1.0 if x1 > 0.0 else -1.0


def _rk4(
    c: Any, x1: float, x2: float, x3: float, u: float, s: float, h: float
) -> tuple[float, float, float, float, float, float, float, float]:
    """One RK4 step in slip direction ``s``: the new state, the last-stage derivatives
    (for Newton and the event correction), the increment of ``theta_l`` (its derivative is
    ``x3``) and ``x3'`` at the start (for the steepness rule)."""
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


_rk4_inline = _rk4  # compiled inlined into the vectorised loops (plant_kernel)


def _slip_fast(
    c: Any, x1: float, x2: float, x3: float, u: float, h: float, fast_t: float
) -> tuple[float, float, float, float, bool]:
    """A slip step without a stop and without steep Stribeck terms, branch-free:
    ``(x1, x2, x3, dtheta_l, ok)``; ``ok`` False (state unchanged, ``dtheta_l = 0``) for
    any other case. ``fast_t`` is the bound ``(steep / h^5)^(1/4)`` on ``|x3'|``, the
    cheap bound of :func:`_pieces`."""
    s = 1.0 if x3 > 0.0 else -1.0
    n1, n2, n3, _, _, k4c, dth, k1c = _rk4_inline(c, x1, x2, x3, u, s, h)
    ok = (x3 != 0.0) & (s * n3 > 0.0)
    ok &= (-fast_t < k1c) & (k1c < fast_t) & (-fast_t < k4c) & (k4c < fast_t)
    # selects, not branches: the loops over this function vectorise
    return (n1 if ok else x1), (n2 if ok else x2), (n3 if ok else x3), (dth if ok else 0.0), ok


def _pieces(c: Any, x3: float, n3: float, f0: float, d3: float, h: float) -> int:
    """Number of equal pieces a slip step ``h`` from ``x3`` to ``n3`` needs (1: none).

    The RK4 local error of a Stribeck term ``G tanh(c x3(t))`` (13) is about
    ``K G (c v h)^4 h`` times ``sech^2(c x3)`` (``v = |x3'|``, ``K = 4/2880``): large
    only where the disc crosses the steep region ``|x3| <~ 1/c`` fast. Above
    :data:`STEEP_TOL` the step is split so that each piece meets it (the error scales
    with ``h^5``). A cheap bound without the ``sech^2`` decides the common case."""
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
    """Advance in slip direction ``s`` for at most ``h``: ``(x1, x2, x3, dtheta_l, tau)``;
    ``tau < h`` means ``x3`` reached zero at ``tau`` (then ``x3 == 0.0`` exactly). A steep
    step is done as equal pieces, each checked again, up to the first stop."""
    n1, n2, n3, _, _, d3, dth, f0 = _rk4(c, x1, x2, x3, u, s, h)
    v2 = f0 * f0 + d3 * d3  # >= max(f0^2, d3^2): a cheaper, conservative bound
    h2 = h * h
    if v2 * v2 * (h2 * h2 * h) > c[_STEEP]:  # the cheap bound of _pieces failed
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
                    hq = h - t  # the last piece ends exactly at h
            return x1, x2, x3, acc, h
    if s * n3 > 0.0:
        return n1, n2, n3, dth, h
    if x3 == 0.0:
        # Leaving zero speed, x3 grows like |k_theta x2| t^2/(2 Jl): a non-positive end
        # value is round-off over a vanishing interval, or grazing of the static level.
        # Either way the disc is (still) at rest at the end of the interval.
        return n1, n2, 0.0, dth, h
    # x3 reaches 0 inside (0, h]. Start: root of the cubic Hermite interpolant of x3.
    t = h * hermite_root(x3, f0 * h, n3, d3 * h)
    lo, hi = 0.0, h
    m1, m2, mth = n1, n2, dth
    # Newton on tau -> x3(RK4 step of length tau), bracketed; once the update is below
    # 1e-10 h the state is corrected to first order (error ~ update^2, i.e. round-off).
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
    """``(x1(t), x2(t), x2'(t))`` of the stick solution
    ``x1(t) = x1eq + mc1 e^{lam1 t} + mc2 e^{lam2 t}`` (repeated root:
    ``x1eq + (mc1 + mc2 t) e^{lam t}``)."""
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
    """Safeguarded Newton on ``[0, hi]`` (bisection whenever a step leaves the bracket)
    for a function that changes sign from ``<= 0`` to ``> 0``: ``which == 0`` the
    extremum of ``x1`` (``sg x2(t)``), ``which == 1`` the threshold
    (``sg k_theta x1(t) - Tsl``). Stops at round-off, or once ``|g| <= gtol``, the
    rounding error of ``g`` itself (iterating further only chases noise)."""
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
    not touched and :func:`_stick` needs no Newton iteration."""
    l1, l2, q1, q2 = lam1.real, lam2.real, mc1.real, mc2.real
    r = -(l2 * q2) / (l1 * q1) if l1 * q1 != 0.0 else 0.0
    if not 0.0 < r < math.inf:  # (round-off at a vanishing extremum: no closed form)
        return False
    te = math.log(r) / (l1 - l2)
    te = min(max(te, 0.0), h)
    xe = _stick_eval(c, lam1, lam2, x1eq, mc1, mc2, te)[0]
    return abs(c[_K] * xe) < c[_TSL] * (1.0 - 1e-9)


def _stick(
    c: Any, lam1: complex, lam2: complex, x1: float, x2: float, u: float, h: float
) -> tuple[float, float, float]:
    """Advance in stick for at most ``h``: ``(x1, x2, tau)``; ``tau < h`` means the static
    level was reached at ``tau`` (breakaway)."""
    k, tsl = c[_K], c[_TSL]
    x1eq = -c[_B2] * u / c[_A21]  # = km u / k_theta
    d1 = x1 - x1eq
    if c[_REP] != 0.0:
        mc1 = complex(d1)
        mc2 = x2 - lam1 * d1
    else:  # mc1 + mc2 = d1, lam1 mc1 + lam2 mc2 = x2
        mc1 = (x2 - lam2 * d1) / (lam1 - lam2)
        mc2 = d1 - mc1
    e1, e2, _ = _stick_eval(c, lam1, lam2, x1eq, mc1, mc2, h)
    # rounding error of the closed form (|x1eq| = km|u|/k_theta can be ~100 rad)
    scale = abs(x1eq) + abs(mc1) + abs(mc2)
    side = 0.0  # the side on which the threshold is crossed, if any
    if abs(k * e1) > tsl:  # (not "not stuck": a NaN end stays on this side)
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
    # linear interpolation of the threshold crossing as the Newton start
    g0 = side * k * x1 - tsl
    gh = side * k * _stick_eval(c, lam1, lam2, x1eq, mc1, mc2, h)[0] - tsl
    t0 = h * (-g0) / (gh - g0) if gh != g0 else 0.0
    gtol = 8.0 * _EPS * (k * scale + tsl)
    tau = _stick_root(c, lam1, lam2, x1eq, mc1, mc2, 1, side, h, t0, gtol)
    a, v, _ = _stick_eval(c, lam1, lam2, x1eq, mc1, mc2, tau)
    return a, v, tau


def _period_events(
    c: Any, x1: float, x2: float, x3: float, u: float, n_sub: int, h: float
) -> tuple[float, float, float, float, bool]:
    """``n_sub`` sub-steps ``h`` with every switch: ``(x1, x2, x3, dtheta_l, ok)``, ``ok``
    False after :data:`MAX_EVENTS` switches in a sub-step (a Zeno guard; also what a
    non-finite state gives)."""
    lam1 = complex(c[_L1R], c[_L1I])
    lam2 = complex(c[_L2R], c[_L2I])
    md = mode(c, x1, x3)
    dtheta = 0.0
    for _ in range(n_sub):
        rem = h
        done = False
        for _event in range(MAX_EVENTS):
            if md == 0.0:
                x1, x2, tau = _stick(c, lam1, lam2, x1, x2, u, rem)
                if tau < rem:
                    md = 1.0 if x1 > 0.0 else -1.0  # breakaway (13): |k x1| = Tsl
            else:
                x1, x2, x3, dth, tau = _slip(c, x1, x2, x3, u, md, rem)
                dtheta += dth
                if tau < rem:
                    # x3 reached zero (exactly 0.0): stick, or reverse through zero
                    md = 0.0 if stuck(c, x1) else (1.0 if x1 > 0.0 else -1.0)
            if tau >= rem or rem - tau <= 1e-15:
                done = True
                break
            rem -= tau
        if not done:
            return x1, x2, x3, dtheta, False
    return x1, x2, x3, dtheta, True


def _period(c: Any, dt: float) -> tuple[int, float, float]:
    """Sub-steps ``n_sub`` of length ``h`` for the control period ``dt``, and the bound
    ``fast_t`` of :func:`_slip_fast` (``0.0``: no fast path, the period has several
    sub-steps)."""
    hmax = c[_HMAX]
    n_sub = max(1, math.ceil(dt / hmax - 1e-9))
    h = dt / n_sub
    d5 = dt**5
    fast_t = (c[_STEEP] / d5) ** 0.25 if dt <= hmax and d5 > 0.0 else 0.0
    return n_sub, h, fast_t


def step(
    c: Any, x1: float, x2: float, x3: float, u: float, dt: float
) -> tuple[float, float, float, float, bool]:
    """Advance one rotor by the control period ``dt`` with ``u`` [V] held:
    ``(x1, x2, x3, dtheta_l, ok)`` (``dtheta_l``: change of the lower-disc angle; ``ok``
    False: more than :data:`MAX_EVENTS` switches in a sub-step, or a non-finite state)."""
    n_sub, h, fast_t = _period(c, dt)
    if fast_t > 0.0 and x3 != 0.0:
        n1, n2, n3, dth, ok = _slip_fast(c, x1, x2, x3, u, h, fast_t)
        if ok:
            return n1, n2, n3, dth, True
    return _period_events(c, x1, x2, x3, u, n_sub, h)


def step_torques(
    c: Any, x1: float, x2: float, x3: float, u: float, tu: float, tl: float, dt: float
) -> tuple[float, float, float, float, bool]:
    """:func:`step` with the torques ``tu`` on the upper and ``tl`` on the lower disc
    [N m] added to (12), held over the period like ``u``::

        x2' = (km u + tu - k_theta x1 - bup x2) / Ju
        x3' in (k_theta x1 + tl - Tfl(x3)) / Jl        (stick while |k_theta x1 + tl| <= Tsl)

    In the twist coordinate ``z1 = x1 + tl/k_theta`` this is (12) itself with the input
    ``u + (tu + tl)/km`` (``z1' = x1'``, ``k_theta x1 + tl = k_theta z1``): the string
    carries the lower-disc torque, so the stick test, the breakaway level and the slip
    dynamics all include it, and :func:`step` in ``z1`` is exact over the period (stick
    in closed form, switches located to round-off). Zero torques are :func:`step` itself,
    bit for bit."""
    if tu == 0.0 and tl == 0.0:
        return step(c, x1, x2, x3, u, dt)
    shift = tl / c[_K]
    n1, n2, n3, dth, ok = step(c, x1 + shift, x2, x3, u + (tu + tl) / c[_KM], dt)
    return n1 - shift, n2, n3, dth, ok


def _column(C: Any, i: int) -> Any:
    """Rotor ``i``'s column of ``C`` (for reading): ``C`` itself where it is one vector
    shared by all rotors (1-D), else ``C[:, i]``. Compiled, the choice is made once, at
    compile time (:mod:`rotor_gym.plant_kernel`), so every loop over the rotors is one
    loop for both layouts and vectorises for both. In plain Python the column is a list
    of floats, as :func:`rotor_gym.plant_kernel.kernel` gives it (numpy's scalar complex
    arithmetic differs from Python's in the last bits)."""
    if isinstance(C, np.ndarray):
        return (C[:, i] if C.ndim == 2 else C).tolist()
    return C


def _entry(C: Any, k: int, i: int) -> float:
    """Entry ``k`` of rotor ``i``'s column of ``C`` (see :func:`_column`), read without
    making a column (a view costs a reference count per rotor in the compiled loops)."""
    return float(C[k, i] if isinstance(C, np.ndarray) and C.ndim == 2 else C[k])


def _take(C: Any, i: Any) -> Any:
    """The columns ``i`` (an index array) of ``C`` as a new ``(rows, len(i))`` array;
    ``C`` itself where it is shared by all rotors (see :func:`_column`)."""
    return C[:, i] if isinstance(C, np.ndarray) and C.ndim == 2 else C


def _slip_rows(
    C: Any, P: Any, x1r: Any, x2r: Any, x3r: Any, u: Any, thr: Any, flag: Any, h: float
) -> None:
    """:func:`_slip_fast` for every element of the rows (rotor ``i`` on the coefficients
    ``_column(C, i)`` and the bound ``_column(P, i)[0]``), in place and branch-free (the
    loop vectorises): a taken element gets ``flag = 0``, any other keeps its state
    (``flag = 1``, ``thr = 0``)."""
    for i in range(x1r.size):
        c = _column(C, i)
        ft = _column(P, i)[0]
        n1, n2, n3, dth, ok = _slip_fast(c, x1r[i], x2r[i], x3r[i], u[i], h, ft)
        x1r[i] = n1
        x2r[i] = n2
        x3r[i] = n3
        thr[i] = dth
        flag[i] = 0.0 if ok else 1.0  # (float: an int store here stalls the loop)


def _stick_end(
    b2: float, a21: float, l1: float, l2: float, dl: float, E1: float, E2: float,
    x1: float, x2: float, u: float,
) -> tuple[float, float, float, float, float]:  # fmt: skip
    """Modal coefficients ``(x1eq, mc1, mc2)`` and the end ``(x1, x2)`` of a stick step
    with ``E = exp(l h)`` (real distinct eigenvalues ``l1``, ``l2``, ``dl = l1 - l2``):
    :func:`_stick` and :func:`_stick_eval` in real arithmetic, which is their complex
    arithmetic with zero imaginary parts, bit for bit."""
    x1eq = -b2 * u / a21
    d1 = x1 - x1eq
    mc1 = (x2 - l2 * d1) / dl
    mc2 = d1 - mc1
    return x1eq, mc1, mc2, x1eq + (mc1 * E1 + mc2 * E2), l1 * mc1 * E1 + l2 * mc2 * E2


def _gather_slip(C: Any, P: Any, X: Any, u: Any, h: float, flag: Any) -> None:
    """:func:`_slip_rows` over the rotors with ``x3 != 0``, gathered into contiguous rows
    first (with their coefficient and period columns) when they are fewer than half (a
    loop over all rotors costs the same per rotor, slipping or not); every other rotor
    gets ``flag = 1``."""
    n = X.shape[1]
    x1r, x2r, x3r, thr = X[0], X[1], X[2], X[3]
    slipping = 0
    for i in range(n):
        slipping += 0 if x3r[i] == 0.0 else 1
    if 2 * slipping >= n:  # mostly slip: every rotor through the loop, in place
        _slip_rows(C, P, x1r, x2r, x3r, u, thr, flag, h)
        return
    idx = np.empty(slipping, dtype=np.int64)
    j = 0
    for i in range(n):
        thr[i] = 0.0
        flag[i] = 1.0
        if x3r[i] != 0.0:
            idx[j] = i
            j += 1
    G = np.empty((6, slipping))
    for j in range(slipping):
        i = idx[j]
        G[0, j] = x1r[i]
        G[1, j] = x2r[i]
        G[2, j] = x3r[i]
        G[3, j] = u[i]
    _slip_rows(_take(C, idx), _take(P, idx), G[0], G[1], G[2], G[3], G[4], G[5], h)
    for j in range(slipping):
        i = idx[j]
        x1r[i] = G[0, j]
        x2r[i] = G[1, j]
        x3r[i] = G[2, j]
        thr[i] = G[4, j]
        flag[i] = G[5, j]


def _stick_rows(C: Any, P: Any, X: Any, u: Any, h: float, flag: Any) -> None:
    """Every stuck rotor of a one-sub-step period (``_column(P, i)[0] > 0``) with real
    distinct eigenvalues whose stick step cannot reach the static level (end value within
    it, and ``x2`` keeping its sign or the closed-form extremum of ``x1`` clearly below
    it) is advanced (``flag = 0``): the modal solution over ``h`` with the exponentials
    of :func:`period_columns`, branch-free; the rotors with an extremum inside in a
    scalar loop."""
    x1r, x2r, x3r = X[0], X[1], X[2]
    n = x1r.size
    for i in range(n):
        c = _column(C, i)
        p = _column(P, i)
        x1 = x1r[i]
        x2 = x2r[i]
        l1, l2 = c[_L1R], c[_L2R]
        _, _, _, e1, e2 = _stick_end(c[_B2], c[_A21], l1, l2, l1 - l2, p[1], p[2], x1, x2, u[i])
        ok = (flag[i] != 0.0) & (x3r[i] == 0.0) & (p[0] > 0.0) & (c[_REAL] != 0.0)
        ok &= stuck(c, x1) & stuck(c, e1) & (x2 * e2 >= 0.0)
        x1r[i] = e1 if ok else x1
        x2r[i] = e2 if ok else x2
        flag[i] = 0.0 if ok else flag[i]
    for i in range(n):
        if flag[i] == 0.0 or x3r[i] != 0.0:  # (before the columns: the rare case is cheap)
            continue
        c = _column(C, i)
        p = _column(P, i)
        x1 = float(x1r[i])  # (Python floats in plain Python: numpy's complex ops differ)
        x2 = float(x2r[i])
        if not p[0] > 0.0 or c[_REAL] == 0.0 or not stuck(c, x1):
            continue
        l1, l2 = c[_L1R], c[_L2R]
        x1eq, mc1, mc2, e1, e2 = _stick_end(
            c[_B2], c[_A21], l1, l2, l1 - l2, p[1], p[2], x1, x2, float(u[i])
        )
        if stuck(c, e1) and x2 * e2 < 0.0:
            if _extremum_clear(c, complex(l1), complex(l2), x1eq, complex(mc1), complex(mc2), h):
                x1r[i] = e1
                x2r[i] = e2
                flag[i] = 0.0


def period_columns(C: Any, dt: float, P: Any) -> None:
    """What :func:`advance` needs per coefficient column ``_column(C, i)`` for the control
    period ``dt``, computed once into ``_column(P, i)`` (``P`` of shape ``(3, N)`` for
    ``(N_COEF, N)`` columns, ``(3,)`` for one shared vector): ``[0]`` the bound
    ``fast_t`` of :func:`_period` (0: several sub-steps, no fast pass), ``[1]``, ``[2]``
    the stick step's ``exp(lam1 dt)``, ``exp(lam2 dt)`` of :func:`_stick_rows` (real
    distinct eigenvalues and one sub-step; else 0)."""
    Q = P.reshape(3, P.size // 3)  # one column per rotor, or the one shared column
    for i in range(Q.shape[1]):
        c = _column(C, i)
        ft = _period(c, dt)[2]
        Q[0, i] = ft
        if ft > 0.0 and c[_REAL] != 0.0:  # one sub-step: h = dt / 1 = dt
            Q[1, i] = cmath.exp(complex(c[_L1R]) * dt).real
            Q[2, i] = cmath.exp(complex(c[_L2R]) * dt).real
        else:
            Q[1, i] = 0.0
            Q[2, i] = 0.0


def advance(
    C: Any, P: Any, X: Any, u: Any, D: Any, dt: float, fast: bool, W: Any
) -> int:  # fmt: skip
    """Advance N rotors (the columns of ``X``, rows ``x1, x2, x3``) in place by the
    control period ``dt`` with ``u`` held; row 3 of ``X`` := the lower-disc angle
    increment. Rotor ``i`` runs :func:`step_torques` on the coefficients
    ``_column(C, i)`` with the torques ``D[0, i]`` (upper disc) and ``D[1, i]`` (lower
    disc) [N m]:

    * ``C``: one coefficient vector for all rotors (``(N_COEF,)``), or one column per
      rotor (``(N_COEF, N)``: rotors with parameters of their own);
    * ``P``: :func:`period_columns` of ``C`` for this ``dt`` (``(3,)`` or ``(3, N)``);
    * ``D``: ``(2, N)`` torques, or ``None`` for none (:func:`step` itself);
    * ``fast``: the fast pass (:func:`_gather_slip`, :func:`_stick_rows`) for the rotors
      with one-sub-step periods, which never changes a number; ``W``: ``(3, N)`` work
      space, its row 2 marks the rotors left to the event pass.

    Returns -1, or the index of the first rotor whose period failed (see :func:`step`);
    ``X`` is then partly advanced (the shell restores it)."""
    n = X.shape[1]
    ue, shift, flag = W[0], W[1], W[2]
    if D is None:
        ue[:n] = u[:n]
    else:  # the twist coordinate of the torques (step_torques), branch-free
        for i in range(n):
            tu = D[0, i]
            tl = D[1, i]
            on = (tu != 0.0) | (tl != 0.0)
            sh = tl / _entry(C, _K, i)
            x1 = X[0, i]
            X[0, i] = x1 + sh if on else x1
            ue[i] = u[i] + (tu + tl) / _entry(C, _KM, i) if on else u[i]
            shift[i] = sh if on else 0.0
    one_sub = False  # any rotor with a one-sub-step period (the fast pass applies)
    for i in range(P.size // 3):
        one_sub |= _entry(P, 0, i) > 0.0
    if fast and one_sub:  # one-sub-step periods have h = dt / 1 = dt
        _gather_slip(C, P, X, ue, dt, flag)
        _stick_rows(C, P, X, ue, dt, flag)
    else:
        for i in range(n):
            flag[i] = 1.0
    for i in range(n):
        if flag[i] != 0.0:
            c = _column(C, i)
            n_sub, h, _ = _period(c, dt)
            x1, x2, x3, dth, ok = _period_events(
                c, float(X[0, i]), float(X[1, i]), float(X[2, i]), float(ue[i]), n_sub, h
            )
            if not ok:
                return i
            X[0, i] = x1
            X[1, i] = x2
            X[2, i] = x3
            X[3, i] = dth
    if D is not None:
        for i in range(n):
            if shift[i] != 0.0:
                X[0, i] = X[0, i] - shift[i]
    return -1
