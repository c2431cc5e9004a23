"""Compiled kernel of the SPR observer's implicit discretisation (5), (10).

:class:`~observers.discrete.SPRObserver` spends its time in many tiny operations: ten
implicit sub-steps per sample, each a few 3-vector operations and one scalar resolvent.
This module does the same arithmetic for ``N`` observers at once, in one compiled call
per sample, with everything that depends only on the gains, ``h`` and the sub-step count
precomputed:

* each implicit step (main step ``h`` with rule ``theta``; Euler half-step ``h/2``) is an
  affine map once the friction value ``w`` is fixed (module docstring of
  :mod:`observers.discrete`)::

      a      = m_x . x + alpha . u + beta y_i                 (argument of the resolvent)
      z      = (I + b rho)^-1 (a),   w = (a - z)/b
      x_next = P x + Gamma u + delta y_i - eps w

  with ``S = (I - theta h F)^-1``, ``m_x = M S``, ``alpha = theta h M S B``,
  ``beta = theta h M S L + K``, ``b = theta h M S G`` and, for the midpoint rule (10),
  ``P = 2S - I``, ``(Gamma, delta, eps) = 2 theta h S (B, L, G)`` (implicit Euler:
  ``P = S``, ``(Gamma, delta, eps) = theta h S (B, L, G)``);
* ``y_i`` is the polynomial interpolant of the samples (Lagrange weights per sub-step,
  for every number of past samples held after a reset).

Exact resolvent
---------------
For maps of the *Stribeck form* (:class:`StribeckForm`: the loop-transformed friction
(13)-(14), :class:`~observers.monotone.DryFriction`, :class:`~observers.monotone.LinearMap`)
stick is decided exactly (``|a| <= b level`` gives ``z = 0.0``), and in slip
``s = |z|`` solves ``g(s) = s + b (t1 tanh(c1 s) + t2 tanh(c2 s) + viscous s) - r = 0``,
``r = |a| - b level``, which is strictly increasing (``g' >= 1``). Newton's method is run
from the previous solution of the same observer (an *anchor* ``s*`` with its
``tanh(c1 s*)``, ``tanh(c2 s*)``; the equation only moves by one sub-step between calls),
and ``tanh`` at a new iterate ``s* + d`` comes from the addition theorem
``tanh(t + x) = (tanh t + tanh x)/(1 + tanh t tanh x)`` with ``tanh x`` by its odd series
(``|x| <= 0.2``, to ``x^17``: truncation below 1.3e-17; ``libm`` ``tanh`` beyond). A step
``d`` is accepted when the Newton error bound ``K d^2``,
``K = max|g''|/(2 min g') <= 0.385 b (|t1| c1^2 + |t2| c2^2)``, is below
``1e-16 max(1, s)``: the result is the root to round-off, as with
:func:`rotor_gym.friction.friction_resolvent` (two to four steps per call in slip, mostly
without a ``tanh`` call). Each update multiplies an error of the anchor's ``tanh`` values
by ``(1 - tanh(x)^2)/(1 + tanh(t) tanh(x))^2`` (up to 1.5: moving down from saturation
amplifies it) and adds its rounding; this bound is carried with the anchor, and the values
are recomputed exactly before their effect on ``g`` could exceed 5e-17. An iterate that
leaves ``(0, r]`` or does not settle falls back to the safeguarded (bracketed) Newton
iteration.

Compilation
-----------
The kernel is compiled with numba (a dependency) on first use, ``cache=True`` and
``error_model="numpy"`` (a float division by zero gives inf/NaN instead of raising, so that
the branch-free loops vectorise; the divisors are ``b > 0`` and ``g' >= 1``): a fresh
install compiles once (seconds), later processes load the cache. Without numba, or with
``OBSERVERS_JIT=0`` in the environment, :func:`kernels` returns ``None`` and
:class:`~observers.discrete.SPRObserver` uses its numpy path (same estimates, slower).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from observers.monotone import DryFriction, LinearMap, MonotoneMap

__all__ = [
    "HIST_MAX",
    "StribeckForm",
    "StribeckFormMap",
    "buffer_rows",
    "jit_enabled",
    "kernel_coefficients",
    "kernels",
    "state_rows",
    "stribeck_form",
    "work_rows",
]

#: Most past output samples a state holds (cubic interpolation uses 3).
HIST_MAX = 3

# header of the coefficient vector (floats; integers stored exactly)
_N, _M, _NSUB, _DAMP, _STIFF, _DEG = 0, 1, 2, 3, 4, 5
_LEVEL, _T1, _T2, _C1, _C2, _VISC, _SLOPE0 = 6, 7, 8, 9, 10, 11, 12  # StribeckForm order
_B, _BETA, _KB, _ETOL = 13, 15, 17, 19  # per step k (0: main, 1: Euler half): [_B + k] ...
_OFF = 21  # offsets of (m_x, alpha, P, Gamma, delta, eps) per step, then W[q], W_end[q]
_HEADER = _OFF + 12 + 2 * (HIST_MAX + 1)
_ROUND = 4.4e-16  # rounding error bound of one addition-theorem update (measured <= 3.3e-16)
_SERIES_MAX = 0.2  # |x| up to which tanh(x) is taken from its series
_SMALL_N = 4  # up to this many observers, steps run per observer (no row loops)
# rows of the slip scratch of _step_all: gathered argument and anchor, then the results
_G_A, _G_S, _G_E1, _G_E2, _G_ER = 0, 1, 2, 3, 4
_R_Z, _R_S, _R_E1, _R_E2, _R_ER, _R_OK = 5, 6, 7, 8, 9, 10
_SCRATCH = 11


class StribeckForm(NamedTuple):
    """A scalar monotone map of the Stribeck form, ``rho(0) = [-level, level]`` and::

        rho(z) = (level + t1 tanh(c1 |z|) + t2 tanh(c2 |z|)) sign(z) + viscous z,  z != 0.

    The loop-transformed friction (13)-(14) is ``(Tsl, T1, T2, w1/2, w2/2, bl - m)`` (the
    order of :class:`rotor_gym.friction.StribeckCoefficients`); dry
    friction has ``t1 = t2 = 0``, a linear map ``level = t1 = t2 = 0``. The map must be
    monotone (``rho(z) - level`` non-decreasing for ``z > 0``), which whoever builds the
    form guarantees (e.g. :func:`rotor_gym.friction.loop_transform` checks ``m``).
    """

    level: float
    t1: float
    t2: float
    c1: float
    c2: float
    viscous: float


@runtime_checkable
class StribeckFormMap(Protocol):
    """A :class:`~observers.monotone.MonotoneMap` that states its :class:`StribeckForm`."""

    def stribeck_form(self) -> StribeckForm:
        """The coefficients of the map (exactly what its ``resolvent`` uses)."""
        ...


def stribeck_form(rho: MonotoneMap) -> StribeckForm | None:
    """The :class:`StribeckForm` of ``rho``, or ``None`` when it has none.

    :class:`~observers.monotone.LinearMap` and :class:`~observers.monotone.DryFriction` are
    recognised; any other map opts in with a ``stribeck_form()`` method.

    Raises
    ------
    ValueError
        If ``rho.stribeck_form()`` returns something else than a finite
        :class:`StribeckForm` with ``level >= 0``.
    """
    if isinstance(rho, LinearMap):
        return StribeckForm(0.0, 0.0, 0.0, 0.0, 0.0, rho.slope)
    if isinstance(rho, DryFriction):
        return StribeckForm(rho.level, 0.0, 0.0, 0.0, 0.0, rho.viscous)
    if isinstance(rho, StribeckFormMap):
        form = rho.stribeck_form()
        if not isinstance(form, StribeckForm):
            raise ValueError(
                f"{type(rho).__name__}.stribeck_form() must return a StribeckForm, "
                f"got {type(form).__name__}"
            )
        if not all(math.isfinite(v) for v in form) or form.level < 0.0:
            raise ValueError(f"StribeckForm must be finite with level >= 0, got {form}")
        return form
    return None


def state_rows(n: int) -> int:
    """Rows of the state array ``(rows, N)``: ``x`` (n), reported ``x^`` (n), ``z``,
    has-previous-substep flag, number of past samples, ``HIST_MAX`` samples (oldest
    first), the resolvent anchor ``(s*, tanh(c1 s*), tanh(c2 s*), err)`` (``err``: bound
    of the error of the two tanh values)."""
    return 2 * n + 6 + HIST_MAX + 1


def work_rows(n: int, substeps: int) -> int:
    """Rows of the scratch part of the kernel's buffer."""
    return 5 * n + 12 + substeps


def buffer_rows(n: int, m: int, substeps: int) -> int:
    """Rows of the kernel's buffer ``(rows, N)``: state (:func:`state_rows`), then ``u``
    (``m`` rows) and ``y`` (one row), then scratch (:func:`work_rows`)."""
    return state_rows(n) + m + 1 + work_rows(n, substeps)


def kernel_coefficients(
    *,
    form: StribeckForm,
    steps: tuple[dict[str, Any], dict[str, Any]],
    substeps: int,
    damping: bool,
    stiff: bool,
    degree: int,
    weights: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
) -> NDArray[np.float64]:
    """Pack every constant of an observer update into one read-only float vector.

    Parameters
    ----------
    form : StribeckForm
        The map ``rho``.
    steps : (dict, dict)
        Main step and Euler half-step, each with ``m_x`` (n), ``alpha`` (m), ``P`` (n, n),
        ``Gamma`` (n, m), ``delta`` (n), ``eps`` (n) and the floats ``b``, ``beta``.
    substeps : int
        Implicit steps per sample.
    damping, stiff : bool
        Transition damping; stiff output (both only for the midpoint rule).
    degree : int
        Interpolation degree = past samples kept (``1 .. HIST_MAX``).
    weights : list of (W, W_end)
        For ``q = 0 .. degree`` past samples: Lagrange weights ``(substeps, q + 1)`` at the
        evaluation points and at the sub-step ends (columns: past samples oldest first,
        then the new sample).

    Returns
    -------
    ndarray
        The coefficient vector read by the kernel.

    Raises
    ------
    ValueError
        If ``degree`` and ``weights`` do not match.
    """
    n = int(np.shape(steps[0]["P"])[0])
    m = int(np.size(steps[0]["alpha"]))
    if not 1 <= degree <= HIST_MAX or len(weights) != degree + 1:
        raise ValueError(f"degree must be in 1..{HIST_MAX} with degree + 1 weight pairs")
    head = np.zeros(_HEADER)
    head[[_N, _M, _NSUB, _DAMP, _STIFF, _DEG]] = (
        n, m, substeps, float(damping), float(stiff), degree,
    )  # fmt: skip
    head[_LEVEL : _VISC + 1] = form
    # slope of z + b (rho(z) - level) at 0+, for the first Newton start (as
    # friction_resolvent), and the Newton constant K / b = max|rho''|/2 (g' >= 1)
    head[_SLOPE0] = max(form.t1 * form.c1 + form.t2 * form.c2 + form.viscous, 0.0)
    curv = 2.0 / (3.0 * math.sqrt(3.0)) * (abs(form.t1) * form.c1**2 + abs(form.t2) * form.c2**2)
    for k, step in enumerate(steps):
        head[_B + k] = float(step["b"])
        head[_BETA + k] = float(step["beta"])
        head[_KB + k] = float(step["b"]) * curv
        # error allowed in the anchor's tanh values: its effect on g stays below 5e-17
        # (half the Newton acceptance), i.e. on the root below 5e-17 (g' >= 1)
        weight = float(step["b"]) * (abs(form.t1) + abs(form.t2))
        head[_ETOL + k] = 5e-17 / weight if weight > 0.0 else 1.0
    blocks: list[NDArray[np.float64]] = []
    pos = _HEADER
    slot = _OFF
    for step in steps:
        for key in ("m_x", "alpha", "P", "Gamma", "delta", "eps"):
            arr = np.ascontiguousarray(step[key], dtype=np.float64).ravel()
            head[slot] = pos
            blocks.append(arr)
            pos += arr.size
            slot += 1
    for q in range(HIST_MAX + 1):
        W, W_end = weights[min(q, degree)]
        head[slot] = pos
        head[slot + HIST_MAX + 1] = pos + W.size
        blocks += [np.ascontiguousarray(W).ravel(), np.ascontiguousarray(W_end).ravel()]
        pos += W.size + W_end.size
        slot += 1
    out = np.concatenate([head, *blocks])
    out.setflags(write=False)
    return out


# ---------------------------------------------------------------------- the kernel
# Plain Python, compiled by numba (see kernels()). Arrays: c (coefficients), and views of
# one buffer: S (state rows x N), UY (m + 1 rows: u, then y; x N), work (work_rows x N).
# Loops over the N observers are innermost (vectorised by LLVM) and run row by row. In each
# implicit step the slipping observers are gathered into a compact list whose common
# resolvent case (two Newton steps from the anchor) is one branch-free loop
# (_slip_two_steps); the rest (about 4 % of the solves in slip) run _resolvent_f.


def _tanh_series(x: float) -> float:
    """``tanh(x)`` for ``|x| <= _SERIES_MAX``: the odd series to ``x^17`` (the next term is
    below 1.3e-17)."""
    q = x * x
    p = -929569.0 / 638512875.0 + q * (6404582.0 / 10854718875.0)
    p = 21844.0 / 6081075.0 + q * p
    p = -1382.0 / 155925.0 + q * p
    p = 62.0 / 2835.0 + q * p
    p = -17.0 / 315.0 + q * p
    p = 2.0 / 15.0 + q * p
    p = -1.0 / 3.0 + q * p
    return x * (1.0 + q * p)


def _tanh_shift(e: float, x: float) -> float:
    """``tanh(t + x)`` from ``e = tanh(t)`` (addition theorem, ``|x| <= _SERIES_MAX``)."""
    tx = _tanh_series(x)
    return (e + tx) / (1.0 + e * tx)


def _newton_step(
    s: float, e1: float, e2: float, r: float, b: float, t1: float, c1: float, t2: float,
    c2: float, visc: float,
) -> float:  # fmt: skip
    """The Newton step ``-g(s)/g'(s)`` of the slip equation, with ``e1 = tanh(c1 s)``,
    ``e2 = tanh(c2 s)``."""
    g = s + b * (t1 * e1 + t2 * e2 + visc * s) - r
    dg = 1.0 + b * (t1 * c1 * (1.0 - e1 * e1) + t2 * c2 * (1.0 - e2 * e2) + visc)
    return -g / dg


def _slip_bracketed(
    r: float, b: float, t1: float, c1: float, t2: float, c2: float, visc: float, slope0: float
) -> float:
    """Root ``s`` of ``g`` by the safeguarded Newton iteration of
    :func:`rotor_gym.friction.friction_resolvent` (bracket ``[0, r]``)."""
    lo = 0.0
    hi = r
    s = r / (1.0 + b * slope0)
    for _ in range(100):
        e1 = math.tanh(c1 * s)
        e2 = math.tanh(c2 * s)
        g = s + b * (t1 * e1 + t2 * e2 + visc * s) - r
        if g < 0.0:
            lo = s
        elif g > 0.0:
            hi = s
        else:
            break
        dg = 1.0 + b * (t1 * c1 * (1.0 - e1 * e1) + t2 * c2 * (1.0 - e2 * e2) + visc)
        sn = s - g / dg if dg > 0.0 else 0.5 * (lo + hi)
        if not (lo < sn < hi):
            sn = 0.5 * (lo + hi)
        if abs(sn - s) <= 4e-16 * max(1.0, s):
            s = sn
            break
        s = sn
    return s


def _resolvent(
    c: Any, k: int, a: float, sa: float, e1: float, e2: float, err: float
) -> tuple[float, float, float, float, float]:
    """``z = (I + b_k rho)^-1 (a)`` and the updated anchor ``(s*, tanh(c1 s*),
    tanh(c2 s*), err)`` (``s* <= 0``: none), with the coefficients of step ``k``."""
    return _resolvent_f(
        a, c[_B + k], c[_LEVEL], c[_KB + k], c[_ETOL + k], c[_T1], c[_C1], c[_T2], c[_C2],
        c[_VISC], c[_SLOPE0], sa, e1, e2, err,
    )  # fmt: skip


def _resolvent_f(
    a: float, b: float, level: float, kb: float, etol: float, t1: float, c1: float,
    t2: float, c2: float, visc: float, slope0: float, sa: float, e1: float, e2: float,
    err: float,
) -> tuple[float, float, float, float, float]:  # fmt: skip
    """:func:`_resolvent` on floats only (no array argument: no reference counting in
    the compiled per-observer loop). ``err`` bounds the error of the anchor's ``tanh``
    values; they are recomputed exactly when it reaches ``etol``. NaN in, NaN out."""
    r = abs(a) - b * level
    if r <= 0.0:
        return 0.0, sa, e1, e2, err  # stick, decided exactly
    if not r < math.inf:
        return math.nan, sa, e1, e2, err
    if sa > 0.0:
        s = sa
        if err >= etol:
            e1 = math.tanh(c1 * s)
            e2 = math.tanh(c2 * s)
            err = 0.0
    else:
        s = r / (1.0 + b * slope0)
        e1 = math.tanh(c1 * s)
        e2 = math.tanh(c2 * s)
        err = 0.0
    for _ in range(8):
        d = _newton_step(s, e1, e2, r, b, t1, c1, t2, c2, visc)
        sn = s + d
        if not (0.0 < sn <= r):
            break
        if kb * d * d <= 1e-16 * max(1.0, sn):
            return (sn if a > 0.0 else -sn), s, e1, e2, err
        x1 = c1 * d
        x2 = c2 * d
        if abs(x1) <= _SERIES_MAX and abs(x2) <= _SERIES_MAX:
            # addition theorem; an error of e grows by (1 - tau^2)/(1 + e tau)^2, which is
            # <= 1 when e tau >= 0 and <= 1/(1 - |tau|)^2 <= 1 + 3|x| otherwise (|x| <= 0.2)
            g1 = 1.0 + 3.0 * abs(x1) if e1 * x1 < 0.0 else 1.0
            g2 = 1.0 + 3.0 * abs(x2) if e2 * x2 < 0.0 else 1.0
            e1 = _tanh_shift(e1, x1)
            e2 = _tanh_shift(e2, x2)
            err = err * max(g1, g2) + _ROUND
            if err >= etol:
                e1 = math.tanh(c1 * sn)
                e2 = math.tanh(c2 * sn)
                err = 0.0
        else:
            e1 = math.tanh(c1 * sn)
            e2 = math.tanh(c2 * sn)
            err = 0.0
        s = sn
    s = _slip_bracketed(r, b, t1, c1, t2, c2, visc, slope0)
    return (s if a > 0.0 else -s), s, math.tanh(c1 * s), math.tanh(c2 * s), 0.0


def _slip_two_steps(
    K: int, ga: Any, gs: Any, ge1: Any, ge2: Any, ger: Any, scr: Any, bl: float, b: float,
    kb: float, etol: float, t1: float, c1: float, t2: float, c2: float, visc: float,
) -> None:  # fmt: skip
    """The common case of :func:`_resolvent_f` for ``K`` gathered slipping observers, in
    two branch-free loops (vectorised by LLVM): Newton from a valid anchor, accepted at
    the first or the second iterate, with the series ``tanh`` in between (or, between the
    loops, the exact ``tanh`` where the anchor's error bound demands it). The same
    operations as :func:`_resolvent_f` (hence the same bits) where this applies;
    ``scr[_R_OK, j]`` is 0.0 where it does not (the caller then runs
    :func:`_resolvent_f`).

    Inputs (first ``K`` entries): the arguments ``ga`` and the anchors ``gs``, ``ge1``,
    ``ge2``, ``ger``; results in the ``scr`` rows ``_R_Z``, ``_R_S``, ``_R_E1``, ``_R_E2``,
    ``_R_ER``, ``_R_OK``."""
    rz, rs, re1, re2, rer, rok = (
        scr[_R_Z], scr[_R_S], scr[_R_E1], scr[_R_E2], scr[_R_ER], scr[_R_OK],
    )  # fmt: skip
    for j in range(K):  # first Newton step from the anchor
        a = ga[j]
        r = abs(a) - bl
        s = gs[j]
        e1 = ge1[j]
        e2 = ge2[j]
        err = ger[j]
        d = _newton_step(s, e1, e2, r, b, t1, c1, t2, c2, visc)
        sn = s + d
        valid = (s > 0.0) & (err < etol) & (r < math.inf) & (0.0 < sn) & (sn <= r)
        acc0 = kb * d * d <= 1e-16 * max(1.0, sn)
        x1 = c1 * d
        x2 = c2 * d
        series = (abs(x1) <= _SERIES_MAX) & (abs(x2) <= _SERIES_MAX)
        g1 = 1.0 + 3.0 * abs(x1) if e1 * x1 < 0.0 else 1.0
        g2 = 1.0 + 3.0 * abs(x2) if e2 * x2 < 0.0 else 1.0
        f1 = _tanh_shift(e1, x1)
        f2 = _tanh_shift(e2, x2)
        errn = err * max(g1, g2) + _ROUND
        first = valid & acc0
        rz[j] = sn if a > 0.0 else -sn
        rs[j] = s if first else sn
        re1[j] = e1 if first else f1
        re2[j] = e2 if first else f2
        rer[j] = err if first else errn
        # 1: accepted; 2: go on to the second step; 0: not the common case
        rok[j] = 1.0 if first else (2.0 if valid & (not acc0) & series else 0.0)
    for j in range(K):
        if rok[j] == 2.0 and rer[j] >= etol:  # the bound reached: exact tanh (as there)
            re1[j] = math.tanh(c1 * rs[j])
            re2[j] = math.tanh(c2 * rs[j])
            rer[j] = 0.0
    for j in range(K):  # second step from sn
        a = ga[j]
        r = abs(a) - bl
        sn = rs[j]
        f1 = re1[j]
        f2 = re2[j]
        dd = _newton_step(sn, f1, f2, r, b, t1, c1, t2, c2, visc)
        snn = sn + dd
        acc1 = (0.0 < snn) & (snn <= r) & (kb * dd * dd <= 1e-16 * max(1.0, snn))
        second = (rok[j] == 2.0) & acc1
        root = snn if a > 0.0 else -snn
        rz[j] = root if second else rz[j]
        rok[j] = 1.0 if (rok[j] == 1.0) | second else 0.0


def _step_all(
    c: Any,
    k: int,
    work: Any,
    src: int,
    dst: int,
    ysrc: Any,
    yrow: int,
    switches: bool,
    scr: Any,
    idx: Any,
) -> bool:
    """Implicit step ``k`` for every observer: ``work[src:src+n] -> work[dst:dst+n]``
    with the interpolated output ``ysrc[yrow]``; ``z`` into the ZN row. With
    ``switches``, flag the observers whose stick/slip status changed against the ZP row
    (SW row) and return whether any did. ``scr`` (``_SCRATCH`` x N floats) and ``idx``
    (N ints) are scratch: the slipping observers are gathered into them, their common
    resolvent case solved in one vectorised loop (:func:`_slip_two_steps`), the rest by
    :func:`_resolvent_f` (same results as calling it for every observer)."""
    n = int(c[_N])
    N = work.shape[1]
    o_mx = int(c[_OFF + 6 * k])
    o_P = int(c[_OFF + 6 * k + 2])
    o_de = int(c[_OFF + 6 * k + 4])
    o_ep = int(c[_OFF + 6 * k + 5])
    b = c[_B + k]
    beta = c[_BETA + k]
    A = 3 * n
    WW = A + 1
    ZN = A + 2
    ZP = A + 3
    HP = A + 4
    SW = A + 5
    AU = A + 6 + k
    GU = 3 * n + 8 + k * n
    ANC = 5 * n + 8
    yv = ysrc[yrow]
    av = work[A]
    au = work[AU]
    if n == 3:  # one pass (same order of operations as the loops below)
        m0, m1, m2 = c[o_mx], c[o_mx + 1], c[o_mx + 2]
        x0, x1, x2 = work[src], work[src + 1], work[src + 2]
        for e in range(N):
            av[e] = au[e] + beta * yv[e] + m0 * x0[e] + m1 * x1[e] + m2 * x2[e]
    else:
        for e in range(N):
            av[e] = au[e] + beta * yv[e]
        for j in range(n):
            cm = c[o_mx + j]
            xs = work[src + j]
            for e in range(N):
                av[e] += cm * xs[e]
    level = c[_LEVEL]
    bl = b * level
    kb, etol, t1, c1, t2, c2 = c[_KB + k], c[_ETOL + k], c[_T1], c[_C1], c[_T2], c[_C2]
    visc, slope0 = c[_VISC], c[_SLOPE0]
    # stick (z = 0.0, decided as in _resolvent_f) or slip
    zv = work[ZN]
    anc, ae1, ae2, aer = work[ANC], work[ANC + 1], work[ANC + 2], work[ANC + 3]
    K = 0
    for e in range(N):
        K += 0 if abs(av[e]) <= bl else 1
    rz, rs, re1, re2, rer, rok = (
        scr[_R_Z], scr[_R_S], scr[_R_E1], scr[_R_E2], scr[_R_ER], scr[_R_OK],
    )  # fmt: skip
    if 2 * K >= N:  # mostly slip: every observer through the vectorised loops, in place
        _slip_two_steps(N, av, anc, ae1, ae2, aer, scr, bl, b, kb, etol, t1, c1, t2, c2, visc)
        for e in range(N):  # stick lanes end with _R_OK = 0 (r <= 0): z = 0, anchor kept
            ok = rok[e] == 1.0
            zv[e] = rz[e] if ok else 0.0
            anc[e] = rs[e] if ok else anc[e]
            ae1[e] = re1[e] if ok else ae1[e]
            ae2[e] = re2[e] if ok else ae2[e]
            aer[e] = rer[e] if ok else aer[e]
        for e in range(N):
            if rok[e] != 1.0 and not abs(av[e]) <= bl:  # slip, not the common case
                zv[e], anc[e], ae1[e], ae2[e], aer[e] = _resolvent_f(
                    av[e], b, level, kb, etol, t1, c1, t2, c2, visc, slope0,
                    anc[e], ae1[e], ae2[e], aer[e],
                )  # fmt: skip
    else:  # gather the slipping observers
        K = 0
        for e in range(N):
            zv[e] = 0.0
            idx[K] = e
            K += 0 if abs(av[e]) <= bl else 1
        for j in range(K):
            e = idx[j]
            scr[_G_A, j] = av[e]
            scr[_G_S, j] = anc[e]
            scr[_G_E1, j] = ae1[e]
            scr[_G_E2, j] = ae2[e]
            scr[_G_ER, j] = aer[e]
        _slip_two_steps(
            K, scr[_G_A], scr[_G_S], scr[_G_E1], scr[_G_E2], scr[_G_ER], scr,
            bl, b, kb, etol, t1, c1, t2, c2, visc,
        )  # fmt: skip
        for j in range(K):
            e = idx[j]
            if rok[j] != 0.0:
                zv[e] = rz[j]
                anc[e] = rs[j]
                ae1[e] = re1[j]
                ae2[e] = re2[j]
                aer[e] = rer[j]
            else:
                zv[e], anc[e], ae1[e], ae2[e], aer[e] = _resolvent_f(
                    av[e], b, level, kb, etol, t1, c1, t2, c2, visc, slope0,
                    anc[e], ae1[e], ae2[e], aer[e],
                )  # fmt: skip
    wv = work[WW]
    for e in range(N):
        wv[e] = (av[e] - zv[e]) / b
    anyswitch = False
    if switches and c[_DAMP] != 0.0:
        hp, zp, swv = work[HP], work[ZP], work[SW]
        count = 0
        for e in range(N):
            sw = (hp[e] != 0.0) & ((zv[e] == 0.0) != (zp[e] == 0.0))
            swv[e] = 1.0 if sw else 0.0
            count += 1 if sw else 0
        anyswitch = count > 0
    for i in range(n):
        out = work[dst + i]
        gi = work[GU + i]
        de = c[o_de + i]
        ep = c[o_ep + i]
        if n == 3:  # one pass (same order of operations as the loops below)
            p0, p1, p2 = c[o_P + 3 * i], c[o_P + 3 * i + 1], c[o_P + 3 * i + 2]
            x0, x1, x2 = work[src], work[src + 1], work[src + 2]
            for e in range(N):
                out[e] = gi[e] + de * yv[e] - ep * wv[e] + p0 * x0[e] + p1 * x1[e] + p2 * x2[e]
            continue
        for e in range(N):
            out[e] = gi[e] + de * yv[e] - ep * wv[e]
        for j in range(n):
            p = c[o_P + i * n + j]
            xs = work[src + j]
            for e in range(N):
                out[e] += p * xs[e]
    return anyswitch


def _step_one(c: Any, k: int, work: Any, src: int, dst: int, e: int, yv: float) -> float:
    """Implicit step ``k`` of observer ``e`` alone (same arithmetic as :func:`_step_all`);
    returns ``z``."""
    n = int(c[_N])
    o_mx = int(c[_OFF + 6 * k])
    o_P = int(c[_OFF + 6 * k + 2])
    o_de = int(c[_OFF + 6 * k + 4])
    o_ep = int(c[_OFF + 6 * k + 5])
    b = c[_B + k]
    AU = 3 * n + 6 + k
    GU = 3 * n + 8 + k * n
    ANC = 5 * n + 8
    a = work[AU, e] + c[_BETA + k] * yv
    for j in range(n):
        a += c[o_mx + j] * work[src + j, e]
    if abs(a) <= b * c[_LEVEL]:
        z = 0.0  # stick (decided as in _resolvent, without the call)
    else:
        z, sa, e1, e2, err = _resolvent_f(
            a, b, c[_LEVEL], c[_KB + k], c[_ETOL + k], c[_T1], c[_C1], c[_T2], c[_C2],
            c[_VISC], c[_SLOPE0], work[ANC, e], work[ANC + 1, e], work[ANC + 2, e],
            work[ANC + 3, e],
        )  # fmt: skip
        work[ANC, e] = sa
        work[ANC + 1, e] = e1
        work[ANC + 2, e] = e2
        work[ANC + 3, e] = err
    w = (a - z) / b
    for i in range(n):
        s = work[GU + i, e] + c[o_de + i] * yv - c[o_ep + i] * w
        for j in range(n):
            s += c[o_P + i * n + j] * work[src + j, e]
        work[dst + i, e] = s
    return z


def _interpolate(c: Any, S: Any, UY: Any, work: Any) -> None:
    """The interpolated outputs at the evaluation points of every sub-step (YI rows); the
    sub-step ends, needed only where a stick/slip switch occurs, by :func:`_y_end`."""
    n = int(c[_N])
    m = int(c[_M])
    nsub = int(c[_NSUB])
    N = S.shape[1]
    Q = 2 * n + 2
    H0 = 2 * n + 3
    YI = 5 * n + 12
    y = UY[m]
    q0 = int(S[Q, 0])
    uniform = N > _SMALL_N  # row loops pay off for many observers only
    for e in range(N):
        if S[Q, e] != S[Q, 0]:
            uniform = False
            break
    if uniform:
        o_w = int(c[_OFF + 12 + q0])
        for i in range(nsub):
            out = work[YI + i]
            wy = c[o_w + i * (q0 + 1) + q0]
            if q0 == HIST_MAX == 3:  # one pass (same order of operations as below)
                w0, w1, w2 = c[o_w + 4 * i], c[o_w + 4 * i + 1], c[o_w + 4 * i + 2]
                h0, h1, h2 = S[H0], S[H0 + 1], S[H0 + 2]
                for e in range(N):
                    out[e] = wy * y[e] + w0 * h0[e] + w1 * h1[e] + w2 * h2[e]
                continue
            for e in range(N):
                out[e] = wy * y[e]
            for j in range(q0):
                wj = c[o_w + i * (q0 + 1) + j]
                hj = S[H0 + j]
                for e in range(N):
                    out[e] += wj * hj[e]
    else:
        for e in range(N):
            q = int(S[Q, e])
            o_w = int(c[_OFF + 12 + q])
            for i in range(nsub):
                v = c[o_w + i * (q + 1) + q] * y[e]
                for j in range(q):
                    v += c[o_w + i * (q + 1) + j] * S[H0 + j, e]
                work[YI + i, e] = v


def _y_end(c: Any, S: Any, UY: Any, e: int, i: int) -> float:
    """The interpolated output of observer ``e`` at the end of sub-step ``i`` (the same
    operations as a row of :func:`_interpolate`)."""
    n = int(c[_N])
    q = int(S[2 * n + 2, e])
    o_w = int(c[_OFF + 12 + (HIST_MAX + 1) + q])
    v = c[o_w + i * (q + 1) + q] * UY[int(c[_M]), e]
    for j in range(q):
        v += c[o_w + i * (q + 1) + j] * S[2 * n + 3 + j, e]
    return v


def _parts(buf: Any, n: int, m: int) -> tuple[Any, Any, Any]:
    """The views of the kernel's buffer: state ``S``, inputs ``UY``, scratch ``work``."""
    s_end = 2 * n + 7 + HIST_MAX
    return buf[:s_end], buf[s_end : s_end + m + 1], buf[s_end + m + 1 :]


def _advance(c: Any, buf: Any) -> int:
    """One sampling period of all ``N`` observers into the scratch rows of ``buf`` (the
    state ``S`` is only read; :func:`_commit` stores the result). Returns ``-1``, or the
    first observer whose state became non-finite."""
    n, m, nsub, stiff = int(c[_N]), int(c[_M]), int(c[_NSUB]), c[_STIFF] != 0.0
    S, UY, work = _parts(buf, n, m)
    N = S.shape[1]
    CUR, NEW, HALF = 0, n, 2 * n
    ZN, ZP, HP, SW = 3 * n + 2, 3 * n + 3, 3 * n + 4, 3 * n + 5
    AU, GU, ANC = 3 * n + 6, 3 * n + 8, 5 * n + 8
    YI = 5 * n + 12
    Z, HAS, SA = 2 * n, 2 * n + 1, 2 * n + 3 + HIST_MAX
    # input terms of both steps: alpha_k . u and Gamma_k u
    for k in range(2):
        o_al = int(c[_OFF + 6 * k + 1])
        o_Ga = int(c[_OFF + 6 * k + 3])
        for e in range(N):
            work[AU + k, e] = 0.0
        for j in range(m):
            cj = c[o_al + j]
            for e in range(N):
                work[AU + k, e] += cj * UY[j, e]
        for i in range(n):
            g = GU + k * n + i
            for e in range(N):
                work[g, e] = 0.0
            for j in range(m):
                cij = c[o_Ga + i * m + j]
                for e in range(N):
                    work[g, e] += cij * UY[j, e]
    _interpolate(c, S, UY, work)
    for j in range(n):
        for e in range(N):
            work[CUR + j, e] = S[j, e]
    # row by row (rows are N apart: a loop over observers touching many rows is slow)
    for e in range(N):
        work[ZP, e] = S[Z, e]
    for e in range(N):
        work[HP, e] = S[HAS, e]
    for j in range(4):
        for e in range(N):
            work[ANC + j, e] = S[SA + j, e]
    damp = c[_DAMP] != 0.0
    small = N <= _SMALL_N
    scr = np.empty((_SCRATCH, 1 if small else N))
    idx = np.empty(1 if small else N, dtype=np.int64)
    cur, new = CUR, NEW  # the state rows swap roles each sub-step (no copy)
    for i in range(nsub):
        if small:  # few observers: scalar steps (same arithmetic, no row loops)
            for e in range(N):
                z = _step_one(c, 0, work, cur, new, e, work[YI + i, e])
                work[ZN, e] = z
                if damp and work[HP, e] != 0.0 and ((z == 0.0) != (work[ZP, e] == 0.0)):
                    work[SW, e] = 1.0
                    _step_one(c, 1, work, cur, HALF, e, work[YI + i, e])
                    work[ZN, e] = _step_one(c, 1, work, HALF, new, e, _y_end(c, S, UY, e, i))
        elif _step_all(c, 0, work, cur, new, work, YI + i, True, scr, idx):
            # stick/slip switch: two implicit Euler half-steps instead (L-stable)
            for e in range(N):
                if work[SW, e] != 0.0:
                    _step_one(c, 1, work, cur, HALF, e, work[YI + i, e])
                    work[ZN, e] = _step_one(c, 1, work, HALF, new, e, _y_end(c, S, UY, e, i))
        if stiff and i == nsub - 1:
            # x_bar = (x_k + x_{k+1})/2 of the last step
            for j in range(n):
                for e in range(N):
                    work[HALF + j, e] = 0.5 * (work[cur + j, e] + work[new + j, e])
        cur, new = new, cur
        for e in range(N):
            work[ZP, e] = work[ZN, e]
        if i == 0:
            for e in range(N):
                work[HP, e] = 1.0
    if stiff:
        # reported estimate: implicit Euler half-step from x_bar with the new sample
        if small:
            for e in range(N):
                _step_one(c, 1, work, HALF, new, e, UY[m, e])
        else:
            _step_all(c, 1, work, HALF, new, UY, m, False, scr, idx)
    OUT = new if stiff else cur
    finite = True
    for e in range(N):
        finite &= work[ZP, e] == work[ZP, e]
    for j in range(n):
        for e in range(N):
            finite &= abs(work[cur + j, e]) < math.inf
        for e in range(N):
            finite &= abs(work[OUT + j, e]) < math.inf
    if not finite:  # the first observer with a non-finite value
        for e in range(N):
            if not work[ZP, e] == work[ZP, e]:
                return e
            for j in range(n):
                if not (abs(work[cur + j, e]) < math.inf and abs(work[OUT + j, e]) < math.inf):
                    return e
    return -1


def _commit(c: Any, buf: Any) -> None:
    """Store the result of the last :func:`_advance` of ``buf`` as the new state: the
    sample history shifted by the new ``y``, the friction argument, the resolvent anchors
    and the estimates."""
    n, m, nsub, stiff = int(c[_N]), int(c[_M]), int(c[_NSUB]), c[_STIFF] != 0.0
    S, UY, work = _parts(buf, n, m)
    deg = int(c[_DEG])
    N = S.shape[1]
    ZP, ANC = 3 * n + 3, 5 * n + 8
    Z, HAS, Q, H0, SA = 2 * n, 2 * n + 1, 2 * n + 2, 2 * n + 3, 2 * n + 3 + HIST_MAX
    # the state rows swapped roles once per sub-step in _advance
    cur, new = (0, n) if nsub % 2 == 0 else (n, 0)
    OUT = new if stiff else cur
    y = UY[m]
    q0 = int(S[Q, 0])
    uniform = True
    for e in range(N):
        uniform &= S[Q, e] == S[Q, 0]
    if uniform:  # all hold q0 past samples: shift the history row by row
        keep = q0 + 1 if q0 < deg else deg
        first = q0 + 1 - keep
        for j in range(keep - 1):
            for e in range(N):
                S[H0 + j, e] = S[H0 + first + j, e]
        for e in range(N):
            S[H0 + keep - 1, e] = y[e]
        for e in range(N):
            S[Q, e] = keep
    else:
        for e in range(N):
            q = int(S[Q, e])
            keep = q + 1 if q < deg else deg
            first = q + 1 - keep
            for j in range(keep - 1):
                S[H0 + j, e] = S[H0 + first + j, e]
            S[H0 + keep - 1, e] = y[e]
            S[Q, e] = keep
    for e in range(N):
        S[Z, e] = work[ZP, e]
    for e in range(N):
        S[HAS, e] = 1.0
    for j in range(4):
        for e in range(N):
            S[SA + j, e] = work[ANC + j, e]
    for j in range(n):
        for e in range(N):
            S[j, e] = work[cur + j, e]
        for e in range(N):
            S[n + j, e] = work[OUT + j, e]


def _update(c: Any, buf: Any, phase: int) -> int:
    """One sampling period of all ``N`` observers, in place. ``buf`` (``buffer_rows`` x N)
    stacks the state ``S`` (``state_rows``), the held inputs ``u`` and the new output
    samples ``y`` (``m + 1`` rows), and the scratch rows (one array: a cheaper call).
    ``phase`` 0: advance and store; 1: advance only (:func:`_advance`: the state is
    unchanged, the result waits in the scratch rows); 2: store the result of the last
    phase-1 call (:func:`_commit`). Returns ``-1``, or the first observer whose state
    became non-finite (then ``S`` is left unchanged)."""
    if phase != 2:
        bad = _advance(c, buf)
        if bad >= 0 or phase == 1:
            return bad
    _commit(c, buf)
    return -1


# ---------------------------------------------------------------------- compilation
_KERNEL: Callable[..., int] | None = None
_JIT: bool | None = None


def jit_enabled() -> bool:
    """Whether the compiled kernel is in use (numba importable, ``OBSERVERS_JIT`` not 0)."""
    kernels()
    return bool(_JIT)


def kernels() -> Callable[..., int] | None:
    """The compiled update ``update(c, buf, phase) -> int`` (see :func:`_update`), or
    ``None`` without numba or with ``OBSERVERS_JIT=0``.

    Compilation is lazy (the first update) and cached on disk by numba (``cache=True``);
    where no cache directory is writable it compiles uncached, with one warning. A
    missing numba is reported once with a ``RuntimeWarning``.
    """
    global _KERNEL, _JIT
    if _JIT is not None:
        return _KERNEL
    if os.environ.get("OBSERVERS_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
        _JIT = False
        return None
    try:
        import numba
        from numba.extending import register_jitable
    except ImportError as exc:  # a broken install: say so once, keep working
        warnings.warn(
            f"numba is not importable ({exc}); the SPR observer falls back to its numpy "
            "path (same estimates, about 100x slower). Install numba to restore speed.",
            RuntimeWarning,
            stacklevel=3,
        )
        _JIT = False
        return None
    for helper in (
        _tanh_series, _tanh_shift, _newton_step, _slip_bracketed, _resolvent, _resolvent_f,
        _slip_two_steps, _step_all, _step_one, _interpolate, _y_end, _parts, _advance, _commit,
    ):  # fmt: skip
        register_jitable(helper)  # callable from compiled code; still plain Python here
    try:
        _KERNEL = numba.njit(cache=True, nogil=True, error_model="numpy")(_update)
    except RuntimeError as exc:  # "cannot cache function ...: no locator available"
        if "cannot cache" not in str(exc):
            raise
        warnings.warn(
            "no writable cache directory for the compiled SPR observer (read-only install; "
            "set NUMBA_CACHE_DIR to a writable folder to keep the compiled code): it "
            f"compiles in every process ({exc})",
            RuntimeWarning,
            stacklevel=3,
        )
        _KERNEL = numba.njit(cache=False, nogil=True, error_model="numpy")(_update)
    _JIT = True
    return _KERNEL
