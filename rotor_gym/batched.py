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

import cmath
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotor_gym.params import DEFAULT_PARAMS, RotorParams
from rotor_gym.simulation import DEFAULT_MAX_STEP

__all__ = ["BatchedRotorStepper", "batched_transition"]

F64 = NDArray[np.float64]
I64 = NDArray[np.intp]
_MAX_EVENTS = 64  # per control period and rotor, as in RotorStepper
_RK4_WEIGHTS = np.array((1.0, 2.0, 2.0, 1.0))


def _newton_time(
    fun: Callable[[F64], tuple[F64, F64]], lo: F64, hi: F64, t0: F64
) -> F64:
    """Vectorised safeguarded Newton: roots of ``fun`` (value, derivative) in ``[lo, hi]``.

    Element-wise the same iteration as ``RotorStepper._newton_time``: ``fun`` changes sign
    from ``<= 0`` at ``lo`` to ``> 0`` at ``hi``; the bracket shrinks to round-off and a
    Newton step leaving the bracket is replaced by bisection. Converged elements are frozen;
    ``fun`` is evaluated on the whole set (it is small: only rotors with an event).
    """
    lo = lo.copy()
    hi = hi.copy()
    t = np.minimum(np.maximum(t0, lo), hi)
    active = np.ones(t.shape, dtype=np.bool_)
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(60):
            g, dg = fun(t)
            pos = g > 0.0
            hi = np.where(active & pos, t, hi)
            lo = np.where(active & ~pos, t, lo)
            active &= hi - lo > 1e-15 * np.maximum(1.0, hi)
            if not active.any():
                break
            mid = 0.5 * (lo + hi)
            tn = np.where(dg != 0.0, t - g / dg, mid)
            tn = np.where((lo < tn) & (tn < hi), tn, mid)
            done = np.abs(tn - t) <= 2e-16 * np.maximum(1.0, t)
            t = np.where(active, tn, t)
            active &= ~done
            if not active.any():
                break
    # (the scalar version's final ``t < lo`` fallback cannot trigger: t >= lo throughout)
    return t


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
        if not isinstance(params, RotorParams):
            raise ValueError(f"params must be a RotorParams, got {type(params).__name__}")
        try:
            ms = float(max_step)
        except (TypeError, ValueError):
            raise ValueError(f"max_step must be a real number, got {max_step!r}") from None
        if not (math.isfinite(ms) and ms > 0.0):
            raise ValueError(f"max_step must be finite and > 0, got {max_step!r}")
        p = params
        self.params = p
        self.max_step = ms
        self.a21 = -p.k_theta / p.Ju
        self.a22 = -p.bup / p.Ju
        self.b2 = p.km / p.Ju
        self.a31 = p.k_theta / p.Jl
        self.inv_jl = 1.0 / p.Jl
        self.k_theta = p.k_theta
        self.tsl = p.Tsl
        self.c1 = 0.5 * p.w1
        self.c2 = 0.5 * p.w2
        # Stick subsystem z = (x1, x2): eigenvalues of s^2 - a22 s - a21 = 0 (as RotorStepper)
        disc = cmath.sqrt(self.a22 * self.a22 + 4.0 * self.a21)
        lam1 = 0.5 * (self.a22 + disc)
        lam2 = 0.5 * (self.a22 - disc)
        self.repeated = abs(lam1 - lam2) <= 1e-9 * max(1.0, abs(lam1))
        # Real distinct roots (Table I): real arithmetic. Otherwise complex arithmetic.
        self.real_modes = (not self.repeated) and lam1.imag == 0.0 and lam2.imag == 0.0
        self._lam1: float | complex = lam1.real if self.real_modes else lam1
        self._lam2: float | complex = lam2.real if self.real_modes else lam2
        self._cdtype = np.float64 if self.real_modes else np.complex128
        ij = self.inv_jl
        # d/dt (x1, x2, x3, theta_l) = M @ (x1, x2, x3, u, s, tanh(c1 x3), tanh(c2 x3))
        self._M = np.array(
            [
                [0.0, 1.0, -1.0, 0.0, 0.0, 0.0, 0.0],
                [self.a21, self.a22, 0.0, self.b2, 0.0, 0.0, 0.0],
                [self.a31, 0.0, -ij * p.bl, 0.0, -ij * p.Tsl, -ij * p.T1, -ij * p.T2],
                [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            ]
        )
        self._C = np.array(((self.c1,), (self.c2,)))
        self._stick_maps: dict[float, F64] = {}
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
    def modes(self, X: F64) -> F64:
        """Mode of each rotor: ``0.0`` stick, ``+1.0``/``-1.0`` slip direction.

        ``x3 > 0`` -> ``+1``, ``x3 < 0`` -> ``-1``; ``x3 == 0`` -> stick if
        ``|k_theta x1| <= Tsl``, else breakaway in the direction of ``x1``.
        """
        x1, x3 = X[0], X[2]
        mode = np.sign(x3)
        zero = x3 == 0.0
        mode[zero] = 0.0  # also turns -0.0 into 0.0
        brk = zero & (np.abs(self.k_theta * x1) > self.tsl)
        if brk.any():
            mode[brk] = np.where(x1[brk] > 0.0, 1.0, -1.0)
        return mode

    # ------------------------------------------------------------------ stick phase
    def _modal(
        self, x1: F64, x2: F64, u: F64
    ) -> tuple[F64, NDArray[np.float64] | NDArray[np.complex128], NDArray[np.float64]
               | NDArray[np.complex128]]:
        """Coefficients of ``x1(t) = x1eq + c1 e^{lam1 t} + c2 e^{lam2 t}`` (or the repeated
        root form ``x1eq + (c1 + c2 t) e^{lam t}``)."""
        x1eq = -self.b2 * u / self.a21
        d1 = x1 - x1eq
        if self.repeated:
            lam = self._lam1
            return x1eq, d1.astype(np.complex128), x2 - lam * d1
        c1 = (x2 - self._lam2 * d1) / (self._lam1 - self._lam2)
        return x1eq, c1, d1 - c1

    def _stick_eval(
        self, x1eq: F64, c1: NDArray[np.generic], c2: NDArray[np.generic], t: F64
    ) -> tuple[F64, F64, F64]:
        """``(x1(t), x2(t), x2'(t))`` of the stick solution, element-wise."""
        if self.repeated:
            lam = self._lam1
            e = np.exp(lam * t)
            q = c1 + c2 * t
            return (
                x1eq + (q * e).real,
                ((lam * q + c2) * e).real,
                ((lam * lam * q + 2.0 * lam * c2) * e).real,
            )
        l1, l2 = self._lam1, self._lam2
        e1 = np.exp(l1 * t)
        e2 = np.exp(l2 * t)
        p1 = c1 * e1
        p2 = c2 * e2
        return (
            x1eq + (p1 + p2).real,
            (l1 * p1 + l2 * p2).real,
            (l1 * l1 * p1 + l2 * l2 * p2).real,
        )

    def _stick_map(self, h: float) -> F64:
        """Affine stick map over a step ``h``: ``(x1, x2)(h) = P @ (x1, x2, u)``, ``P (2, 3)``."""
        P = self._stick_maps.get(h)
        if P is None:
            eye = np.eye(3)
            x1eq, c1, c2 = self._modal(eye[0], eye[1], eye[2])
            a, v, _ = self._stick_eval(x1eq, c1, c2, np.full(3, h))
            P = np.ascontiguousarray(np.stack((a, v)))
            if len(self._stick_maps) > 16:
                self._stick_maps.clear()
            self._stick_maps[h] = P
        return P

    def _stick_general(self, x1: F64, x2: F64, u: F64, h: F64) -> tuple[F64, F64, F64]:
        """Advance stuck rotors for at most ``h`` (array). Returns ``(x1, x2, tau)``;
        ``tau < h`` means the static level was reached at ``tau`` (breakaway).

        Element-wise the algorithm of ``RotorStepper._stick``."""
        k, tsl = self.k_theta, self.tsl
        x1eq, c1, c2 = self._modal(x1, x2, u)
        n1, n2, _ = self._stick_eval(x1eq, c1, c2, h)
        tau = h.copy()
        side = np.zeros(x1.shape)
        big = np.abs(k * n1) > tsl
        side[big] = np.where(n1[big] > 0.0, 1.0, -1.0)
        hend = h.copy()
        ext = np.flatnonzero(~big & (x2 * n2 < 0.0))
        if ext.size:
            # x1 has an extremum inside: is the threshold touched (and left again)?
            q0, q1, q2 = x1eq[ext], c1[ext], c2[ext]
            sg = np.where(x2[ext] < 0.0, 1.0, -1.0)

            def dfun(t: F64) -> tuple[F64, F64]:
                _, v, a = self._stick_eval(q0, q1, q2, t)
                return sg * v, sg * a

            he = h[ext]
            te = _newton_time(dfun, np.zeros(ext.size), he, 0.5 * he)
            xe = self._stick_eval(q0, q1, q2, te)[0]
            hit = np.abs(k * xe) > tsl
            if hit.any():
                ih = ext[hit]
                side[ih] = np.where(xe[hit] > 0.0, 1.0, -1.0)
                hend[ih] = te[hit]
        j = np.flatnonzero(side)
        if j.size:
            sd = side[j]
            q0, q1, q2 = x1eq[j], c1[j], c2[j]

            def gfun(t: F64) -> tuple[F64, F64]:
                a, v, _ = self._stick_eval(q0, q1, q2, t)
                return sd * k * a - tsl, sd * k * v

            hj = hend[j]
            g0 = sd * k * x1[j] - tsl
            gh = sd * k * self._stick_eval(q0, q1, q2, hj)[0] - tsl
            with np.errstate(divide="ignore", invalid="ignore"):
                t0 = np.where(gh != g0, hj * (-g0) / (gh - g0), 0.0)
            tj = _newton_time(gfun, np.zeros(j.size), hj, t0)
            a, v, _ = self._stick_eval(q0, q1, q2, tj)
            n1[j] = a
            n2[j] = v
            tau[j] = tj
        return n1, n2, tau

    # ------------------------------------------------------------------- slip phase
    def _rk4(self, X0: F64, u: F64, s: F64, h: float | F64, out: F64) -> F64:
        """One RK4 step of ``(x1, x2, x3, theta_l)`` on the branch ``sign(x3) = s``.

        ``X0`` and ``out`` are ``(4, m)`` (``out`` may be ``X0``); ``h`` a scalar or ``(m,)``.
        Returns ``dx3/dt`` of the last stage (the Newton derivative for event location), a
        view into the work buffers, valid until the next call.
        """
        m = X0.shape[1]
        Z, K, acc = self._workspace(m)
        M, C = self._M, self._C
        Z[:3] = X0[:3]
        Z[3] = u
        Z[4] = s
        zs, y = Z[:3], X0[:3]
        tz = Z[5:7]
        hh = 0.5 * h
        for i in range(4):
            np.multiply(C, Z[2], out=tz)
            np.tanh(tz, out=tz)
            np.matmul(M, Z, out=K[i])
            if i < 3:
                np.multiply(K[i, :3], hh if i < 2 else h, out=zs)
                np.add(zs, y, out=zs)
        np.matmul(_RK4_WEIGHTS, K.reshape(4, 4 * m), out=acc)
        inc = acc.reshape(4, m)
        np.multiply(inc, h / 6.0, out=inc)
        np.add(X0, inc, out=out)
        return K[3, 2]

    def _slip_set(
        self, X: F64, u: F64, mode: F64, idx: I64 | None, h: float | F64
    ) -> tuple[I64, F64]:
        """Advance the slipping rotors ``idx`` (``None``: all) for ``h`` (scalar or per
        rotor). Returns the rotors with time left after an event, and that time."""
        if idx is None:
            m = X.shape[1]
            X0, uu, s = X, u, mode
        else:
            m = idx.size
            X0, uu, s = X[:, idx], u[idx], mode[idx]
        if m > self._cap:
            self._workspace(m)
        out = self._obuf[: 4 * m].reshape(4, m)
        self._rk4(X0, uu, s, h, out)
        bad = np.flatnonzero(s * out[2] <= 0.0)
        ev_idx: I64 = np.empty(0, dtype=np.intp)
        ev_rem = np.empty(0)
        if bad.size:
            x3b = X0[2, bad]
            graze = x3b == 0.0
            if graze.any():
                # Leaving x3 = 0 (breakaway), x3 grows like |k_theta x2| t^2/(2 Jl): a
                # non-positive end value is round-off over a vanishing interval or grazing
                # of the static level; the disc is (still) at rest at the end.
                out[2, bad[graze]] = 0.0
            ev = bad[~graze]
            if ev.size:
                hv = np.broadcast_to(np.asarray(h, dtype=np.float64), (m,))[ev]
                tau, res = self._slip_event(X0[:, ev], uu[ev], s[ev], hv, out[2, ev])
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
        if idx is None:
            X[...] = out
        else:
            X[:, idx] = out
        return ev_idx, ev_rem

    def _slip_event(
        self, X0: F64, u: F64, s: F64, h: F64, n3: F64
    ) -> tuple[F64, F64]:
        """Rotors whose ``x3`` reaches zero inside ``(0, h]``: Newton on the RK4 step length.

        Returns ``(tau, state)`` with ``state (4, m)`` after the step ``tau`` and
        ``x3 == 0.0`` exactly."""
        X0 = np.ascontiguousarray(X0)
        tmp = np.empty_like(X0)

        def gfun(t: F64) -> tuple[F64, F64]:
            dz = self._rk4(X0, u, s, t, tmp)
            return -s * tmp[2], -s * dz

        x3 = X0[2]
        t0 = h * x3 / (x3 - n3)  # linear interpolation of x3 between the ends
        tau = _newton_time(gfun, np.zeros(h.size), h, t0)
        self._rk4(X0, u, s, tau, tmp)
        tmp[2] = 0.0
        return tau, tmp

    def _stick_set(
        self, X: F64, u: F64, mode: F64, idx: I64 | None, h: float
    ) -> tuple[I64, F64]:
        """Advance the stuck rotors ``idx`` (``None``: all) for the sub-step ``h``.

        The affine map is exact for rotors that cannot reach the static level within ``h``;
        the others (end value beyond the level, or an extremum inside) are redone by
        :meth:`_stick_general`. Returns rotors with time left after breakaway, and that time.
        """
        P = self._stick_map(h)
        if idx is None:
            x1, x2, uu = X[0], X[1], u
        else:
            x1, x2, uu = X[0, idx], X[1, idx], u[idx]
        zn = P[:, :2] @ np.stack((x1, x2)) if idx is not None else P[:, :2] @ X[:2]
        zn += P[:, 2:3] * uu
        cand = np.flatnonzero(
            (np.abs(self.k_theta * zn[0]) > self.tsl) | (x2 * zn[1] < 0.0)
        )
        ev_idx: I64 = np.empty(0, dtype=np.intp)
        ev_rem = np.empty(0)
        if cand.size:
            hv = np.full(cand.size, h)
            n1, n2, tau = self._stick_general(x1[cand], x2[cand], uu[cand], hv)
            zn[0, cand] = n1
            zn[1, cand] = n2
            gi = cand if idx is None else idx[cand]
            sw = tau < hv
            if sw.any():
                mode[gi[sw]] = np.where(n1[sw] > 0.0, 1.0, -1.0)  # breakaway: |k x1| = Tsl
                rem = hv - tau
                keep = sw & (rem > 1e-15)
                ev_idx, ev_rem = gi[keep], rem[keep]
        if idx is None:
            X[:2] = zn
        else:
            X[:2, idx] = zn
        return ev_idx, ev_rem

    def _substep(self, X: F64, u: F64, mode: F64, h: float) -> None:
        """One sub-step ``h`` for all rotors, events included."""
        n = X.shape[1]
        stuck = mode == 0.0
        ns = int(np.count_nonzero(stuck))
        pend: list[tuple[I64, F64]] = []
        if ns == n:
            pend.append(self._stick_set(X, u, mode, None, h))
        elif ns == 0:
            pend.append(self._slip_set(X, u, mode, None, h))
        else:
            si = np.flatnonzero(stuck)
            li = np.flatnonzero(~stuck)
            pend.append(self._stick_set(X, u, mode, si, h))
            pend.append(self._slip_set(X, u, mode, li, h))
        for _ in range(_MAX_EVENTS - 1):
            pend = [pr for pr in pend if pr[0].size]
            if not pend:
                return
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
                pend.append(self._slip_set(X, u, mode, idx[~st], rem[~st]))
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
        n_sub = max(1, math.ceil(dt / self.max_step - 1e-9))
        h = dt / n_sub
        mode = self.modes(X)
        X[3] = 0.0
        for _ in range(n_sub):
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
    x = np.asarray(states, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or not np.all(np.isfinite(x)):
        raise ValueError(f"states must be a finite array of shape (N, 3), got shape {x.shape}")
    n = x.shape[0]
    uu = np.asarray(u, dtype=np.float64)
    if uu.ndim == 0:
        uu = np.full(n, float(uu))
    if uu.shape != (n,) or not np.all(np.isfinite(uu)):
        raise ValueError(f"u must be finite with shape ({n},) or scalar, got shape {uu.shape}")
    try:
        dtf = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt must be a real number, got {dt!r}") from None
    if not (math.isfinite(dtf) and dtf > 0.0):
        raise ValueError(f"dt must be finite and > 0, got {dt!r}")
    st = stepper if stepper is not None else BatchedRotorStepper(params, max_step)
    X = np.zeros((4, n))
    X[:3] = x.T
    st.advance(X, np.ascontiguousarray(uu), dtf)
    return np.ascontiguousarray(X[:3].T), X[3].copy()
