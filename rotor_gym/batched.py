"""Batched exact event-driven simulation of N rotors (12)-(13) with numpy array operations.

:class:`BatchedRotorStepper` is the vectorised counterpart of
:class:`rotor_gym.simulation.RotorStepper`: the *same* algorithm, applied to N independent
rotors at once (one shared :class:`~rotor_gym.params.RotorParams`), so that its results agree
with N scalar steppers to round-off (~1e-13, see ``tests/test_vector_env.py``).

Per control period (input held constant) and per sub-step of at most ``max_step``:

* the **mode** of each rotor (``0`` stick, ``+1``/``-1`` slip direction) is read off its
  state once, at the start of the control period, exactly as the scalar stepper does;
* **stick** rotors (``x3 == 0.0`` exactly) are advanced by the closed-form solution of the
  linear 2x2 ``(x1, x2)`` system. For a whole sub-step the modal solution is a fixed affine
  map, precomputed per step length; a rotor whose ``|k_theta x1|`` may reach ``Tsl`` in the
  sub-step (end value beyond the level, or an extremum of ``x1`` inside) is re-done with the
  modal form and the breakaway time is located by a vectorised safeguarded Newton method;
* **slip** rotors are advanced by classical RK4 with the friction branch ``sign(x3) = s``
  fixed. The four stages are evaluated for all slipping rotors at once: the right-hand side
  of ``(x1, x2, x3, theta_l)`` is one small matrix product ``M @ Z`` with
  ``Z = (x1, x2, x3, u, s, tanh(w1 x3 / 2), tanh(w2 x3 / 2))`` (the Stribeck terms of (13)
  are odd, so ``tanh(c s x3) s = tanh(c x3)``), which keeps the number of numpy calls, and so
  the per-step overhead, small. A rotor whose ``x3`` reaches zero inside the sub-step gets
  its crossing time by vectorised Newton on the RK4 step length, ``x3 := 0.0`` and its next
  mode explicitly (stick if ``|k_theta x1| <= Tsl``, else reversal);
* rotors with an event keep their remaining time and are processed again (vectorised over
  that subset) until no rotor has time left.

Nothing is smoothed: ``sign(x3)`` is never evaluated at ``x3 == 0`` and stuck rotors keep
``x3 == 0.0`` exactly. Supported: any :class:`RotorParams` shared by all rotors, including
complex and repeated stick eigenvalues (complex arithmetic on the event path). Not supported:
different parameters per rotor.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotor_gym.params import DEFAULT_PARAMS, RotorParams
from rotor_gym.roots import hermite_root_batched, newton_time_batched
from rotor_gym.simulation import DEFAULT_MAX_STEP, STEEP_TOL, RotorStepper
from rotor_gym.validation import check_params, real_array, real_number

__all__ = ["BatchedRotorStepper", "batched_transition"]

F64 = NDArray[np.float64]
I64 = NDArray[np.intp]
_MAX_EVENTS = 64  # per control period and rotor, as in RotorStepper
_RK4_WEIGHTS = np.array((1.0, 2.0, 2.0, 1.0))
_RK4_INC_WEIGHTS = np.array((1.0 / 3.0, 2.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0))  # of c_i h k_i
#: Subsets of at most this many rotors (slipping rotors, rotors with an event, or the whole
#: batch) are advanced by the scalar ``RotorStepper`` code: numpy's per-call overhead
#: (~1 us) makes a vectorised RK4 or Newton iteration on a handful of rotors ~10x slower.
SCALAR_MAX = 12
_ERR = 8.0 * float(np.finfo(np.float64).eps)  # relative rounding-error bound of a short sum
_NO_IDX: I64 = np.empty(0, dtype=np.intp)
_NO_REM: F64 = np.empty(0)
_Coef = NDArray[Any]  # modal coefficients: float64 (real eigenvalues) or complex128


class BatchedRotorStepper:
    """Exact event-driven stepper for N rotors sharing one parameter set.

    The state of the batch is a C-contiguous ``float64`` array ``X`` of shape ``(4, N)``:
    rows ``x1``, ``x2``, ``x3`` and, after :meth:`advance`, the increment of the lower-disc
    angle ``theta_l`` over the control period (its derivative is ``x3``; 0 while stuck).
    Structure of arrays keeps every row contiguous for the vectorised kernels.

    Parameters
    ----------
    params : RotorParams, optional
        Rotor parameters (Table I by default), shared by all rotors.
    max_step : float, optional
        Largest sub-step [s] of a control period (default 0.01 s, as ``RotorStepper``).

    Raises
    ------
    ValueError
        If ``params`` is not a :class:`RotorParams` or ``max_step`` is not finite and > 0.

    Notes
    -----
    The instance keeps work buffers (grown to the largest batch seen); it is not thread
    safe. One instance per vector environment.
    """

    def __init__(
        self, params: RotorParams = DEFAULT_PARAMS, max_step: float = DEFAULT_MAX_STEP
    ) -> None:
        p = check_params(params)
        ms = real_number("max_step", max_step, positive=True)
        self.params = p
        self.max_step = ms
        # the scalar stepper holds the coefficients (and finishes small subsets, below)
        sc = self._scalar = RotorStepper(p, ms)
        self.a21, self.a22, self.b2, self.a31 = sc.a21, sc.a22, sc.b2, sc.a31
        self.inv_jl, self.k_theta, self.tsl = sc.inv_jl, sc.k_theta, sc.tsl
        self.c1, self.c2 = sc.c1, sc.c2
        self.x1_limit = p.Tsl / p.k_theta  # |x1| of the static level
        self._x1_filter = self.x1_limit * (1.0 - 1e-12)
        lam1, lam2, self.repeated = sc.lam1, sc.lam2, sc.repeated
        # Real distinct roots (Table I): real arithmetic. Otherwise complex arithmetic.
        self.real_modes = (not self.repeated) and lam1.imag == 0.0 and lam2.imag == 0.0
        self._lam1: float | complex = lam1.real if self.real_modes else lam1
        self._lam2: float | complex = lam2.real if self.real_modes else lam2
        self._cdtype = np.float64 if self.real_modes else np.complex128
        ij = self.inv_jl
        f = sc.friction  # the law (13) in tanh form, from rotor_gym.friction
        # d/dt (x1, x2, x3, theta_l) = M @ (x1, x2, x3, u, s, tanh(c1 x3), tanh(c2 x3))
        self._M = np.array(
            [
                [0.0, 1.0, -1.0, 0.0, 0.0, 0.0, 0.0],
                [self.a21, self.a22, 0.0, self.b2, 0.0, 0.0, 0.0],
                [self.a31, 0.0, -ij * f.bl, 0.0, -ij * f.tsl, -ij * f.t1, -ij * f.t2],
                [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            ]
        )
        self._C = np.array(((self.c1,), (self.c2,)))
        #: subsets of at most this many rotors take the scalar code (0: never)
        self.scalar_max = SCALAR_MAX
        self._stick_maps: dict[float, F64] = {}
        self._scaled: dict[float, tuple[F64, F64]] = {}
        # per step length: the bounds of _steep on the two increments, and as a column
        self._steep_bounds: dict[float, tuple[float, float, F64]] = {}
        self._cap = 0
        self._zbuf = np.empty(0)
        self._kbuf = np.empty(0)
        self._abuf = np.empty(0)
        self._obuf = np.empty(0)

    # ------------------------------------------------------------------ buffers
    def _workspace(self, m: int) -> tuple[F64, F64, F64]:
        """Contiguous RK4 work arrays ``Z (7, m)``, ``K (4, 4, m)``, ``acc (4 m,)``."""
        if m > self._cap:
            self._cap = m
            self._zbuf = np.empty(7 * m)
            self._kbuf = np.empty(16 * m)
            self._abuf = np.empty(4 * m)
            self._obuf = np.empty(4 * m)
        return (
            self._zbuf[: 7 * m].reshape(7, m),
            self._kbuf[: 16 * m].reshape(4, 4, m),
            self._abuf[: 4 * m],
        )

    # ------------------------------------------------------------------ modes
    def _modes(self, X: F64) -> tuple[F64, NDArray[np.bool_]]:
        """Mode of each rotor (``0.0`` stick, ``+1.0``/``-1.0`` slip direction, as
        ``RotorStepper.mode``: ``x3 == 0`` sticks if ``|k_theta x1| <= Tsl``, else breaks
        away in the direction of ``x1``) and the mask of the stuck rotors."""
        mode = np.sign(X[2])  # (-0.0 for x3 == -0.0, which compares equal to 0.0)
        stuck = mode == 0.0
        # breakaway at the start: |k x1| > Tsl (cheap superset first, then the exact test)
        near = np.abs(X[0]) > self._x1_filter
        near &= stuck
        zi = np.flatnonzero(near)
        if zi.size:
            x1z = X[0, zi]
            brk = np.abs(self.k_theta * x1z) > self.tsl
            if brk.any():
                zb = zi[brk]
                mode[zb] = np.where(x1z[brk] > 0.0, 1.0, -1.0)
                stuck[zb] = False
        return mode, stuck

    # ------------------------------------------------------------------ stick phase
    def _modal(self, x1: F64, x2: F64, u: F64) -> tuple[F64, _Coef, _Coef]:
        """Coefficients of ``x1(t) = x1eq + mc1 e^{lam1 t} + mc2 e^{lam2 t}`` (or the repeated
        root form ``x1eq + (mc1 + mc2 t) e^{lam t}``)."""
        x1eq = -self.b2 * u / self.a21
        d1 = x1 - x1eq
        if self.repeated:
            lam = self._lam1
            return x1eq, d1.astype(np.complex128), x2 - lam * d1
        mc1 = (x2 - self._lam2 * d1) / (self._lam1 - self._lam2)
        return x1eq, mc1, d1 - mc1

    def _stick_eval(
        self, x1eq: F64, mc1: _Coef, mc2: _Coef, t: F64
    ) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any]]:
        """``(x1(t), x2(t), x2'(t))`` of the stick solution, element-wise."""
        if self.repeated:
            lam = self._lam1
            e = np.exp(lam * t)
            q = mc1 + mc2 * t
            return (
                x1eq + (q * e).real,
                ((lam * q + mc2) * e).real,
                ((lam * lam * q + 2.0 * lam * mc2) * e).real,
            )
        l1, l2 = self._lam1, self._lam2
        e1 = np.exp(l1 * t)
        e2 = np.exp(l2 * t)
        p1 = mc1 * e1
        p2 = mc2 * e2
        return (
            x1eq + (p1 + p2).real,
            (l1 * p1 + l2 * p2).real,
            (l1 * l1 * p1 + l2 * l2 * p2).real,
        )

    def _stick_err(
        self, x1eq: F64, mc1: _Coef, mc2: _Coef, t: F64
    ) -> tuple[NDArray[Any], NDArray[Any]]:
        """Bounds on the rounding errors of ``x1(t)`` and ``x2(t)`` from
        :meth:`_stick_eval` (the modal sum cancels: ``|c_i| >> |x1 - x1eq|`` for large
        ``u``). Generous: 8 ulps of the largest term."""
        if self.repeated:
            lam = self._lam1
            e = np.abs(np.exp(lam * t))
            q = np.abs(mc1) + np.abs(mc2) * t
            a1 = np.abs(x1eq) + q * e
            a2 = (abs(lam) * q + np.abs(mc2)) * e
        else:
            l1, l2 = self._lam1, self._lam2
            p1 = np.abs(mc1 * np.exp(l1 * t))
            p2 = np.abs(mc2 * np.exp(l2 * t))
            a1 = np.abs(x1eq) + p1 + p2
            a2 = abs(l1) * p1 + abs(l2) * p2
        return _ERR * a1, _ERR * a2

    def _stick_map(self, h: float) -> F64:
        """Affine stick map over a step ``h``: ``(x1, x2)(h) = P @ (x1, x2, u)``, ``P (2, 3)``."""
        P = self._stick_maps.get(h)
        if P is None:
            eye = np.eye(3)
            x1eq, mc1, mc2 = self._modal(eye[0], eye[1], eye[2])
            a, v, _ = self._stick_eval(x1eq, mc1, mc2, np.full(3, h))
            P = np.ascontiguousarray(np.stack((a, v)))
            if len(self._stick_maps) > 16:
                self._stick_maps.clear()
            self._stick_maps[h] = P
        return P

    def _extremum_bound(self, h: float) -> tuple[float, float, float, float]:
        """Coefficients ``(ca, cb, cu, lim)`` of the bound ``ca |x1| + cb |x2| + cu |u|`` on
        ``max |x1(t)|`` over a stick step ``h``, and the level ``lim`` it must reach
        (``Tsl / k_theta`` less a relative margin of 1e-9 for round-off)."""
        a21, a22 = abs(self.a21), abs(self.a22)
        na = max(1.0, a21 + a22)  # |A|_inf of z' = A z + w, z = (x1, x2)
        c = 0.5 * h * h * na * math.exp(na * h) * (1.0 + 1e-9)
        return 1.0 + c * a21, h + c * (1.0 + a22), c * self.b2, self.x1_limit * (1.0 - 1e-9)

    def _extremum_may_hit(self, q0: F64, q1: _Coef, q2: _Coef, h: F64) -> NDArray[np.bool_]:
        """Exact pre-filter of the extremum check of ``RotorStepper._stick``.

        For rotors whose ``x2`` changes sign within ``[0, h]`` the scalar stepper locates the
        extremum of ``x1`` by Newton (tens of iterations: ``x2(t)`` is evaluated with
        cancellation, so only bisection reaches its stopping rule) and tests
        ``|k_theta x1| > Tsl`` there. With real distinct eigenvalues the extremum has the
        closed form ``t = log(-lam2 mc2 / (lam1 mc1)) / (lam1 - lam2)``; rotors whose extremum
        is below the static level by a relative margin of 1e-9 (far above round-off) cannot
        hit and skip the Newton iteration; the others (and all rotors for complex or
        repeated eigenvalues) take the scalar algorithm.
        """
        if not self.real_modes:
            return np.ones(h.shape, dtype=np.bool_)
        l1, l2 = self._lam1, self._lam2
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            te: NDArray[Any] = np.log(-(l2 * q2) / (l1 * q1)) / (l1 - l2)
        ok = np.isfinite(te)
        te = np.where(ok, np.minimum(np.maximum(te, 0.0), h), 0.0)
        xe = self._stick_eval(q0, q1, q2, te)[0]
        return ~ok | (np.abs(self.k_theta * xe) >= self.tsl * (1.0 - 1e-9))

    def _stick_general(self, x1: F64, x2: F64, u: F64, h: F64) -> tuple[F64, F64, F64]:
        """Advance stuck rotors for at most ``h`` (array). Returns ``(x1, x2, tau)``;
        ``tau < h`` means the static level was reached at ``tau`` (breakaway).

        Element-wise the algorithm of ``RotorStepper._stick``."""
        k, tsl = self.k_theta, self.tsl
        x1eq, mc1, mc2 = self._modal(x1, x2, u)
        n1, n2, _ = self._stick_eval(x1eq, mc1, mc2, h)
        tau = h.copy()
        side = np.zeros(x1.shape)
        big = np.abs(k * n1) > tsl
        side[big] = np.where(n1[big] > 0.0, 1.0, -1.0)
        hend = h.copy()
        ext = np.flatnonzero(~big & (x2 * n2 < 0.0))
        if ext.size:
            ext = ext[self._extremum_may_hit(x1eq[ext], mc1[ext], mc2[ext], h[ext])]
        if ext.size:
            # x1 has an extremum inside: is the threshold touched (and left again)?
            q0, q1, q2 = x1eq[ext], mc1[ext], mc2[ext]
            sg = np.where(x2[ext] < 0.0, 1.0, -1.0)

            def dfun(t: F64) -> tuple[F64, F64, F64]:
                _, v, a = self._stick_eval(q0, q1, q2, t)
                return sg * v, sg * a, self._stick_err(q0, q1, q2, t)[1]

            he = h[ext]
            te = newton_time_batched(dfun, np.zeros(ext.size), he, 0.5 * he)
            xe = self._stick_eval(q0, q1, q2, te)[0]
            hit = np.abs(k * xe) > tsl
            if hit.any():
                ih = ext[hit]
                side[ih] = np.where(xe[hit] > 0.0, 1.0, -1.0)
                hend[ih] = te[hit]
        j = np.flatnonzero(side)
        if j.size:
            sd = side[j]
            q0, q1, q2 = x1eq[j], mc1[j], mc2[j]

            def gfun(t: F64) -> tuple[F64, F64, F64]:
                a, v, _ = self._stick_eval(q0, q1, q2, t)
                err = k * self._stick_err(q0, q1, q2, t)[0] + _ERR * tsl
                return sd * k * a - tsl, sd * k * v, err

            hj = hend[j]
            g0 = sd * k * x1[j] - tsl
            gh = sd * k * self._stick_eval(q0, q1, q2, hj)[0] - tsl
            with np.errstate(divide="ignore", invalid="ignore"):
                t0 = np.where(gh != g0, hj * (-g0) / (gh - g0), 0.0)
            tj = newton_time_batched(gfun, np.zeros(j.size), hj, t0)
            a, v, _ = self._stick_eval(q0, q1, q2, tj)
            n1[j] = a
            n2[j] = v
            tau[j] = tj
        return n1, n2, tau

    def _stick_all(
        self, X: F64, u: F64, mode: F64, mask: NDArray[np.bool_] | None, h: float
    ) -> tuple[I64, F64]:
        """Advance the stuck rotors (``mask``; ``None``: all rotors) for the sub-step ``h``.

        The affine map is evaluated for all rotors (cheap) and written where ``mask``. It is
        the exact solution for rotors that cannot reach the static level within ``h``; the
        others (end value beyond the level, or ``x2`` changing sign, i.e. an extremum of
        ``x1`` inside) are redone by :meth:`_stick_general`. Returns the rotors with time
        left after a breakaway, and that time.
        """
        P = self._stick_map(h)
        x1, x2 = X[0], X[1]
        zn = P[:, :2] @ X[:2]
        zn += P[:, 2:3] * u
        c = np.abs(zn[0]) > self._x1_filter  # (superset of |k x1| > Tsl; exact test below)
        # x2 changes sign (x1 has an extremum inside) and the extremum may reach the level:
        # |x1(t)| <= |x1| + t |x2| + (t^2/2) |A| e^{|A| t} |A z + w| on [0, h] (Taylor with
        # the remainder of z' = A z + w, infinity norms); B below is that bound at t = h
        ca, cb, cu, lim = self._extremum_bound(h)
        b = np.abs(x1)
        b *= ca
        b += cb * np.abs(x2)
        b += cu * np.abs(u)
        sc = x2 * zn[1] < 0.0
        sc &= b >= lim
        c |= sc
        if mask is not None:
            c &= mask
        cand = np.flatnonzero(c)
        ev_idx: I64 = _NO_IDX
        ev_rem = _NO_REM
        if cand.size:
            # keep the candidates that may have an event: end value beyond the level, or
            # an extremum inside that may reach it (closed-form pre-filter); the others
            # keep the affine-map result (what the scalar stepper computes, to round-off)
            x2c = x2[cand]
            big = np.abs(self.k_theta * zn[0, cand]) > self.tsl
            ext = np.flatnonzero(~big & (x2c * zn[1, cand] < 0.0))
            if ext.size:
                ce = cand[ext]
                q0, q1, q2 = self._modal(x1[ce], x2c[ext], u[ce])
                big[ext] = self._extremum_may_hit(q0, q1, q2, np.full(ext.size, h))
            cand = cand[big]
        if 0 < cand.size <= self.scalar_max:
            start = X[:, cand]  # (x3 == 0: stuck)
            if mask is None:
                X[:2] = zn
            else:
                np.copyto(X[:2], zn, where=mask)
            self._finish_scalar(X, u, mode, cand, start, h)
            return ev_idx, ev_rem
        if cand.size:
            hv = np.full(cand.size, h)
            n1, n2, tau = self._stick_general(x1[cand], x2[cand], u[cand], hv)
            zn[0, cand] = n1
            zn[1, cand] = n2
            sw = tau < hv
            if sw.any():
                mode[cand[sw]] = np.where(n1[sw] > 0.0, 1.0, -1.0)  # breakaway
                rem = hv - tau
                keep = sw & (rem > 1e-15)
                ev_idx, ev_rem = cand[keep], rem[keep]
        if mask is None:
            X[:2] = zn
        else:
            np.copyto(X[:2], zn, where=mask)
        return ev_idx, ev_rem

    # ------------------------------------------------------------------- slip phase
    def _scaled_M(self, h: float) -> tuple[F64, F64]:
        """``(h/2) M`` and ``h M`` for a fixed step ``h`` (cached)."""
        pair = self._scaled.get(h)
        if pair is None:
            pair = (0.5 * h * self._M, h * self._M)
            if len(self._scaled) > 16:
                self._scaled.clear()
            self._scaled[h] = pair
        return pair

    def _rk4(self, X0: F64, u: F64, s: F64, h: float | F64, out: F64) -> F64:
        """One RK4 step of ``(x1, x2, x3, theta_l)`` on the branch ``sign(x3) = s``.

        ``X0`` and ``out`` are ``(4, m)`` (``out`` may be ``X0``); ``h`` a scalar or ``(m,)``.
        Returns the stages ``K (4 stages, 4, m)``, a view into the work buffers valid until
        the next call. For a scalar ``h`` they are the stage *increments*
        ``K[i] = c_i h k_i``, ``c = (1/2, 1/2, 1, 1)`` (the step length folded into the
        matrix: fewer array passes on the hot path); for an array ``h`` the stage
        derivatives ``k_i`` themselves. ``k_1[2]`` is ``x3'`` at the start, ``k_4[:3]`` the
        last-stage estimate of ``(x1', x2', x3')`` at the end (Newton, event correction).
        """
        m = X0.shape[1]
        Z, K, acc = self._workspace(m)
        C = self._C
        Z[:3] = X0[:3]
        Z[3] = u
        Z[4] = s
        zs, y = Z[:3], X0[:3]
        tz = Z[5:7]
        inc = acc.reshape(4, m)
        if isinstance(h, float):
            mh2, mh = self._scaled_M(h)
            for i in range(4):
                np.multiply(C, Z[2], out=tz)
                np.tanh(tz, out=tz)
                np.matmul(mh2 if i < 2 else mh, Z, out=K[i])
                if i < 3:
                    np.add(K[i, :3], y, out=zs)
            np.matmul(_RK4_INC_WEIGHTS, K.reshape(4, 4 * m), out=acc)
        else:
            M = self._M
            hh = 0.5 * h
            for i in range(4):
                np.multiply(C, Z[2], out=tz)
                np.tanh(tz, out=tz)
                np.matmul(M, Z, out=K[i])
                if i < 3:
                    np.multiply(K[i, :3], hh if i < 2 else h, out=zs)
                    np.add(zs, y, out=zs)
            np.matmul(_RK4_WEIGHTS, K.reshape(4, 4 * m), out=acc)
            np.multiply(inc, h / 6.0, out=inc)
        np.add(X0, inc, out=out)
        return K

    def _slip_set(
        self,
        X: F64,
        u: F64,
        mode: F64,
        h: float | F64,
        idx: I64 | None = None,
        slipping: NDArray[np.bool_] | None = None,
    ) -> tuple[I64, F64]:
        """Advance slipping rotors for ``h`` (scalar or per rotor of ``idx``).

        ``idx`` given: those rotors (gathered). Else all rotors are integrated and, if
        ``slipping`` is given, the results are written only there (dense batches: cheaper
        than gathering; the stuck rotors get a harmless throw-away step with ``s = 0``).
        Returns the rotors with time left after an event, and that time.
        """
        if idx is None:
            m = X.shape[1]
            X0, uu, s = X, u, mode
        else:
            m = idx.size
            X0, uu, s = X[:, idx], u[idx], mode[idx]
        if m > self._cap:
            self._workspace(m)
        out = self._obuf[: 4 * m].reshape(4, m)
        K = self._rk4(X0, uu, s, h, out)
        c = s * out[2] <= 0.0
        if slipping is not None:
            c &= slipping
        # steep Stribeck crossings: the scalar code splits the step (RotorStepper._pieces)
        steep = self._steep(X0[2], out[2], K, h, slipping)
        if steep.size:
            c[steep] = False
            st_gi = steep if idx is None else idx[steep]
            st_start = X0[:, steep]
            st_h = h if isinstance(h, float) else h[steep]
        ended = np.flatnonzero(c)
        ev_idx: I64 = _NO_IDX
        ev_rem = _NO_REM
        if ended.size:
            x3b = X0[2, ended]
            graze = x3b == 0.0
            if graze.any():
                # Leaving x3 = 0 (breakaway), x3 grows like |k_theta x2| t^2/(2 Jl): a
                # non-positive end value is round-off over a vanishing interval or grazing
                # of the static level; the disc is (still) at rest at the end.
                out[2, ended[graze]] = 0.0
            ev = ended[~graze]
            if 0 < ev.size <= self.scalar_max:
                gi = ev if idx is None else idx[ev]
                start = X0[:, ev]
                hs = h if isinstance(h, float) else h[ev]
                self._write_slip(X, out, idx, slipping)
                self._finish_scalar(X, u, mode, gi, start, hs)
                if steep.size:
                    self._finish_scalar(X, u, mode, st_gi, st_start, st_h)
                return ev_idx, ev_rem
            if ev.size:
                hv = np.full(ev.size, h) if isinstance(h, float) else h[ev]
                f0 = K[0, 2, ev]
                d3 = K[3, 2, ev]
                if isinstance(h, float):  # stage increments: back to derivatives
                    f0 = f0 / (0.5 * hv)
                    d3 = d3 / hv
                tau, res = self._slip_event(X0[:, ev], uu[ev], s[ev], hv, out[2, ev], f0, d3)
                out[:, ev] = res
                gi = ev if idx is None else idx[ev]
                sw = tau < hv
                if sw.any():
                    # x3 reached zero (exactly 0.0): stick, or reverse through zero
                    x1s = res[0, sw]
                    mode[gi[sw]] = np.where(
                        np.abs(self.k_theta * x1s) <= self.tsl,
                        0.0,
                        np.where(x1s > 0.0, 1.0, -1.0),
                    )
                    rem = hv - tau
                    keep = sw & (rem > 1e-15)
                    ev_idx, ev_rem = gi[keep], rem[keep]
        self._write_slip(X, out, idx, slipping)
        if steep.size:
            self._finish_scalar(X, u, mode, st_gi, st_start, st_h)
        return ev_idx, ev_rem

    def _steep(
        self, x3: F64, n3: F64, K: F64, h: float | F64, slipping: NDArray[np.bool_] | None
    ) -> I64:
        """Rotors whose slip step crosses the steep Stribeck region fast (indices into the
        step's set): the rule of ``RotorStepper._pieces``, vectorised. ``K`` as returned by
        :meth:`_rk4` (increments ``(h/2) x3'(0)``, ``h x3'_4`` for a scalar ``h``).

        Hot path: the cheap bound of ``_pieces``, ``max(|x3'(0)|, |x3'_4|) h`` against
        ``(h^-1 STEEP_TOL/wsum)^(1/4)``, in four numpy calls on the increments; the few
        candidates get the exact test."""
        sc = self._scalar
        if isinstance(h, float):
            bounds = self._steep_bounds.get(h)
            if bounds is None:
                t = (sc._steep_lim / h) ** 0.25
                if len(self._steep_bounds) > 16:
                    self._steep_bounds.clear()
                bounds = self._steep_bounds[h] = (0.5 * t, t, np.array([[0.5 * t], [t]]))
            # increments: K[0, 2] = (h/2) x3'(0), K[3, 2] = h x3'_4
            k = np.abs(K[::3, 2])
            top0, top1 = k.max(axis=1).tolist()
            if top0 <= bounds[0] and top1 <= bounds[1]:  # no rotor near it (common case)
                return _NO_IDX
            over = k > bounds[2]
            cand = np.logical_or(over[0], over[1])
        else:
            r = np.hypot(K[0, 2], K[3, 2]) * h
            cand = r * r * r * r * h > sc._steep_lim
        ci = np.flatnonzero(cand)
        if not ci.size:
            return _NO_IDX
        if slipping is not None:
            ci = ci[slipping[ci]]
        if isinstance(h, float):
            f0 = np.abs(K[0, 2, ci]) * (2.0 / h)
            d3 = np.abs(K[3, 2, ci]) * (1.0 / h)
            hc: float | F64 = h
        else:
            f0 = np.abs(K[0, 2, ci])
            d3 = np.abs(K[3, 2, ci])
            hc = h[ci]
        v = np.maximum(f0, d3) * hc
        v *= v
        e = v * v * hc
        keep = e > sc._steep_lim
        ci, e = ci[keep], e[keep]
        a, b = x3[ci], n3[ci]
        m = np.where(a * b <= 0.0, 0.0, np.minimum(np.abs(a), np.abs(b)))
        t1 = np.tanh(sc.c1 * m)
        t2 = np.tanh(sc.c2 * m)
        e *= sc._w1 * (1.0 - t1 * t1) + sc._w2 * (1.0 - t2 * t2)
        return ci[e > STEEP_TOL]

    @staticmethod
    def _write_slip(X: F64, out: F64, idx: I64 | None, slipping: NDArray[np.bool_] | None) -> None:
        """Write the slip results ``out`` back (see :meth:`_slip_set`)."""
        if idx is not None:
            X[:, idx] = out
        elif slipping is not None:
            np.copyto(X, out, where=slipping)
        else:
            X[...] = out

    def _slip_event(
        self, X0: F64, u: F64, s: F64, h: F64, n3: F64, f0: F64, d3: F64
    ) -> tuple[F64, F64]:
        """Rotors whose ``x3`` reaches zero inside ``(0, h]`` (``n3``: end value of the full
        step; ``f0``, ``d3``: ``x3'`` at its start and last-stage estimate at its end).

        As ``RotorStepper._slip``: start at the root of the cubic Hermite interpolant of
        ``x3``, then bracketed Newton on the RK4 step length ``tau``; once the update is
        below ``1e-10 h`` the state is corrected to first order (error ~ update^2, i.e.
        round-off). Returns ``(tau, state)``, ``state (4, m)`` with ``x3 == 0.0`` exactly.
        """
        m = h.size
        X0 = np.ascontiguousarray(X0)
        t = h * hermite_root_batched(X0[2], f0 * h, n3, d3 * h)
        lo = np.zeros(m)
        hi = h.copy()
        tau = np.empty(m)
        res = np.empty((4, m))
        act = np.arange(m)
        tmp = np.empty((4, m))
        with np.errstate(divide="ignore", invalid="ignore"):
            for _ in range(60):
                na = act.size
                Xa = X0[:, act]
                sa = s[act]
                ta = t[act]
                o = tmp[:, :na]
                K = self._rk4(Xa, u[act], sa, ta, o)
                e = K[3, :3]
                m3 = o[2]
                pos = sa * m3 > 0.0
                zero = m3 == 0.0
                neg = ~pos & ~zero
                lo[act[pos]] = ta[pos]
                hi[act[neg]] = ta[neg]
                delta = np.where(e[2] != 0.0, m3 / e[2], np.inf)
                tn = ta - delta
                la, ha = lo[act], hi[act]
                fin = np.zeros(na, dtype=np.bool_)
                # exact zero: the state itself
                corr = ~zero & (np.abs(delta) <= 1e-10 * h[act]) & (la <= tn) & (tn <= ha)
                plain = zero.copy()
                inside = (la < tn) & (tn < ha)
                mid = 0.5 * (la + ha)
                bis = ~zero & ~corr & ~inside
                stop = bis & (ha - la <= 1e-15 * h[act])
                plain |= stop
                if plain.any():
                    gi = act[plain]
                    res[:, gi] = o[:, plain]
                    tau[gi] = ta[plain]
                    fin |= plain
                if corr.any():
                    gi = act[corr]
                    dc = delta[corr]
                    res[0, gi] = o[0, corr] - dc * e[0, corr]
                    res[1, gi] = o[1, corr] - dc * e[1, corr]
                    res[3, gi] = o[3, corr] - dc * m3[corr]
                    tau[gi] = tn[corr]
                    fin |= corr
                t[act] = np.where(bis, mid, tn)
                keep = ~fin
                last_o, last_t = o[:, keep], ta[keep]
                act = act[keep]
                if not act.size:
                    break
            else:  # pragma: no cover - Newton always converges
                res[:, act] = last_o
                tau[act] = last_t
        res[2] = 0.0
        return tau, res

    def _finish_scalar(
        self, X: F64, u: F64, mode: F64, idx: I64, start: F64, rem: F64 | float
    ) -> None:
        """Finish the sub-step of rotors ``idx`` with the scalar ``RotorStepper`` code.

        ``start (4, m)``: their state at the start of the time ``rem`` that is left (rows
        ``x1, x2, x3`` and the accumulated angle increment). This is
        ``RotorStepper.advance_substep``, the inner event loop of ``RotorStepper.step``, so these
        rotors get the scalar results bit for bit.
        """
        finish = self._scalar.advance_substep
        rems = [rem] * idx.size if isinstance(rem, float) else rem.tolist()
        cols = start.T.tolist()
        us = u[idx].tolist()
        modes = mode[idx].tolist()
        for j, i in enumerate(idx.tolist()):
            x1, x2, x3, dtheta = cols[j]
            x1, x2, x3, dtheta, md = finish(x1, x2, x3, dtheta, us[j], modes[j], rems[j])
            X[0, i] = x1
            X[1, i] = x2
            X[2, i] = x3
            X[3, i] = dtheta
            mode[i] = md

    def _substep(
        self, X: F64, u: F64, mode: F64, h: float, stuck: NDArray[np.bool_] | None = None
    ) -> None:
        """One sub-step ``h`` for all rotors, events included (``stuck``: ``mode == 0``)."""
        n = X.shape[1]
        if n <= self.scalar_max:
            idx = np.arange(n)
            self._finish_scalar(X, u, mode, idx, X.copy(), h)
            return
        if stuck is None:
            stuck = mode == 0.0
        ns = int(np.count_nonzero(stuck))
        nl = n - ns
        pend: list[tuple[I64, F64]] = []
        if ns == n:
            pend.append(self._stick_all(X, u, mode, None, h))
        elif ns == 0:
            pend.append(self._slip_set(X, u, mode, h))
        else:
            pend.append(self._stick_all(X, u, mode, stuck, h))
            if nl <= self.scalar_max:
                li = np.flatnonzero(~stuck)
                self._finish_scalar(X, u, mode, li, X[:, li], h)
            elif 2 * nl >= n:  # dense: integrate all, write the slipping ones
                pend.append(self._slip_set(X, u, mode, h, slipping=~stuck))
            else:
                pend.append(self._slip_set(X, u, mode, h, idx=np.flatnonzero(~stuck)))
        for _ in range(_MAX_EVENTS - 1):
            pend = [pr for pr in pend if pr[0].size]
            if not pend:
                return
            if len(pend) == 1:
                idx, rem = pend[0]
            else:
                idx = np.concatenate([pr[0] for pr in pend])
                rem = np.concatenate([pr[1] for pr in pend])
            st = mode[idx] == 0.0
            pend = []
            if st.any():
                i0, r0 = idx[st], rem[st]
                n1, n2, tau = self._stick_general(X[0, i0], X[1, i0], u[i0], r0)
                X[0, i0] = n1
                X[1, i0] = n2
                sw = tau < r0
                if sw.any():
                    mode[i0[sw]] = np.where(n1[sw] > 0.0, 1.0, -1.0)
                    r = r0 - tau
                    keep = sw & (r > 1e-15)
                    pend.append((i0[keep], r[keep]))
            if not st.all():
                pend.append(self._slip_set(X, u, mode, rem[~st], idx=idx[~st]))
        if any(pr[0].size for pr in pend):  # pragma: no cover - Zeno guard
            raise RuntimeError(f"more than {_MAX_EVENTS} stick/slip switches in one step")

    # ---------------------------------------------------------------------- public
    def advance(self, X: F64, u: F64, dt: float) -> None:
        """Advance all rotors in place by the control period ``dt`` with ``u`` [V] held.

        Parameters
        ----------
        X : ndarray, shape (4, N), float64, C-contiguous
            Rows ``x1``, ``x2``, ``x3`` (updated in place) and a fourth row that is
            overwritten with the lower-disc angle increment over the period.
        u : ndarray, shape (N,), float64
            Motor input of each rotor [V].
        dt : float
            Control period [s], split into sub-steps of at most ``max_step``.

        Notes
        -----
        No validation (hot path); :func:`batched_transition` is the checked entry point.
        As in ``RotorStepper.step`` the mode is read off the state at the start of the
        period; switches inside it are explicit transitions.
        """
        n_sub = max(1, math.ceil(dt / self._scalar.h_max - 1e-9))
        h = dt / n_sub
        mode, stuck = self._modes(X)
        X[3] = 0.0
        self._substep(X, u, mode, h, stuck)
        for _ in range(n_sub - 1):
            self._substep(X, u, mode, h)


def batched_transition(
    states: ArrayLike,
    u: ArrayLike,
    dt: float,
    params: RotorParams = DEFAULT_PARAMS,
    max_step: float = DEFAULT_MAX_STEP,
    stepper: BatchedRotorStepper | None = None,
) -> tuple[F64, F64]:
    """Exact states of N rotors after ``dt`` with inputs ``u`` [V] held (checked API).

    Parameters
    ----------
    states : array_like, shape (N, 3)
        Finite states ``(x1, x2, x3)`` of the rotors.
    u : array_like, shape (N,) or scalar
        Finite motor inputs [V] (a scalar applies to all rotors).
    dt : float
        Control period [s], finite and > 0.
    params, max_step
        As for :class:`BatchedRotorStepper` (ignored when ``stepper`` is given).
    stepper : BatchedRotorStepper, optional
        Reuse an existing stepper (and its work buffers).

    Returns
    -------
    new_states : ndarray, shape (N, 3)
        States after ``dt``.
    dtheta_l : ndarray, shape (N,)
        Change of the lower-disc angle over the period [rad].

    Raises
    ------
    ValueError
        On a wrong shape or non-finite values.
    """
    x = real_array("states", states)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"states must be a finite array of shape (N, 3), got shape {x.shape}")
    n = x.shape[0]
    uu = real_array("u", u)
    if uu.ndim == 0:
        uu = np.full(n, float(uu))
    if uu.shape != (n,):
        raise ValueError(f"u must be finite with shape ({n},) or scalar, got shape {uu.shape}")
    dtf = real_number("dt", dt, positive=True)
    st = stepper if stepper is not None else BatchedRotorStepper(params, max_step)
    X = np.zeros((4, n))
    X[:3] = x.T
    st.advance(X, np.ascontiguousarray(uu), dtf)
    return np.ascontiguousarray(X[:3].T), X[3].copy()
