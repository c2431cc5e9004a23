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

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotor_gym.params import DEFAULT_PARAMS, RotorParams
from rotor_gym.plant_kernel import BoundStepper
from rotor_gym.stepper import (
    _HMAX,
    DEFAULT_MAX_STEP,
    N_COEF,
    check_substeps,
    stepper_coefficients,
)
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
    _work = np.zeros((3, 0))  # work space of the kernel, grown to the largest batch seen
    _periods: tuple[float, F64] | None = None  # (dt, period_columns) of this stepper's vector

    def advance(
        self,
        X: F64,
        u: F64,
        dt: float,
        coefficients: F64 | None = None,
        torques: F64 | None = None,
        periods: F64 | None = None,
    ) -> None:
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
        coefficients : ndarray, shape (N_COEF, N), float64, read-only, optional
            One coefficient column per rotor (:meth:`coefficient_columns`): rotors with
            parameters of their own. ``None``: this stepper's parameters for all.
        torques : ndarray, shape (2, N), float64, optional
            Torques [N m] on the upper (row 0) and lower (row 1) disc of each rotor, held
            over the period (:func:`rotor_gym.stepper.step_torques`). ``None``: none.
        periods : ndarray, shape (3, N), optional
            :meth:`period_columns` of ``coefficients`` for this ``dt`` (computed here
            when not given: pass it to step the same rotors many times).

        Raises
        ------
        RuntimeError
            For a rotor with more than 64 stick/slip switches in one sub-step (a Zeno
            guard) or a non-finite state; ``X`` is then unchanged.

        Notes
        -----
        No validation (hot path); :func:`batched_transition` is the checked entry point.
        Every case runs :func:`rotor_gym.stepper.advance` (compiled) or
        :func:`rotor_gym.stepper.step_torques` per rotor (plain Python): the same numbers
        as the one-rotor stepper.
        """
        k = self.kernel
        dtf = float(dt)
        if k.compiled:
            n = X.shape[1]
            before = X.copy()  # all or nothing: a failed rotor restores the batch
            if coefficients is None:
                C, P = self._c, self._shared_periods(dtf)
            else:
                C = coefficients
                P = self.period_columns(C, dtf) if periods is None else periods
            if self._work.shape[1] < n:
                self._work = np.zeros((3, n))
            bad = k.advance(C, P, X, u, torques, dtf, self.fast_pass, self._work)
            if bad >= 0:
                X[:] = before
                raise self.failure(X[:3, bad], f"rotor {bad}: ")
            return
        n = X.shape[1]
        cs = [self._c] * n if coefficients is None else coefficients.T.tolist()
        d = [[0.0] * n, [0.0] * n] if torques is None else torques.tolist()
        st = k.step_torques  # zero torques: step itself, bit for bit
        out = [
            st(c, a, b, s, v, tu, tl, dtf)
            for c, a, b, s, v, tu, tl in zip(cs, *X[:3].tolist(), u.tolist(), *d, strict=True)
        ]
        for i, r in enumerate(out):
            if not r[4]:
                raise self.failure(X[:3, i], f"rotor {i}: ")
        if out:
            X[:] = np.array(out, dtype=np.float64).T[:4]

    def coefficient_columns(self, params: Sequence[RotorParams]) -> F64:
        """The read-only ``(N_COEF, len(params))`` coefficient vectors of parameter sets
        (one column each) at this stepper's ``max_step``, for :meth:`advance`
        (``coefficients=``).

        Raises
        ------
        ValueError
            If an entry is not a :class:`RotorParams`.
        """
        rows = [stepper_coefficients(p, self.max_step) for p in params]
        C = np.ascontiguousarray(np.array(rows, dtype=np.float64).reshape(len(rows), N_COEF).T)
        C.setflags(write=False)
        return C

    def period_columns(self, coefficients: F64, dt: float) -> F64:
        """The ``(3, N)`` per-rotor quantities of the period ``dt`` that
        :meth:`advance` needs with ``coefficients`` (``periods=``;
        :func:`rotor_gym.stepper.period_columns`)."""
        P = np.zeros((3, coefficients.shape[1]))
        self.kernel.period_columns(coefficients, float(dt), P)
        return P

    def _shared_periods(self, dt: float) -> F64:
        """:meth:`period_columns` of this stepper's own vector for ``dt`` (cached)."""
        if self._periods is None or self._periods[0] != dt:
            P = np.zeros(3)
            self.kernel.period_columns(self._c, dt, P)
            self._periods = (dt, P)
        return self._periods[1]


def batched_transition(
    states: ArrayLike,
    u: ArrayLike,
    dt: float,
    params: RotorParams | Sequence[RotorParams] = DEFAULT_PARAMS,
    max_step: float = DEFAULT_MAX_STEP,
    stepper: BatchedRotorStepper | None = None,
    torques: ArrayLike | None = None,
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
    params : RotorParams or sequence of N RotorParams
        Parameters of all rotors, or one set per rotor.
    max_step : float
        As for :class:`BatchedRotorStepper` (ignored when ``stepper`` is given).
    stepper : BatchedRotorStepper, optional
        Reuse an existing stepper (and its work buffers); ``params`` must then be one set.
    torques : array_like, shape (N, 2) or (2,), optional
        Torques [N m] on the upper and lower disc of each rotor (``(2,)``: all rotors),
        held over ``dt`` (:func:`rotor_gym.stepper.step_torques`).

    Returns
    -------
    new_states : ndarray, shape (N, 3)
        States after ``dt``.
    dtheta_l : ndarray, shape (N,)
        Change of the lower-disc angle over the period [rad].

    Raises
    ------
    ValueError
        On a wrong shape, non-finite values, or a bad parameter set.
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
    D = None
    if torques is not None:
        d = real_array("torques", torques)
        if d.shape == (2,):
            d = np.broadcast_to(d, (n, 2))
        if d.shape != (n, 2):
            raise ValueError(f"torques must be finite with shape ({n}, 2) or (2,), got {d.shape}")
        D = np.ascontiguousarray(d.T, dtype=np.float64)
    C = None
    if isinstance(params, RotorParams):
        st = stepper if stepper is not None else BatchedRotorStepper(params, max_step)
        check_substeps(dtf, st.h_max)
    else:
        if stepper is not None:
            raise ValueError("give one RotorParams with stepper=, not a sequence")
        if isinstance(params, (str, bytes)) or not isinstance(params, Sequence):
            raise ValueError(
                f"params must be a RotorParams or a sequence of {n}, got {type(params).__name__}"
            )
        if len(params) != n:
            raise ValueError(
                f"params must hold one RotorParams per rotor ({n}), got {len(params)}"
            )
        st = BatchedRotorStepper(DEFAULT_PARAMS, max_step)
        C = st.coefficient_columns(params)
        for h in C[_HMAX]:
            check_substeps(dtf, float(h))
    X = np.zeros((4, n))
    X[:3] = x.T
    st.advance(X, np.ascontiguousarray(uu), dtf, C, D)
    return np.ascontiguousarray(X[:3].T), X[3].copy()
