"""Chattering-free time discretisation of the observer (5): implicit Euler and midpoint (10).

Exact scalar reduction
----------------------
Both the plant (14) and the observer (5) have the form

.. math::

    \\dot x \\in F x + v(t) - G \\rho(M x + d(t)),

plant: ``F = A~, M = H, v = B u, d = 0``; observer: ``F = A~ - LC, M = H - KC,
v = B u + L y, d = K y``. The one-parameter family of implicit steps (``theta = 1``:
implicit Euler, ``theta = 1/2``: implicit midpoint rule (10))::

    x_theta = x_k + theta h (F x_theta + v - G w),   w in rho(M x_theta + d),
    x_{k+1} = x_theta                  (Euler, v and d at t_{k+1})
    x_{k+1} = 2 x_theta - x_k          (midpoint, v and d at t_k + h/2)

is *linear* in ``x_theta`` once the friction value ``w`` is fixed. With
``S = (I - theta h F)^-1`` and ``r = x_k + theta h v``::

    x_theta = S r - theta h S G w,
    z := M x_theta + d = a - b w,   a = M S r + d,   b = theta h M S G,

so the step is the scalar inclusion ``a - z in b rho(z)``, i.e. ``z = (I + b rho)^-1 (a)``,
the exact resolvent of the monotone map, then ``w = (a - z)/b`` and ``x_theta`` follow.
Stick (``z == 0.0``) is decided exactly, hence no chattering.

``b > 0`` for every ``h > 0`` when ``(F, G, M)`` is SPR: with ``q = S G``,
``b = theta h G^T P q = theta h q^T (I - theta h F)^T P q
= theta h (q^T P q + (theta h/2) q^T Q q) > 0``. For a plant (``M = H``) it holds for
small ``h`` (``b ~ theta h H G``); it is checked either way.

Exact dissipation
-----------------
Run the plant and the observer by the same rule and step, with the observer fed
``y = C x`` at the plant's evaluation point (for the midpoint rule that is
``(y_k + y_{k+1})/2``, i.e. linear interpolation with one substep). The error obeys
``e_{k+1} = e_k + h(F e_theta - G dw)`` with ``dw (M e_theta) >= 0`` (monotone ``rho``), and
for ``V = e^T P e``::

    Euler:     V_{k+1} - V_k <= -h e_{k+1}^T Q e_{k+1} - (e_{k+1} - e_k)^T P (e_{k+1} - e_k),
    midpoint:  V_{k+1} - V_k  = -h e_m^T Q e_m - 2 h (M e_m) dw <= -h e_m^T Q e_m,

``e_m = (e_k + e_{k+1})/2``: ``V`` is non-increasing exactly, for every step size (tested).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.implicit_kernel import (
    buffer_rows,
    kernel_coefficients,
    kernels,
    state_rows,
    stribeck_form,
)
from observers.lure import LureSystem
from observers.monotone import MonotoneMap
from observers.spr import observer_matrices
from observers.threads import MIN_BLOCK as MIN_BLOCK  # also importable from here
from observers.threads import block_bounds, check_threads, step_blocks
from observers.validation import as_matrix

__all__ = ["ImplicitLureStep", "Interpolation", "Method", "SPRObserver", "lagrange_weights"]

Method = Literal["midpoint", "euler"]
Interpolation = Literal["linear", "quadratic", "cubic"]
_DEGREE = {"linear": 1, "quadratic": 2, "cubic": 3}


def _theta(method: str) -> float:
    if method == "midpoint":
        return 0.5
    if method == "euler":
        return 1.0
    raise ValueError(f"method must be 'midpoint' or 'euler', got {method!r}")


class ImplicitLureStep:
    """One implicit Euler / midpoint step of ``x' in F x + v - G rho(M x + d)``.

    Parameters
    ----------
    F : array_like, shape (n, n)
        Linear part.
    G : array_like, shape (n, 1)
        Nonlinearity input (scalar ``rho``).
    M : array_like, shape (1, n)
        Nonlinearity argument.
    rho : MonotoneMap
        Scalar maximal monotone map with an exact resolvent.
    h : float
        Step size ``> 0``.
    method : {"midpoint", "euler"}
        Implicit midpoint rule (10) or implicit Euler.

    Raises
    ------
    ValueError
        On bad shapes, ``h <= 0``, an unknown method, ``I - theta h F`` singular, or
        ``b = theta h M (I - theta h F)^-1 G <= 0`` (the step would not be a resolvent).
    """

    def __init__(
        self,
        F: ArrayLike,
        G: ArrayLike,
        M: ArrayLike,
        rho: MonotoneMap,
        h: float,
        method: Method = "midpoint",
    ) -> None:
        F_ = as_matrix(F, "F", (None, None))
        n = F_.shape[0]
        if F_.shape != (n, n):
            raise ValueError(f"F must be square, got shape {F_.shape}")
        G_ = as_matrix(G, "G", (n, 1))
        M_ = as_matrix(M, "M", (1, n))
        h = float(h)
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"step size h must be finite and > 0, got {h!r}")
        self.theta = _theta(method)
        self.method = method
        self.h = h
        self.rho = rho
        th = self.theta * h
        try:
            S = np.linalg.inv(np.eye(n) - th * F_)
        except np.linalg.LinAlgError:
            raise ValueError(f"I - {self.theta}*h*F is singular for h = {h}") from None
        self._S_T = np.ascontiguousarray(S.T)
        self._SG = (S @ G_).ravel()
        self._MS = (M_ @ S).ravel()
        self.b = float(th * (M_ @ S @ G_)[0, 0])
        if not (self.b > 0.0):
            raise ValueError(
                f"b = theta*h*M (I - theta*h*F)^-1 G = {self.b:.3g} is not > 0: the implicit "
                "step is not a resolvent of rho (reduce h or use SPR gains)"
            )
        self._th = th

    def __call__(
        self, x: NDArray[np.float64], v: NDArray[np.float64], d: NDArray[np.float64] | float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Advance ``x`` (shape ``(..., n)``) by one step.

        Parameters
        ----------
        x : ndarray, shape (..., n)
            State at ``t_k``.
        v : ndarray, shape (..., n)
            Affine input ``v`` at the evaluation time (``t_{k+1}`` for Euler, ``t_k + h/2``
            for midpoint).
        d : ndarray, shape (...,), or float
            Offset ``d`` of the argument of ``rho`` at the evaluation time.

        Returns
        -------
        x_next : ndarray, shape (..., n)
            State at ``t_{k+1}``.
        z : ndarray, shape (...,)
            Argument of ``rho`` at the evaluation point (exactly ``0.0`` in stick).
        w : ndarray, shape (...,)
            The element of ``rho(z)`` selected by the step (``a - z = b w``).
        """
        r = x + self._th * v
        a = r @ self._MS + d
        z = np.asarray(self.rho.resolvent(a, self.b), dtype=np.float64)
        w = (a - z) / self.b
        x_th = r @ self._S_T - (self._th * w)[..., None] * self._SG
        x_next = x_th if self.theta == 1.0 else 2.0 * x_th - x
        return x_next, z, w

    def affine_maps(
        self, B: NDArray[np.float64], L: NDArray[np.float64], K: NDArray[np.float64]
    ) -> dict[str, Any]:
        """The step as affine maps of ``x``, ``u`` and a scalar output ``y`` for the
        observer ``v = B u + L y``, ``d = K y`` (``p = 1``), see
        :mod:`observers.implicit_kernel`::

            a = m_x . x + alpha . u + beta y,   x_next = P x + Gamma u + delta y - eps w.

        Returns
        -------
        dict
            ``m_x`` (n), ``alpha`` (m), ``P`` (n, n), ``Gamma`` (n, m), ``delta`` (n),
            ``eps`` (n), ``b`` and ``beta`` (floats).
        """
        S = self._S_T.T
        n = S.shape[0]
        th = self._th
        f = 1.0 if self.theta == 1.0 else 2.0  # x_next = x_theta, or 2 x_theta - x
        L_col = np.asarray(L, dtype=np.float64).reshape(n)
        return {
            "m_x": self._MS.copy(),
            "alpha": th * (self._MS @ B),
            "P": S.copy() if f == 1.0 else 2.0 * S - np.eye(n),
            "Gamma": f * th * (S @ B),
            "delta": f * th * (S @ L_col),
            "eps": f * th * self._SG,
            "b": self.b,
            "beta": float(th * (self._MS @ L_col) + np.asarray(K, dtype=np.float64).item()),
        }

    @classmethod
    def for_plant(
        cls, system: LureSystem, h: float, method: Method = "midpoint"
    ) -> ImplicitLureStep:
        """The step for the plant ``x' in A x + B u - G rho(H x)`` (``v = B u``, ``d = 0``)."""
        return cls(system.A, system.G, system.H, system.rho, h, method)


def lagrange_weights(nodes: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """Lagrange interpolation weights: ``W[i, j] = l_j(points[i])`` for the given nodes.

    Parameters
    ----------
    nodes : array_like, shape (q,)
        Distinct interpolation nodes.
    points : array_like, shape (r,)
        Evaluation points.

    Returns
    -------
    ndarray, shape (r, q)
        ``sum_j W[i, j] f(nodes[j])`` is the interpolant at ``points[i]``.

    Raises
    ------
    ValueError
        If the nodes are not distinct.
    """
    xs = np.asarray(nodes, dtype=np.float64).ravel()
    ts = np.asarray(points, dtype=np.float64).ravel()
    if np.unique(xs).size != xs.size:
        raise ValueError("interpolation nodes must be distinct")
    W = np.ones((ts.size, xs.size))
    for j in range(xs.size):
        for k in range(xs.size):
            if k != j:
                W[:, j] *= (ts - xs[k]) / (xs[j] - xs[k])
    return W


class SPRObserver:
    """Discrete-time SPR observer (5) fed with sampled ``u`` and ``y``.

    Each :meth:`update` covers one sampling period ``dt``: ``u`` is held constant over it
    (zero-order hold, as applied by the plant) and ``y`` is interpolated between the
    samples by a polynomial through the new sample and the last ``degree`` ones (fewer
    right after a reset); the period is integrated with ``substeps`` implicit steps
    (:class:`ImplicitLureStep`), each reduced exactly to the resolvent of ``rho``.

    Two refinements of the midpoint rule (10), both on by default, both switchable off to
    get the plain rule (for which the exact dissipation property of the module docstring
    is tested):

    * ``transition_damping``: the midpoint rule is A- but not L-stable. When a step's
      evaluation point catches the stick (``z_mid == 0`` with ``z != 0`` before),
      ``z_{k+1} = 2 z_mid - z_k = -z_k``: the endpoint overshoots the constraint and the
      overshoot alternates in sign, undamped, for the whole stick phase (an estimation
      error of about ``h |d x3/dt|``, ~1.8e-3 for the paper's run). A substep whose
      stick/slip status differs from the previous one is therefore replaced by two
      implicit Euler half-steps (L-stable: the endpoint satisfies the inclusion itself),
      in the spirit of Rannacher's damping steps after nonsmooth events.
    * ``stiff_output``: the estimate returned at the sample time is an implicit Euler
      half-step from the last midpoint value ``x_bar = (x_{k+1} + x_k)/2`` (the
      second-order accurate point of the rule) to ``t_{k+1}`` with the new sample ``y``.
      This only changes what is reported, not the recursion; in stick the reported estimate
      satisfies the constraint exactly.

    The state may carry a batch shape: ``x0_hat`` of shape ``(..., n)`` gives independent
    observers (one per environment) advanced together; ``u`` and ``y`` then have shapes
    ``(..., m)`` and ``(..., p)`` (the last axis may be dropped when it is 1).
    :meth:`restart` restarts some observers of a batch (one episode ending while the
    others go on).

    When ``rho`` has a Stribeck form (:func:`observers.implicit_kernel.stribeck_form`: the
    rotor's friction, dry friction, linear maps) and ``p = 1``, every update is one call of
    the compiled kernel :mod:`observers.implicit_kernel` (numba; the same estimates as
    the numpy path to <= 1e-12, ``tests/observers/test_implicit_kernel.py``); otherwise, or without
    numba, the numpy path runs. :attr:`uses_kernel` tells which.

    Parameters
    ----------
    system : LureSystem
        Plant model (``A~``, ``B``, ``C``, ``G``, ``H``, scalar ``rho``).
    L : array_like, shape (n, p)
        Output-injection gain.
    K : array_like, shape (1, p)
        Gain inside the nonlinearity.
    x0_hat : array_like, shape (..., n)
        Initial estimate.
    dt : float
        Sampling period of ``u`` and ``y``.
    substeps : int
        Implicit steps per sampling period (``h = dt/substeps``).
    method : {"midpoint", "euler"}
        Implicit midpoint rule (10) (second order on smooth pieces) or implicit Euler.
    y_interp : {"linear", "quadratic", "cubic"}
        Degree of the interpolation of ``y`` inside a period.
    y0 : array_like, optional
        Output sample at the initial time (needed for interpolation over the first
        period; without it the first period uses the new sample only).
    transition_damping : bool
        Damp stick/slip transitions of the midpoint rule (see above).
    stiff_output : bool
        Report the implicit-Euler end value of the last midpoint step (see above).
    threads : int or None
        Threads that step a batch on the compiled kernel: the ``N`` observers are split
        into that many column blocks, stepped at once (the kernel releases the GIL; the
        estimates are bit-identical to one block, :mod:`observers.threads`). ``None``: one
        block per :data:`observers.threads.MIN_BLOCK` observers, at most one per CPU.
        Default 1 (the calling thread).

    Raises
    ------
    ValueError
        On bad shapes, non-finite values, ``l != 1``, ``dt <= 0``, ``substeps < 1``,
        ``threads < 1`` or an unknown method / interpolation.
    """

    def __init__(
        self,
        system: LureSystem,
        L: ArrayLike,
        K: ArrayLike,
        x0_hat: ArrayLike,
        dt: float,
        *,
        substeps: int = 10,
        method: Method = "midpoint",
        y_interp: Interpolation = "cubic",
        y0: ArrayLike | None = None,
        transition_damping: bool = True,
        stiff_output: bool = True,
        threads: int | None = 1,
    ) -> None:
        self.threads = check_threads(threads)
        if not isinstance(system, LureSystem):
            raise ValueError(f"system must be a LureSystem, got {type(system).__name__}")
        if system.n_nonlinear != 1:
            raise ValueError(
                "SPRObserver needs a scalar rho (l = 1) for the exact resolvent reduction, "
                f"got l = {system.n_nonlinear}"
            )
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be finite and > 0, got {dt!r}")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)):
            raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        if y_interp not in _DEGREE:
            raise ValueError(f"y_interp must be one of {sorted(_DEGREE)}, got {y_interp!r}")
        self.system = system
        self.L, self.K, F, M = observer_matrices(system.A, L, system.C, system.H, K)
        self.dt = dt
        self.substeps = int(substeps)
        self.method = method
        self.y_interp = y_interp
        self.h = dt / self.substeps
        self._step = ImplicitLureStep(F, system.G, M, system.rho, self.h, method)
        midpoint = self._step.theta == 0.5
        self.transition_damping = bool(transition_damping) and midpoint
        self.stiff_output = bool(stiff_output) and midpoint
        self._half = ImplicitLureStep(F, system.G, M, system.rho, 0.5 * self.h, "euler")
        self._degree = _DEGREE[y_interp]
        offset = 0.5 if midpoint else 1.0
        self._tau = (np.arange(self.substeps) + offset) / self.substeps
        self._tau_end = (np.arange(self.substeps) + 1.0) / self.substeps
        self._weights: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        self._B_T = np.ascontiguousarray(system.B.T)
        self._L_T = np.ascontiguousarray(self.L.T)
        self._K_row = self.K[0].copy()
        # the compiled kernel (observers.implicit_kernel): Stribeck-form rho, scalar y
        form = stribeck_form(system.rho) if system.n_outputs == 1 else None
        self._coef: NDArray[np.float64] | None = None
        self._kernel = None
        if form is not None:
            self._kernel = kernels()
        if self._kernel is not None:
            assert form is not None
            maps = (
                self._step.affine_maps(system.B, self.L, self.K),
                self._half.affine_maps(system.B, self.L, self.K),
            )
            self._coef = kernel_coefficients(
                form=form,
                steps=maps,
                substeps=self.substeps,
                damping=self.transition_damping,
                stiff=self.stiff_output,
                degree=self._degree,
                weights=[self._interp_weights(q) for q in range(self._degree + 1)],
            )
        self._x0 = self._state(x0_hat)
        self.reset(self._x0, y0)

    # -- shapes -----------------------------------------------------------------------
    def _state(self, x0_hat: ArrayLike) -> NDArray[np.float64]:
        x = np.array(x0_hat, dtype=np.float64)
        if x.ndim < 1 or x.shape[-1] != self.system.n:
            raise ValueError(
                f"x0_hat must have shape (..., {self.system.n}), got {np.shape(x0_hat)}"
            )
        if not np.all(np.isfinite(x)):
            raise ValueError("x0_hat must be finite")
        return x

    def _signal(
        self, value: ArrayLike, name: str, width: int, batch: tuple[int, ...] | None = None
    ) -> NDArray[np.float64]:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be numeric, got {value!r}") from None
        if batch is None:
            batch = self._batch
        if arr.shape == (*batch, width):
            pass
        elif width == 1 and arr.shape == batch:
            arr = arr[..., None]
        else:
            raise ValueError(
                f"{name} must have shape {(*batch, width)}"
                + (f" or {batch}" if width == 1 else "")
                + f", got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite")
        return arr

    def _scalar(self, value: Any, name: str) -> float:
        """A finite scalar sample of an unbatched observer (``1`` wide), fast for the
        common float / ``(1,)`` array / one-element list."""
        t = type(value)
        if t is float:
            v = value
        elif t is np.ndarray and value.shape == (1,) and type(v := value.item()) is float:
            pass
        elif t is list and len(value) == 1 and type(value[0]) is float:
            v = value[0]
        else:
            return float(self._signal(value, name, 1).reshape(-1)[0])
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite")
        return v

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Batch shape of the estimate (``()`` for a single observer)."""
        return self._batch

    @property
    def uses_kernel(self) -> bool:
        """Whether the compiled kernel (:mod:`observers.implicit_kernel`) steps this observer
        (numba available, ``rho`` of the Stribeck form, scalar output); else numpy."""
        return self._coef is not None

    @property
    def x_hat(self) -> NDArray[np.float64]:
        """Current estimate (a copy), shape ``batch_shape + (n,)``."""
        if self._coef is not None:
            n = self.system.n
            if not self._batch:
                return self._S[n : 2 * n, 0].copy()
            x = np.concatenate([b[n : 2 * n].T for b in self._blocks])
            return x.reshape(*self._batch, n)
        return self._out.copy()

    @property
    def t(self) -> float:
        """Time since the last :meth:`reset` (:meth:`restart` does not change it)."""
        return self._k * self.dt

    @property
    def friction_argument(self) -> NDArray[np.float64]:
        """``(H - KC) x^ + K y`` at the last substep's evaluation point (0.0 in stick)."""
        if self._coef is not None:
            z = np.concatenate([b[2 * self.system.n] for b in self._blocks])
            return z.reshape(self._batch)
        return self._z.copy()

    # -- operation --------------------------------------------------------------------
    def reset(self, x0_hat: ArrayLike | None = None, y0: ArrayLike | None = None) -> NDArray:
        """Restart the observer at ``x0_hat`` (default: the constructor's) and time 0.

        Parameters
        ----------
        x0_hat : array_like, optional
            New initial estimate; may change the batch shape.
        y0 : array_like, optional
            Output sample at the new initial time.

        Returns
        -------
        ndarray
            The estimate (a copy).

        Raises
        ------
        ValueError
            On bad shapes or non-finite values (the observer is left unchanged).
        """
        x = self._x0.copy() if x0_hat is None else self._state(x0_hat)
        batch = tuple(x.shape[:-1])
        p = self.system.n_outputs
        y_first = None if y0 is None else self._signal(y0, "y0", p, batch)
        self._batch = batch
        self._k = 0
        if self._coef is not None:
            n, m = self.system.n, self.system.n_inputs
            N = math.prod(batch)
            rows = state_rows(n)
            X = x.reshape(N, n).T
            Y0 = None if y_first is None else y_first.reshape(N)
            # column blocks [lo, hi) (observers.threads), each in its own buffer
            self._bounds = block_bounds(self.threads if batch else 1, N)
            self._bufs: list[NDArray[np.float64]] = []
            for lo, hi in zip(self._bounds[:-1], self._bounds[1:], strict=True):
                buf = np.zeros((buffer_rows(n, m, self.substeps), hi - lo))
                S = buf[:rows]
                S[:n] = X[:, lo:hi]
                S[n : 2 * n] = S[:n]
                if Y0 is not None:
                    S[2 * n + 2] = 1.0
                    S[2 * n + 3] = Y0[lo:hi]
                self._bufs.append(buf)
            self._blocks = [b[:rows] for b in self._bufs]  # the state rows of each block
            self._uys = [b[rows : rows + m + 1] for b in self._bufs]
            buf = self._bufs[0]
            self._buf, self._S, self._uy = buf, self._blocks[0], self._uys[0]
            self._uy_flat = buf[rows : rows + m + 1, 0]  # (m + 1,) view for one observer
            self._out_view = buf[n : 2 * n, 0]
            return self.x_hat
        self._x = x
        self._hist: deque[NDArray[np.float64]] = deque(maxlen=self._degree)
        if y_first is not None:
            self._hist.append(y_first.copy())
        self._z = np.zeros(x.shape[:-1])
        self._z_prev: NDArray[np.float64] | None = None
        self._out = x.copy()
        return self._out.copy()

    def restart(self, index: ArrayLike, x0_hat: ArrayLike, y0: ArrayLike | None = None) -> None:
        """Restart some observers of a batch at time 0, leaving the others unchanged.

        For batches of independent episodes (one observer per sub-environment of a vector
        env, each reset when its episode ends). :attr:`t` is not changed.

        Parameters
        ----------
        index : array_like of int, shape (k,)
            Positions in the flattened (C-order) batch.
        x0_hat : array_like, shape (k, n) or (n,)
            Initial estimates of those observers.
        y0 : array_like, shape (k,) or (k, 1), optional
            Their output samples at the restart.

        Raises
        ------
        ValueError
            On bad indices, shapes or values (nothing changed).
        NotImplementedError
            When the observer runs on the numpy path (:attr:`uses_kernel` false), whose
            batch shares one sample history.
        """
        if self._coef is None:
            raise NotImplementedError(
                "SPRObserver.restart needs the compiled kernel (numba, a Stribeck-form rho "
                "and a scalar output); use one observer per episode instead"
            )
        n = self.system.n
        N = self._bounds[-1]
        try:
            idx = np.asarray(index, dtype=np.int64).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"index must be integers, got {index!r}") from None
        if idx.size and (idx.min() < 0 or idx.max() >= N):
            raise ValueError(f"index must lie in [0, {N}), got {idx.tolist()}")
        x = np.asarray(self._state(x0_hat))
        if x.shape == (n,):
            x = np.broadcast_to(x, (idx.size, n))
        if x.shape != (idx.size, n):
            raise ValueError(f"x0_hat must have shape ({idx.size}, {n}) or ({n},), got {x.shape}")
        y = None if y0 is None else self._signal(y0, "y0", 1, (idx.size,)).reshape(-1)
        for lo, hi, S in zip(self._bounds[:-1], self._bounds[1:], self._blocks, strict=True):
            sel = (idx >= lo) & (idx < hi) if len(self._blocks) > 1 else slice(None)
            j = idx[sel] - lo
            S[:, j] = 0.0
            S[:n, j] = x[sel].T
            S[n : 2 * n, j] = x[sel].T
            if y is not None:
                S[2 * n + 2, j] = 1.0
                S[2 * n + 3, j] = y[sel]

    def _interp_weights(self, n_past: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        W = self._weights.get(n_past)
        if W is None:
            nodes = np.arange(-n_past + 1, 2, dtype=np.float64)  # past ..., 0 (=t_k), 1
            W = (lagrange_weights(nodes, self._tau), lagrange_weights(nodes, self._tau_end))
            self._weights[n_past] = W
        return W

    def update(self, u: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Advance the estimate over one period ``[t_k, t_k + dt]``.

        Parameters
        ----------
        u : array_like, shape (..., m)
            Input applied (held constant) over the period.
        y : array_like, shape (..., p)
            Output sample at the end of the period, ``y(t_k + dt)``.

        Returns
        -------
        ndarray
            The estimate ``x^(t_k + dt)`` (a copy).

        Raises
        ------
        ValueError
            On bad shapes or non-finite values; the state is not changed then.
        """
        if self._coef is not None:
            return self._update_kernel(u, y)
        u_ = self._signal(u, "u", self.system.n_inputs)
        y_ = self._signal(y, "y", self.system.n_outputs)
        samples = [*self._hist, y_]
        W, W_end = self._interp_weights(len(samples) - 1)
        Y = np.stack(np.broadcast_arrays(*samples), axis=0)  # (q, ..., p)
        Bu = u_ @ self._B_T
        x = self._x
        z = self._z
        z_prev = self._z_prev
        x_bar = x
        for i in range(self.substeps):
            yi = np.tensordot(W[i], Y, axes=(0, 0))
            v = Bu + yi @ self._L_T
            d = yi @ self._K_row
            x_new, z, _ = self._step(x, v, d)
            if self.transition_damping and z_prev is not None:
                switched = (z == 0.0) != (z_prev == 0.0)
                if np.any(switched):
                    ye = np.tensordot(W_end[i], Y, axes=(0, 0))
                    x_half, _, _ = self._half(x, v, d)
                    x_eul, z_eul, _ = self._half(x_half, Bu + ye @ self._L_T, ye @ self._K_row)
                    x_new = np.where(switched[..., None], x_eul, x_new)
                    z = np.where(switched, z_eul, z)
            x_bar = 0.5 * (x + x_new)
            x, z_prev = x_new, z
        if self.stiff_output:
            out, _, _ = self._half(x_bar, Bu + y_ @ self._L_T, y_ @ self._K_row)
        else:
            out = x
        self._x, self._z, self._z_prev, self._out = x, z, z_prev, out
        self._hist.append(y_.copy())
        self._k += 1
        return out.copy()

    def _update_kernel(self, u: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """:meth:`update` by the compiled kernel (all observers in one call per block)."""
        m = self.system.n_inputs
        kernel, coef = self._kernel, self._coef
        assert kernel is not None and coef is not None
        if not self._batch:
            flat = self._uy_flat
            if m == 1:
                flat[0] = self._scalar(u, "u")
            else:
                flat[:m] = self._signal(u, "u", m)
            flat[m] = self._scalar(y, "y")
            if kernel(coef, self._buf, 0) >= 0:
                raise ValueError(
                    "the estimate became non-finite (inputs too large?); the state is not changed"
                )
            self._k += 1
            return self._out_view.copy()
        U, Y = self._batch_inputs(u, y)
        if len(self._bufs) == 1:
            self._uy[:m] = U
            self._uy[m] = Y
        else:
            for lo, hi, uy in zip(self._bounds[:-1], self._bounds[1:], self._uys, strict=True):
                uy[:m] = U[:, lo:hi]
                uy[m] = Y[lo:hi]
        bad = step_blocks(kernel, coef, self._bufs, self._bounds)  # a failure changes no block
        if bad >= 0:
            raise ValueError(
                f"the estimate of observer {bad} became non-finite (inputs too large?); "
                "the state is not changed"
            )
        self._k += 1
        return self.x_hat

    def _batch_inputs(
        self, u: ArrayLike, y: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Checked inputs of a batch as kernel rows: ``u`` ``(m, N)`` and ``y`` ``(N,)``.
        Float64 arrays of the batch shape (what a vector env passes) take a fast path;
        everything else goes through the full checks."""
        m = self.system.n_inputs
        batch = self._batch
        N = self._bounds[-1]
        if (
            type(u) is np.ndarray
            and type(y) is np.ndarray
            and u.dtype == np.float64
            and y.dtype == np.float64
            and (u.shape == (*batch, m) or (m == 1 and u.shape == batch))
            and (y.shape == (*batch, 1) or y.shape == batch)
        ):
            U = u.reshape(N, m).T
            Y = y.reshape(N)
            # a sum is finite when every term is (the full test runs only otherwise)
            if math.isfinite(float(np.add.reduce(U, axis=None))) and math.isfinite(
                float(np.add.reduce(Y))
            ):
                return U, Y
        U = self._signal(u, "u", m).reshape(N, m).T
        Y = self._signal(y, "y", 1).reshape(N)
        return U, Y
