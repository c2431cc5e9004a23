"""Exact simulation of the rotor (12) with the set-valued friction law (13).

The vector field is smooth inside each of three modes, so the simulator is event driven:

* **stick** (``x3 == 0`` and ``|k_theta x1| <= Tsl``): the lower disc is at rest, ``x3`` is
  exactly ``0.0`` and ``(x1, x2)`` follow a *linear* ODE with constant input, which is
  solved in closed form (modal solution of the 2x2 system). The stick ends when
  ``|k_theta x1|`` reaches ``Tsl``; that instant is located by Newton's method on the
  closed-form ``x1(t)`` (to round-off).
* **slip** ``s = +1`` / ``s = -1`` (``sign(x3) = s``, or ``x3 == 0`` with the string torque
  beyond the static level): the smooth ODE with ``Tfl(x3) = (...) s + bl x3`` is integrated
  with the classical 4th-order Runge-Kutta method. When ``x3`` crosses zero the crossing
  time is located by Newton's method on the RK4 solution as a function of the step length,
  ``x3`` is set to exactly ``0.0`` and the next mode is decided by the stick condition.

Each control period ``dt`` (input held constant) is split into sub-steps of at most
``max_step`` so the accuracy does not depend on ``dt``. With the defaults the state error
against a tolerance-1e-12 event-driven reference stays below 1e-6 (see
``scripts/bench_env.py``). That reference integrator (scipy ``solve_ivp`` DOP853 with
event location, the ``"accurate"`` mode) lives in :mod:`rotor_gym.reference`;
:func:`simulate_reference` and :func:`reference_step` are re-exported here. The friction
law's coefficients come from :mod:`rotor_gym.friction`, the root finders from
:mod:`rotor_gym.roots`.

Nothing here is smoothed: ``sign(x3)`` is never evaluated at ``x3 == 0``.
"""

from __future__ import annotations

import cmath
import math
from functools import lru_cache
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotor_gym.friction import slip_branch, stribeck_coefficients
from rotor_gym.params import DEFAULT_PARAMS, RotorParams
from rotor_gym.reference import reference_step, simulate_reference
from rotor_gym.roots import hermite_root, newton_time
from rotor_gym.validation import check_params, real_array, real_number

__all__ = [
    "DEFAULT_MAX_STEP",
    "STEEP_TOL",
    "STIFFNESS_STEP",
    "Method",
    "RotorStepper",
    "get_stepper",
    "reference_step",
    "simulate",
    "simulate_reference",
    "stiffness",
    "transition",
]
# reference_step / simulate_reference: re-exported from rotor_gym.reference

Method = Literal["event", "accurate"]

#: Largest internal step of the RK4 slip integration [s].
DEFAULT_MAX_STEP = 0.01
_EPS = 2.220446049250313e-16
_MAX_EVENTS = 64  # per control period; far above anything physical
#: Stability rule: sub-steps of at most ``STIFFNESS_STEP / rho`` [s], ``rho`` the bound of
#: :func:`stiffness` (classical RK4 is stable for ``h |lambda| < 2.78``; 0.1 keeps the
#: linear part accurate to ~1e-7 per step). Table I: rho = 8.9 /s, inactive at 10 ms.
STIFFNESS_STEP = 0.1
#: Accuracy rule where the Stribeck terms are steep: a slip sub-step whose estimate of the
#: local RK4 error of the ``tanh`` terms (see ``RotorStepper._pieces``) exceeds this [rad/s]
#: is split into equal pieces. The paper run (estimate <= 4.3e-8) stays below it.
STEEP_TOL = 1e-7
#: Error constant of that estimate: Simpson/RK4 ``h^5/2880`` times ``max |tanh^(4)| ~ 4``.
_STEEP_K = 4.0 / 2880.0


def stiffness(params: RotorParams = DEFAULT_PARAMS) -> float:
    """Bound ``rho`` [1/s] on the Jacobian of (12), :attr:`RotorParams.stiffness`."""
    return params.stiffness


class RotorStepper:
    """Precomputed coefficients and the exact event-driven stepper for one ``RotorParams``.

    Scalar, allocation-free code (plain floats) because it sits in ``env.step``.
    Use :func:`get_stepper` to share one instance per parameter set.
    """

    def __init__(self, params: RotorParams = DEFAULT_PARAMS, max_step: float = DEFAULT_MAX_STEP):
        p = check_params(params)
        self.params = p
        self.max_step = real_number("max_step", max_step, positive=True)
        #: largest sub-step actually used: max_step, or less for a stiff parameter set
        self.h_max = min(self.max_step, STIFFNESS_STEP / stiffness(p))
        self.a21 = -p.k_theta / p.Ju
        self.a22 = -p.bup / p.Ju
        self.b2 = p.km / p.Ju
        self.a31 = p.k_theta / p.Jl
        self.inv_jl = 1.0 / p.Jl
        self.k_theta = p.k_theta
        #: the law (13) in tanh form (friction.py): tsl, t1, t2, c1 = w1/2, c2 = w2/2, bl
        self.friction = stribeck_coefficients(p)
        self.tsl = p.Tsl
        self.c1, self.c2 = self.friction.c1, self.friction.c2
        # Tfl/Jl on the slip branch s = +1 (RK4 hot path; s = -1 flips g0, g1, g2)
        self._g0, self._g1, self._g2, _, _, self._gb = slip_branch(p, 1.0, p.Jl)
        # steepness estimate of the tanh terms: K |T_k/Jl| c_k^4 (see _pieces)
        self._w1 = _STEEP_K * abs(self._g1) * self.c1**4
        self._w2 = _STEEP_K * abs(self._g2) * self.c2**4
        self._wsum = self._w1 + self._w2
        # the cheap bound v^4 h^5 wsum <= STEEP_TOL as v^4 h^5 <= _steep_lim (hot path)
        self._steep_lim = STEEP_TOL / self._wsum if self._wsum > 0.0 else math.inf
        self._fast_dt = 0.0  # the step length the fast path's bound below is for
        self._fast_t = 0.0  # (_steep_lim / dt^5)^(1/4): the bound on |x3'| for that dt
        # RK4 coefficients as tuples (one attribute load on the hot path)
        self._rk4_coef = (self.a21, self.a22, self.b2, self.a31, self.c1, self.c2, self._gb)
        self._branch_pos = (self._g0, self._g1, self._g2)
        self._branch_neg = (-self._g0, -self._g1, -self._g2)
        # Stick subsystem z = (x1, x2): z' = [[0, 1], [a21, a22]] z + [0, b2] u.
        # Eigenvalues of s^2 - a22 s - a21 = 0 (a21 < 0, so never zero).
        disc = cmath.sqrt(self.a22 * self.a22 + 4.0 * self.a21)
        self.lam1 = 0.5 * (self.a22 + disc)
        self.lam2 = 0.5 * (self.a22 - disc)
        self.repeated = abs(self.lam1 - self.lam2) <= 1e-9 * max(1.0, abs(self.lam1))
        self._set_cache(self.h_max)

    def _set_cache(self, t: float) -> None:
        """Cache ``exp(lam_i t)`` for the usual stick sub-step length ``t``."""
        self._cache_t = t
        self._cache_e1 = cmath.exp(self.lam1 * t)
        self._cache_e2 = cmath.exp(self.lam2 * t)

    # ------------------------------------------------------------------ stick phase
    def _stick_modal(self, x1: float, x2: float, u: float) -> tuple[float, complex, complex]:
        """Coefficients of ``x1(t) = x1eq + mc1 e^{lam1 t} + mc2 e^{lam2 t}`` (or the repeated
        root form ``x1eq + (mc1 + mc2 t) e^{lam t}``)."""
        x1eq = -self.b2 * u / self.a21  # = km u / k_theta
        d1 = x1 - x1eq
        if self.repeated:
            lam = self.lam1
            return x1eq, complex(d1), x2 - lam * d1
        # mc1 + mc2 = d1, lam1 mc1 + lam2 mc2 = x2
        mc1 = (x2 - self.lam2 * d1) / (self.lam1 - self.lam2)
        return x1eq, mc1, d1 - mc1

    def _stick_eval(
        self, modal: tuple[float, complex, complex], t: float
    ) -> tuple[float, float, float]:
        """``(x1(t), x2(t), x2'(t))`` of the stick solution."""
        x1eq, mc1, mc2 = modal
        if t == self._cache_t and not self.repeated:
            e1, e2 = self._cache_e1, self._cache_e2
            l1, l2 = self.lam1, self.lam2
            return (
                x1eq + (mc1 * e1 + mc2 * e2).real,
                (l1 * mc1 * e1 + l2 * mc2 * e2).real,
                (l1 * l1 * mc1 * e1 + l2 * l2 * mc2 * e2).real,
            )
        if self.repeated:
            lam = self.lam1
            e = cmath.exp(lam * t)
            x1 = x1eq + ((mc1 + mc2 * t) * e).real
            x2 = ((lam * (mc1 + mc2 * t) + mc2) * e).real
            dx2 = ((lam * lam * (mc1 + mc2 * t) + 2.0 * lam * mc2) * e).real
            return x1, x2, dx2
        e1 = cmath.exp(self.lam1 * t)
        e2 = cmath.exp(self.lam2 * t)
        l1, l2 = self.lam1, self.lam2
        return (
            x1eq + (mc1 * e1 + mc2 * e2).real,
            (l1 * mc1 * e1 + l2 * mc2 * e2).real,
            (l1 * l1 * mc1 * e1 + l2 * l2 * mc2 * e2).real,
        )

    def _stick(self, x1: float, x2: float, u: float, h: float) -> tuple[float, float, float]:
        """Advance in stick for at most ``h``. Returns ``(x1, x2, tau)``; ``tau < h`` means
        the static level was reached at ``tau`` (breakaway)."""
        k, tsl = self.k_theta, self.tsl
        modal = self._stick_modal(x1, x2, u)
        e1, e2, _ = self._stick_eval(modal, h)
        # rounding error of the closed form (|x1eq| = km|u|/k_theta can be ~100 rad)
        scale = abs(modal[0]) + abs(modal[1]) + abs(modal[2])
        # sign of the side on which the threshold is crossed (if any)
        side = 0.0
        if abs(k * e1) > tsl:
            side = 1.0 if e1 > 0.0 else -1.0
        elif x2 * e2 < 0.0:
            # x1 has an extremum inside: check it (threshold touched and left again?)
            def dfun(t: float) -> tuple[float, float]:
                _, v, a = self._stick_eval(modal, t)
                return (v if x2 < 0.0 else -v), (a if x2 < 0.0 else -a)

            vscale = abs(self.lam1 * modal[1]) + abs(self.lam2 * modal[2])
            te = newton_time(dfun, 0.0, h, 0.5 * h, 8.0 * _EPS * vscale)
            xe, _, _ = self._stick_eval(modal, te)
            if abs(k * xe) > tsl:
                side = 1.0 if xe > 0.0 else -1.0
                h = te
        if side == 0.0:
            return e1, e2, h

        def gfun(t: float) -> tuple[float, float]:
            a, v, _ = self._stick_eval(modal, t)
            return side * k * a - tsl, side * k * v

        # linear interpolation of the threshold crossing as the Newton start
        g0 = side * k * x1 - tsl
        gh = side * k * self._stick_eval(modal, h)[0] - tsl
        t0 = h * (-g0) / (gh - g0) if gh != g0 else 0.0
        tau = newton_time(gfun, 0.0, h, t0, 8.0 * _EPS * (k * scale + tsl))
        a, v, _ = self._stick_eval(modal, tau)
        return a, v, tau

    # ------------------------------------------------------------------- slip phase
    def _rk4(
        self, x1: float, x2: float, x3: float, u: float, s: float, h: float
    ) -> tuple[float, float, float, float, float, float, float, float]:
        """One RK4 step in slip direction ``s``.

        Returns the new state ``(x1, x2, x3)``, the last-stage derivative estimate
        ``(x1', x2', x3')`` at the end (for Newton and the event correction), the
        increment of the lower-disc angle ``theta_l`` (its derivative is ``x3``) and ``x3'``
        at the start (for the steepness rule)."""
        a21, a22, b2, a31, c1, c2, gb = self._rk4_coef
        bu = b2 * u
        # Tfl(x)/Jl of (13) on the branch sign(x) = s: g0 + g1 tanh + g2 tanh + gb x
        g0, g1, g2 = self._branch_pos if s > 0.0 else self._branch_neg
        th = math.tanh
        # (12): x1' = x2 - x3, x2' = a21 x1 + a22 x2 + b2 u, x3' = a31 x1 - Tfl(x3)/Jl
        k1a = x2 - x3
        k1b = a21 * x1 + a22 * x2 + bu
        v = s * x3
        k1c = a31 * x1 - (g0 + g1 * th(c1 * v) + g2 * th(c2 * v) + gb * x3)
        hh = 0.5 * h
        y1, y2, y3 = x1 + hh * k1a, x2 + hh * k1b, x3 + hh * k1c
        k2a = y2 - y3
        k2b = a21 * y1 + a22 * y2 + bu
        v = s * y3
        k2c = a31 * y1 - (g0 + g1 * th(c1 * v) + g2 * th(c2 * v) + gb * y3)
        y1, y2, y3 = x1 + hh * k2a, x2 + hh * k2b, x3 + hh * k2c
        k3a = y2 - y3
        k3b = a21 * y1 + a22 * y2 + bu
        v = s * y3
        k3c = a31 * y1 - (g0 + g1 * th(c1 * v) + g2 * th(c2 * v) + gb * y3)
        y1, y2, y3 = x1 + h * k3a, x2 + h * k3b, x3 + h * k3c
        k4a = y2 - y3
        k4b = a21 * y1 + a22 * y2 + bu
        v = s * y3
        k4c = a31 * y1 - (g0 + g1 * th(c1 * v) + g2 * th(c2 * v) + gb * y3)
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

    def _slip(
        self, x1: float, x2: float, x3: float, u: float, s: float, h: float
    ) -> tuple[float, float, float, float, float]:
        """Advance in slip direction ``s`` for at most ``h``. Returns
        ``(x1, x2, x3, dtheta_l, tau)``; ``tau < h`` means ``x3`` reached zero at ``tau``
        (then ``x3 == 0.0`` exactly)."""
        rk4 = self._rk4
        n1, n2, n3, _, _, d3, dth, f0 = rk4(x1, x2, x3, u, s, h)
        v2 = f0 * f0 + d3 * d3  # >= max(f0^2, d3^2): a cheaper, conservative bound
        h2 = h * h
        if v2 * v2 * (h2 * h2 * h) > self._steep_lim:  # cheap bound of _pieces failed
            q = self._pieces(x3, n3, f0, d3, h)
            if q > 1:
                return self._slip_pieces(x1, x2, x3, u, s, h, q)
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
        # Newton on tau -> x3(RK4 step of length tau), bracketed; once the update is below
        # 1e-10 h the state is corrected to first order (error ~ update^2, i.e. round-off).
        for _ in range(60):
            m1, m2, m3, e1, e2, e3, mth, _ = rk4(x1, x2, x3, u, s, t)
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
        return m1, m2, 0.0, mth, t  # pragma: no cover - Newton always converges

    def _pieces(self, x3: float, n3: float, f0: float, d3: float, h: float) -> int:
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
        if e <= self._steep_lim:
            return 1
        m = 0.0 if x3 * n3 <= 0.0 else min(abs(x3), abs(n3))
        t1 = math.tanh(self.c1 * m)
        t2 = math.tanh(self.c2 * m)
        e *= self._w1 * (1.0 - t1 * t1) + self._w2 * (1.0 - t2 * t2)
        if e <= STEEP_TOL:
            return 1
        return min(1 << 16, math.ceil((e / STEEP_TOL) ** 0.2 * 1.05))

    def _slip_pieces(
        self, x1: float, x2: float, x3: float, u: float, s: float, h: float, q: int
    ) -> tuple[float, float, float, float, float]:
        """:meth:`_slip` over ``h`` as ``q`` equal pieces (each checked again), stopping at
        the first piece in which ``x3`` reaches zero. Same returns as :meth:`_slip`."""
        hq = h / q
        t = 0.0
        dth = 0.0
        for j in range(q):
            x1, x2, x3, d, tau = self._slip(x1, x2, x3, u, s, hq)
            dth += d
            if tau < hq:
                return x1, x2, x3, dth, t + tau
            t += hq
            if j == q - 2:
                hq = h - t  # the last piece ends exactly at h
        return x1, x2, x3, dth, h

    # ---------------------------------------------------------------------- public
    def mode(self, x1: float, x3: float) -> float:
        """Mode of a state: ``0.0`` stick, ``+1.0``/``-1.0`` slip direction."""
        if x3 > 0.0:
            return 1.0
        if x3 < 0.0:
            return -1.0
        if abs(self.k_theta * x1) <= self.tsl:
            return 0.0
        return 1.0 if x1 > 0.0 else -1.0  # breakaway: string torque beyond the static level

    def advance_substep(
        self, x1: float, x2: float, x3: float, dtheta: float, u: float, mode: float, rem: float
    ) -> tuple[float, float, float, float, float]:
        """Advance by ``rem`` (at most one sub-step) from a state in ``mode``, handling every
        stick/slip switch inside. Returns the state, the accumulated angle increment
        ``dtheta`` and the mode at the end. Shared by :meth:`step` and the batched stepper
        (which uses it for small subsets of rotors, bit for bit the scalar result)."""
        k, tsl = self.k_theta, self.tsl
        for _event in range(_MAX_EVENTS):
            if mode == 0.0:
                x1, x2, tau = self._stick(x1, x2, u, rem)
                if tau < rem:
                    mode = 1.0 if x1 > 0.0 else -1.0  # breakaway (13): |k x1| = Tsl
            else:
                x1, x2, x3, dth, tau = self._slip(x1, x2, x3, u, mode, rem)
                dtheta += dth
                if tau < rem:
                    # x3 reached zero (exactly 0.0): stick, or reverse through zero
                    if abs(k * x1) <= tsl:
                        mode = 0.0
                    else:
                        mode = 1.0 if x1 > 0.0 else -1.0
            if tau >= rem or rem - tau <= 1e-15:
                return x1, x2, x3, dtheta, mode
            rem -= tau
        raise RuntimeError(f"more than {_MAX_EVENTS} stick/slip switches in one step")

    finish = advance_substep  # the former name, kept for callers

    def step(
        self, x1: float, x2: float, x3: float, u: float, dt: float
    ) -> tuple[float, float, float, float]:
        """Advance the exact solution by ``dt`` with the input ``u`` [V] held constant.

        Returns ``(x1, x2, x3, dtheta_l)``: the new state and the change of the lower-disc
        angle over the period (integrated with the same RK4 stages; 0 while stuck).

        The mode is read off the state at the start; inside the period each switch is an
        explicit transition (stick -> slip at breakaway, slip -> stick or reversal when
        ``x3`` reaches zero), so round-off at a switching instant cannot re-trigger it.
        """
        u = float(u)  # numpy scalars would make the scalar arithmetic below 3x slower
        if x3 != 0.0 and dt <= self.h_max:
            # fast path, one sub-step in slip without a switch (the common case)
            s = 1.0 if x3 > 0.0 else -1.0
            n1, n2, n3, _, _, d3, dth, f0 = self._rk4(x1, x2, x3, u, s, dt)
            if s * n3 > 0.0:
                if dt != self._fast_dt:
                    self._fast_dt, self._fast_t = dt, (self._steep_lim / dt**5) ** 0.25
                t = self._fast_t
                # not steep: max(|f0|, |d3|)^4 dt^5 < _steep_lim, the cheap bound of _pieces
                if -t < f0 < t and -t < d3 < t:
                    return n1, n2, n3, dth
        n_sub = max(1, math.ceil(dt / self.h_max - 1e-9))
        h_sub = dt / n_sub
        if h_sub != self._cache_t:
            self._set_cache(h_sub)
        mode = self.mode(x1, x3)
        dtheta = 0.0
        for _ in range(n_sub):
            x1, x2, x3, dtheta, mode = self.advance_substep(x1, x2, x3, dtheta, u, mode, h_sub)
        return x1, x2, x3, dtheta


@lru_cache(maxsize=64)
def get_stepper(
    params: RotorParams = DEFAULT_PARAMS, max_step: float = DEFAULT_MAX_STEP
) -> RotorStepper:
    """Shared :class:`RotorStepper` per (frozen, hashable) parameter set."""
    return RotorStepper(params, max_step)


def transition(
    state: ArrayLike,
    u: float,
    dt: float,
    params: RotorParams = DEFAULT_PARAMS,
    max_step: float = DEFAULT_MAX_STEP,
) -> NDArray[np.float64]:
    """Pure transition function: the exact state after ``dt`` with input ``u`` [V] held.

    Raises ``ValueError`` (naming the argument) for a state that is not a finite
    ``(3,)`` array of real numbers, a non-real or non-finite ``u``, or ``dt <= 0``."""
    x = real_array("state", state, (3,))
    uf = real_number("u", u)
    dtf = real_number("dt", dt, positive=True)
    st = get_stepper(check_params(params), real_number("max_step", max_step, positive=True))
    return np.array(st.step(float(x[0]), float(x[1]), float(x[2]), uf, dtf)[:3])


def simulate(
    x0: ArrayLike,
    u: ArrayLike,
    dt: float,
    params: RotorParams = DEFAULT_PARAMS,
    method: Method = "event",
    max_step: float = DEFAULT_MAX_STEP,
) -> NDArray[np.float64]:
    """Simulate from ``x0`` with inputs ``u[k]`` [V] held over ``[k dt, (k+1) dt)``.

    Returns the states at the control instants, shape ``(len(u) + 1, 3)``.
    ``method="event"`` is the fast exact event-driven stepper, ``"accurate"`` the
    :func:`simulate_reference` integrator.
    """
    dt = real_number("dt", dt, positive=True)
    x = real_array("x0", x0, (3,))
    uu = real_array("u", u).reshape(-1)
    params = check_params(params)
    if method == "accurate":
        return simulate_reference(x, uu, dt, params)
    if method != "event":
        raise ValueError(f"unknown method {method!r}; use 'event' or 'accurate'")
    st = get_stepper(params, real_number("max_step", max_step, positive=True))
    out = np.empty((uu.size + 1, 3))
    out[0] = x
    a, b, c = float(x[0]), float(x[1]), float(x[2])
    for i, ui in enumerate(uu):
        a, b, c, _ = st.step(a, b, c, float(ui), dt)
        out[i + 1] = (a, b, c)
    return out
