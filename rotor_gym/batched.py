"""The exact event-driven stepper for N rotors (12)-(13): :class:`BatchedRotorStepper`.

The state of the batch is a C-contiguous ``float64`` array ``X`` of shape ``(4, N)``: rows
``x1``, ``x2``, ``x3`` and, after :meth:`BatchedRotorStepper.advance`, the increment of the
lower-disc angle ``theta_l`` over the control period (its derivative is ``x3``; 0 while
stuck). Every rotor runs the algorithm of :mod:`rotor_gym.stepper`, so rotor ``i`` gives
the numbers of the scalar :class:`~rotor_gym.simulation.RotorStepper` started from column
``i``. Compiled, one call advances the batch (a vectorised fast pass for the common
slip/stick cases, the full algorithm for the rest); in plain Python
(:mod:`rotor_gym.plant_kernel`) the rotors are stepped one after the other.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotor_gym.params import DEFAULT_PARAMS, RotorParams
from rotor_gym.plant_kernel import BoundStepper
from rotor_gym.stepper import DEFAULT_MAX_STEP, check_substeps
from rotor_gym.validation import real_array, real_number

__all__ = ["BatchedRotorStepper", "batched_transition"]

F64 = NDArray[np.float64]


class BatchedRotorStepper(BoundStepper):
    """Exact event-driven stepper for N rotors sharing one parameter set.

    Parameters
    ----------
    params : RotorParams, optional
        Rotor parameters (Table I by default), shared by all rotors.
    max_step : float, optional
        Largest sub-step [s] of a control period (default 0.01 s).
    jit : bool or None, optional
        Executor (:func:`rotor_gym.plant_kernel.kernel`): ``None`` the compiled one where
        available, ``True`` the compiled one, ``False`` plain Python.

    Attributes
    ----------
    fast_pass : bool
        ``True`` (default): the compiled vectorised fast pass takes the common cases.
        ``False`` runs every rotor through the full algorithm (the same numbers bit for
        bit, slower; for tests and diagnosis).

    Raises
    ------
    ValueError
        If ``params`` is not a :class:`RotorParams` or ``max_step`` is not finite and > 0.
    RuntimeError
        For ``jit=True`` without the compiled executor.

    Notes
    -----
    The instance keeps a work buffer (grown to the largest batch seen); it is not thread
    safe. One instance per vector environment.
    """

    #: ``True``: the compiled fast pass takes the common cases (see the class notes)
    fast_pass = True
    _flag = np.zeros(0)  # work buffer, replaced by a large enough one on first use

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

        Raises
        ------
        RuntimeError
            For a rotor with more than 64 stick/slip switches in one sub-step (a Zeno
            guard) or a non-finite state; ``X`` is then unchanged.

        Notes
        -----
        No validation (hot path); :func:`batched_transition` is the checked entry point.
        """
        k = self.kernel
        if k.compiled:
            n = X.shape[1]
            if self._flag.size < n:
                self._flag = np.zeros(n)
            before = X.copy()  # all or nothing: a failed rotor restores the batch
            bad = k.advance(self._c, X, u, float(dt), self.fast_pass, self._flag)
            if bad >= 0:
                X[:] = before
                raise self.failure(X[:3, bad], f"rotor {bad}: ")
            return
        c, step, dtf = self._c, k.step, float(dt)
        rows = X[:3].tolist()
        out = [step(c, a, b, s, v, dtf) for a, b, s, v in zip(*rows, u.tolist(), strict=True)]
        for i, r in enumerate(out):
            if not r[4]:
                raise self.failure(X[:3, i], f"rotor {i}: ")
        if out:
            X[:] = np.array(out, dtype=np.float64).T[:4]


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
    check_substeps(dtf, st.h_max)
    X = np.zeros((4, n))
    X[:3] = x.T
    st.advance(X, np.ascontiguousarray(uu), dtf)
    return np.ascontiguousarray(X[:3].T), X[3].copy()
