"""The output-error residual of a record by multiple shooting, and its Jacobian.

The record is cut into segments: at every change of the input and at most ``segment``
seconds long. Each segment is simulated with the exact event-driven stepper (the env's,
:class:`~rotor_gym.batched.BatchedRotorStepper`: all segments side by side as one batch)
from its own initial state ``(x1, x2, x3)``, which the fit estimates along with the
parameters. Short segments keep the stick-slip timing from drifting out of phase (a
limit cycle has a neutral phase, so one long simulation accumulates any timing error),
yet every segment still has to obey the dynamics (12)-(13) from end to end.

The residual of a segment is the simulated minus the measured encoder angles, both
``theta_u = x1 + theta_l`` and ``theta_l``, less their common mean over the segment: one
rotation of the whole rotor is not observable (nothing in (12) depends on it), and the
mean removes the encoders' unknown offset (for quantized encoders, half a count) exactly
(variable projection of that linear nuisance).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rotor_gym.batched import BatchedRotorStepper
from rotor_gym.identify.data import Experiment
from rotor_gym.params import RotorParams
from rotor_gym.stepper import DEFAULT_MAX_STEP, check_substeps

__all__ = ["STATE_STEP", "ShootingProblem", "segment_bounds", "state_guess"]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: Forward-difference steps of the initial states ``(x1, x2, x3)`` [rad, rad/s].
STATE_STEP = (1e-7, 1e-7, 1e-7)
#: Floor of the Levenberg-Marquardt scaling of a state, relative to the largest one.
DAMP_FLOOR = 1e-4
#: Half width of the window of the speed estimates of the initial states [s].
SPEED_WINDOW = 0.05


def segment_bounds(exp: Experiment, segment: float) -> tuple[I64, I64]:
    """First sample and length (in samples) of each shooting segment.

    Segments are between ``segment/2`` and ``segment`` seconds long (at least 2 samples);
    one ends at the last change of ``u`` in that range where there is one (a staircase
    then restarts at every step), else after ``segment``. A remainder shorter than half a
    segment joins the last segment.
    """
    n = exp.n
    steps = max(2, round(segment / exp.dt))
    lo = max(1, steps // 2)
    changes = np.flatnonzero(np.diff(exp.u) != 0.0) + 1
    starts = [0]
    k = 0
    while True:
        a, b = k + lo, k + steps
        if b >= n - lo:
            break
        i, j = np.searchsorted(changes, (a, b + 1))
        k = int(changes[j - 1]) if j > i else b
        starts.append(k)
    start = np.array(starts, dtype=np.int64)
    return start, np.diff(np.append(start, n)).astype(np.int64)


def _slope(y: F64, k: int, half: int) -> float:
    """Derivative at sample ``k`` of a quadratic least-squares fit over ``k +- half``."""
    a, b = max(0, k - half), min(y.size, k + half + 1)
    s = np.arange(a, b) - k
    if np.all(y[a:b] == y[k]):
        return 0.0
    deg = 2 if s.size >= 5 else 1
    return float(np.polynomial.polynomial.polyfit(s, y[a:b] - y[k], deg)[1])


def state_guess(exp: Experiment, starts: I64) -> F64:
    """Estimates of the state ``(x1, x2, x3)`` at the given samples, shape (3, S): the
    measured twist, and the speeds from local quadratic fits of the encoder angles over
    +- :data:`SPEED_WINDOW` (``x3 = 0`` exactly where the lower angle does not change)."""
    half = max(2, round(SPEED_WINDOW / exp.dt))
    tw = exp.twist
    out = np.empty((3, starts.size))
    for j, k in enumerate(starts.tolist()):
        out[0, j] = tw[k]
        out[1, j] = _slope(exp.theta_u, k, half) / exp.dt
        out[2, j] = _slope(exp.theta_l, k, half) / exp.dt
    return out


@dataclass
class ShootingProblem:
    """The multiple-shooting residual of one record (see the module docstring).

    Parameters
    ----------
    exp : Experiment
        The record.
    segment : float
        Longest segment [s].
    max_step : float
        Largest sub-step of the stepper [s].

    Attributes
    ----------
    starts, lengths : ndarray of int, shape (S,)
        First sample and number of samples of each segment.
    n_residuals : int
        Length of the residual, two angles per sample.
    """

    exp: Experiment
    segment: float = 2.0
    max_step: float = DEFAULT_MAX_STEP

    def __post_init__(self) -> None:
        e = self.exp
        self.starts, self.lengths = segment_bounds(e, self.segment)
        s_count = self.starts.size
        self.width = int(self.lengths.max())
        j = np.arange(self.width)[:, None]
        idx = np.minimum(self.starts[None, :] + j, e.n - 1)  # (width, S), past the end: last
        self._u = np.ascontiguousarray(e.u[idx])
        self._mask = j < self.lengths[None, :]
        # measured angles relative to the segment start (the mean is projected out anyway)
        self._mu = e.theta_u[idx] - e.theta_l[self.starts][None, :]
        self._ml = e.theta_l[idx] - e.theta_l[self.starts][None, :]
        rows_seg = np.broadcast_to(np.arange(s_count)[None, :], idx.shape)[self._mask]
        self.row_segment = np.concatenate((rows_seg, rows_seg))  # segment of each row
        self.n_residuals = int(self.row_segment.size)
        self._count = 2.0 * self.lengths  # residual rows per segment

    @property
    def n_segments(self) -> int:
        """Number of segments S."""
        return int(self.starts.size)

    def initial_states(self) -> F64:
        """Data estimates of the segments' initial states, shape (3, S)."""
        return state_guess(self.exp, self.starts)

    def simulate(
        self, params: RotorParams, x0: F64, columns: I64 | None = None
    ) -> tuple[F64, F64]:
        """Simulated ``theta_u`` and ``theta_l`` (relative to 0 at the segment start),
        shape (width, M), of M rotors started at ``x0`` (3, M) on the inputs of the
        segments ``columns`` (M,) (default: every segment once).

        Raises
        ------
        ValueError
            If the parameters need too many sub-steps per period.
        RuntimeError
            If the stepper fails for a rotor.
        """
        cols = np.arange(self.n_segments) if columns is None else columns
        st = BatchedRotorStepper(params, self.max_step)
        check_substeps(self.exp.dt, st.h_max)
        m = cols.size
        X = np.zeros((4, m))
        X[:3] = x0
        u = np.ascontiguousarray(self._u[:, cols])
        tl = np.zeros((self.width, m))
        x1 = np.empty((self.width, m))
        x1[0] = x0[0]
        angle = np.zeros(m)
        for j in range(1, int(self.lengths[cols].max())):
            st.advance(X, u[j - 1], self.exp.dt)
            angle += X[3]
            tl[j] = angle
            x1[j] = X[0]
        return x1 + tl, tl

    def residual_of(self, tu: F64, tl: F64) -> F64:
        """The residual (see the module docstring) of simulated angles of all segments,
        shape (width, S) each."""
        mask = self._mask
        ru = np.where(mask, tu - self._mu, 0.0)
        rl = np.where(mask, tl - self._ml, 0.0)
        mean = (ru.sum(axis=0) + rl.sum(axis=0)) / self._count
        return np.concatenate(((ru - mean)[mask], (rl - mean)[mask]))

    def residual(self, params: RotorParams, x0: F64) -> F64:
        """The residual at ``params`` with the segments' initial states ``x0`` (3, S)."""
        return self.residual_of(*self.simulate(params, x0))

    def state_jacobian(self, params: RotorParams, x0: F64, r0: F64) -> F64:
        """Jacobian of :meth:`residual` with respect to the initial states, by forward
        differences of all segments at once (one batch of 3 S rotors) from the residual
        ``r0`` at ``x0``.

        Returns
        -------
        ndarray, shape (3, n_residuals)
            Row ``i``: the derivative of each residual entry with respect to ``x_i`` of
            the initial state of its own segment (:attr:`row_segment`); the residual
            does not depend on the other segments' states.
        """
        s_count = self.n_segments
        cols = np.tile(np.arange(s_count), 3)
        xx = np.tile(x0, 3)
        for i in range(3):
            xx[i, i * s_count : (i + 1) * s_count] += STATE_STEP[i]
        tu, tl = self.simulate(params, xx, cols)
        out = np.empty((3, self.n_residuals))
        for i in range(3):
            part = slice(i * s_count, (i + 1) * s_count)
            out[i] = (self.residual_of(tu[:, part], tl[:, part]) - r0) / STATE_STEP[i]
        return out

    def segment_sums(self, values: F64) -> F64:
        """Sum of ``values`` (n_residuals,) over the rows of each segment, shape (S,)."""
        sums = np.bincount(self.row_segment, weights=values, minlength=self.n_segments)
        return np.asarray(sums, dtype=np.float64)

    def normal_matrices(self, js: F64) -> F64:
        """``J_s^T J_s`` of each segment from :meth:`state_jacobian`, shape (S, 3, 3)."""
        out = np.empty((self.n_segments, 3, 3))
        for i in range(3):
            for j in range(i, 3):
                out[:, i, j] = out[:, j, i] = self.segment_sums(js[i] * js[j])
        return out

    def project(self, js: F64, columns: F64) -> F64:
        """``columns`` (n_residuals, K) less their least-squares fit by the state
        directions of their own segment: the Jacobian of the residual with the states
        eliminated (variable projection)."""
        n_mat = self.normal_matrices(js)
        reg = 1e-14 * np.trace(n_mat, axis1=1, axis2=2)[:, None, None] + 1e-300
        inv = np.linalg.pinv(n_mat + reg * np.eye(3), hermitian=True)
        out = np.array(columns, dtype=np.float64, copy=True)
        seg = self.row_segment
        for k in range(out.shape[1]):
            g = np.stack([self.segment_sums(js[i] * out[:, k]) for i in range(3)], axis=1)
            coef = np.einsum("sij,sj->si", inv, g)  # (S, 3)
            out[:, k] -= np.einsum("is,is->s", js, coef[seg].T)
        return out

    def fit_states(
        self, params: RotorParams, x0: F64, *, iterations: int = 8, rtol: float = 1e-12
    ) -> tuple[F64, F64, F64]:
        """The segments' initial states that minimise the residual at ``params``.

        Levenberg-Marquardt per segment (the segments do not interact), all segments
        simulated as one batch; a segment's step is taken only where it lowers that
        segment's residual. Stops after ``iterations`` or when the step's predicted
        decrease of the total cost is below ``rtol`` of it (plus a floor at round-off).

        Returns
        -------
        x, residual, js
            The states (3, S), the residual there and its state Jacobian
            (:meth:`state_jacobian`).

        Raises
        ------
        ValueError, RuntimeError
            If the parameters cannot be simulated (see :meth:`simulate`).
        """
        x = np.array(x0, dtype=np.float64, copy=True)
        r = self.residual(params, x)
        cost = self.segment_sums(r * r)
        mu = np.full(self.n_segments, 1e-3)
        floor = 1e-28 * self._count
        js = self.state_jacobian(params, x, r)
        for _ in range(iterations):
            n_mat = self.normal_matrices(js)
            g = np.stack([self.segment_sums(js[i] * r) for i in range(3)], axis=1)
            # Marquardt damping with a floor: a state the segment hardly depends on (x3 of
            # a segment that starts stuck) is not sent far by its tiny column
            diag = np.diagonal(n_mat, axis1=1, axis2=2)
            diag = np.maximum(diag, DAMP_FLOOR * diag.max(axis=1, keepdims=True)) + 1e-300
            damp = mu[:, None] * diag
            a = n_mat + damp[:, :, None] * np.eye(3)
            step = -np.linalg.solve(a, g[:, :, None])[:, :, 0].T  # (3, S)
            # decrease of the segment cost the linear model predicts for the step
            pred = -2.0 * np.einsum("si,is->s", g, step) - np.einsum(
                "is,sij,js->s", step, n_mat, step
            )
            if pred.sum() <= rtol * cost.sum() + floor.sum():
                break
            trial = x + step
            try:
                rt = self.residual(params, trial)
            except (ValueError, RuntimeError):
                mu *= 10.0
                continue
            cost_t = self.segment_sums(rt * rt)
            better = np.isfinite(cost_t) & (cost_t < cost)
            x[:, better] = trial[:, better]
            mu = np.where(better, np.maximum(mu / 5.0, 1e-12), np.minimum(mu * 10.0, 1e12))
            r = np.where(better[self.row_segment], rt, r)
            cost = np.where(better, cost_t, cost)
            if better.any():
                js = self.state_jacobian(params, x, r)
        return x, r, js
