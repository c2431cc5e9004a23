"""Simulation of the rotor (12) with the set-valued friction law (13).

:class:`RotorStepper` advances one rotor by control periods with the exact event-driven
stepper of :mod:`rotor_gym.stepper` (closed-form stick, RK4 slip, switches located to
round-off; compiled or plain Python, :mod:`rotor_gym.plant_kernel`). :func:`transition` and
:func:`simulate` are the pure functions over it. With the defaults the state error against
a tolerance-1e-12 event-driven reference stays below 1e-6 (``rotor-gym bench env``). That
reference integrator (scipy ``solve_ivp`` DOP853 with event location, the ``"accurate"``
mode) lives in :mod:`rotor_gym.reference`; :func:`simulate_reference` and
:func:`reference_step` are re-exported here.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotor_gym.params import DEFAULT_PARAMS, RotorParams, check_params
from rotor_gym.plant_kernel import BoundStepper
from rotor_gym.reference import reference_step, simulate_reference
from rotor_gym.stepper import (
    DEFAULT_MAX_STEP,
    STEEP_TOL,
    STIFFNESS_STEP,
    check_substeps,
)
from rotor_gym.validation import real_array, real_number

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


def stiffness(params: RotorParams = DEFAULT_PARAMS) -> float:
    """Bound ``rho`` [1/s] on the Jacobian of (12), :attr:`RotorParams.stiffness`."""
    return params.stiffness


class RotorStepper(BoundStepper):
    """The exact event-driven stepper for one rotor and one ``RotorParams``.

    Parameters
    ----------
    params : RotorParams, optional
        Rotor parameters (Table I by default).
    max_step : float, optional
        Largest sub-step [s] of a control period (default 0.01 s; shortened for stiff
        parameters, see :attr:`h_max`).
    jit : bool or None, optional
        Executor of the stepper (:func:`rotor_gym.plant_kernel.kernel`): ``None`` the
        compiled one where available, ``False`` plain Python.

    Raises
    ------
    ValueError
        If ``params`` is not a :class:`RotorParams` or ``max_step`` is not finite and > 0.

    Use :func:`get_stepper` to share one instance per parameter set.
    """

    def step(
        self, x1: float, x2: float, x3: float, u: float, dt: float
    ) -> tuple[float, float, float, float]:
        """Advance the exact solution by ``dt`` with the input ``u`` [V] held constant.

        Returns ``(x1, x2, x3, dtheta_l)``: the new state and the change of the lower-disc
        angle over the period (0 while stuck). No validation (hot path).

        Raises
        ------
        RuntimeError
            More than 64 stick/slip switches in one sub-step (a Zeno guard), or a
            non-finite state.
        """
        # Python floats: the plain-Python executor then gives the compiled one's numbers
        x1, x2, x3, dth, ok = self._kernel_step(
            self._c, float(x1), float(x2), float(x3), float(u), float(dt)
        )
        if not ok:
            raise self.failure((x1, x2, x3))
        return x1, x2, x3, dth

    def step_torques(
        self, x1: float, x2: float, x3: float, u: float, tu: float, tl: float, dt: float
    ) -> tuple[float, float, float, float]:
        """:meth:`step` with the torques ``tu`` on the upper and ``tl`` on the lower disc
        [N m] added to (12), held over ``dt`` like ``u``
        (:func:`rotor_gym.stepper.step_torques`; zero torques: :meth:`step` bit for bit).

        Raises
        ------
        RuntimeError
            As :meth:`step`.
        """
        x1, x2, x3, dth, ok = self._kernel_step_torques(
            self._c, float(x1), float(x2), float(x3), float(u), float(tu), float(tl), float(dt)
        )
        if not ok:
            raise self.failure((x1, x2, x3))
        return x1, x2, x3, dth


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
    torques: ArrayLike = (0.0, 0.0),
) -> NDArray[np.float64]:
    """Pure transition function: the exact state after ``dt`` with input ``u`` [V] and
    the torques ``torques = (tu, tl)`` [N m] on the upper and lower disc held.

    Raises ``ValueError`` (naming the argument) for a state that is not a finite
    ``(3,)`` array of real numbers, a non-real or non-finite ``u`` or torque, or
    ``dt <= 0``."""
    x = real_array("state", state, (3,))
    uf = real_number("u", u)
    tu, tl = (float(v) for v in real_array("torques", torques, (2,)))
    dtf = real_number("dt", dt, positive=True)
    st = get_stepper(check_params(params), real_number("max_step", max_step, positive=True))
    check_substeps(dtf, st.h_max)
    return np.array(st.step_torques(float(x[0]), float(x[1]), float(x[2]), uf, tu, tl, dtf)[:3])


def simulate(
    x0: ArrayLike,
    u: ArrayLike,
    dt: float,
    params: RotorParams = DEFAULT_PARAMS,
    method: Method = "event",
    max_step: float = DEFAULT_MAX_STEP,
    torques: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Simulate from ``x0`` with inputs ``u[k]`` [V] held over ``[k dt, (k+1) dt)``.

    Returns the states at the control instants, shape ``(len(u) + 1, 3)``.
    ``method="event"`` is the fast exact event-driven stepper, ``"accurate"`` the
    :func:`simulate_reference` integrator. ``torques`` (optional, shape ``(len(u), 2)``):
    the torques ``(tu, tl)`` [N m] on the upper and lower disc, held over each period
    like ``u`` (:func:`rotor_gym.stepper.step_torques`).
    """
    dt = real_number("dt", dt, positive=True)
    x = real_array("x0", x0, (3,))
    uu = real_array("u", u).reshape(-1)
    params = check_params(params)
    d = None
    if torques is not None:
        d = real_array("torques", torques)
        if d.shape != (uu.size, 2):
            raise ValueError(f"torques must have shape ({uu.size}, 2), got {d.shape}")
    if method == "accurate":
        return simulate_reference(x, uu, dt, params, torques=d)
    if method != "event":
        raise ValueError(f"unknown method {method!r}; use 'event' or 'accurate'")
    st = get_stepper(params, real_number("max_step", max_step, positive=True))
    check_substeps(dt, st.h_max)
    out = np.empty((uu.size + 1, 3))
    out[0] = x
    a, b, c = float(x[0]), float(x[1]), float(x[2])
    if d is None:
        for i, ui in enumerate(uu.tolist()):
            a, b, c, _ = st.step(a, b, c, ui, dt)
            out[i + 1] = (a, b, c)
        return out
    for i, (ui, (tu, tl)) in enumerate(zip(uu.tolist(), d.tolist(), strict=True)):
        a, b, c, _ = st.step_torques(a, b, c, ui, tu, tl, dt)
        out[i + 1] = (a, b, c)
    return out
