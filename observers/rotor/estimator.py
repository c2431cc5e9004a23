"""One interface for every state estimator of the rotor: the :class:`Estimator` protocol.

An estimator turns the measurement stream of ``RotorFriction-v0`` into an estimate
``x_hat = (x1, x2, x3)`` of the state (twist, upper and lower disc speed). It is used in
two calls, in the style of :class:`observers.SPRObserver`::

    x_hat = est.reset(x0_hat, first_measurement)     # at t_0
    x_hat = est.update(u, measurement)               # every period: u held over
                                                     # [t_k, t_k + dt], measurement at t_{k+1}

Every array may carry a batch shape ``(...)`` (one estimator per environment, advanced
together): ``x0_hat`` is ``(..., 3)``, ``u`` is ``(..., 1)`` or ``(...)`` and the
measurement is ``(..., width)`` (see :data:`MEASUREMENTS`); the estimate is ``(..., 3)``.
The batch shape is fixed by :meth:`Estimator.reset`.

What an estimator consumes is named by its ``measurement`` attribute:

``"y"``
    the measured twist ``y = x1`` (``(..., 1)``, or ``(...)``), the paper's only output;
``"encoders"``
    ``(y, theta_u, theta_l)`` (``(..., 3)``), the env's ``observe_encoders=True``
    observation: the two (quantized) incremental-encoder angles beside ``y``;
``"state"``
    the true state ``info["state"]`` (``(..., 3)``): only the oracle upper bound.

The estimators behind the protocol live beside this module: the paper's observer
(:mod:`observers.rotor.spr_estimator`) and the comparison observers
(:mod:`observers.rotor.luenberger`, :mod:`observers.rotor.numdiff`,
:mod:`observers.rotor.kalman`, :mod:`observers.rotor.oracle`). This module also holds the
argument checks they share.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotor_gym.params import RotorParams
from rotor_gym.validation import real_number

__all__ = [
    "MEASUREMENTS",
    "Estimator",
    "check_batch_signal",
    "check_dt",
    "check_params",
    "check_state",
    "check_x0_hat",
    "measurement_width",
]

#: Measurement kinds and their widths (last axis).
MEASUREMENTS: dict[str, int] = {"y": 1, "encoders": 3, "state": 3}

_N = 3  # state dimension of the rotor


@runtime_checkable
class Estimator(Protocol):
    """A batch-friendly state estimator of the rotor (see the module docstring).

    Attributes
    ----------
    name : str
        Short identifier (``"spr"``, ``"luenberger"``, ...).
    measurement : str
        What :meth:`reset` and :meth:`update` consume: a key of :data:`MEASUREMENTS`.
    dt : float
        Sampling period [s] of the measurements and of the zero-order-held input.
    """

    name: str
    measurement: str
    dt: float

    def reset(self, x0_hat: ArrayLike, first_measurement: ArrayLike) -> NDArray[np.float64]:
        """Restart at ``t_0`` from the initial estimate and the measurement at ``t_0``.

        Parameters
        ----------
        x0_hat : array_like, shape (..., 3)
            Initial estimate (some estimators overwrite the measured components).
        first_measurement : array_like, shape (..., width)
            Measurement at ``t_0``.

        Returns
        -------
        ndarray, shape (..., 3)
            The estimate at ``t_0``.
        """
        ...

    def update(self, u: ArrayLike, measurement: ArrayLike) -> NDArray[np.float64]:
        """Advance over one period ``[t_k, t_k + dt]``.

        Parameters
        ----------
        u : array_like, shape (..., 1) or (...)
            Voltage applied (held constant) over the period [V].
        measurement : array_like, shape (..., width)
            Measurement at ``t_k + dt``.

        Returns
        -------
        ndarray, shape (..., 3)
            The estimate at ``t_k + dt``.
        """
        ...


def measurement_width(kind: str) -> int:
    """Width of the last axis of a measurement of ``kind``.

    Raises
    ------
    ValueError
        For an unknown kind.
    """
    try:
        return MEASUREMENTS[kind]
    except KeyError:
        raise ValueError(
            f"unknown measurement kind {kind!r}; choose one of {sorted(MEASUREMENTS)}"
        ) from None


def check_dt(dt: float) -> float:
    """``dt`` as a finite positive float.

    Raises
    ------
    ValueError
        If it is not.
    """
    return real_number("dt", dt, positive=True)


def check_params(params: Any) -> RotorParams:
    """``params`` if it is a :class:`RotorParams`.

    Raises
    ------
    ValueError
        Otherwise.
    """
    if not isinstance(params, RotorParams):
        raise ValueError(f"params must be a RotorParams, got {type(params).__name__}")
    return params


def check_x0_hat(value: ArrayLike, name: str = "x0_hat") -> NDArray[np.float64]:
    """One initial estimate ``[x1, x2, x3]``: a finite float array of shape ``(3,)``.

    Raises
    ------
    ValueError
        On a non-numeric value, a wrong shape or non-finite entries (naming ``name``).
    """
    try:
        x = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite [x1, x2, x3], got {value!r}") from None
    if x.shape != (3,) or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be a finite [x1, x2, x3], got {value!r}")
    return x


def check_state(x: ArrayLike, name: str = "x0_hat") -> NDArray[np.float64]:
    """A finite float array of shape ``(..., 3)`` (a copy).

    Raises
    ------
    ValueError
        On a non-numeric value, a wrong last axis or non-finite entries.
    """
    try:
        arr = np.array(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {x!r}") from None
    if arr.ndim < 1 or arr.shape[-1] != _N:
        raise ValueError(f"{name} must have shape (..., {_N}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def check_batch_signal(
    value: ArrayLike, name: str, batch: tuple[int, ...], width: int
) -> NDArray[np.float64]:
    """``value`` as a finite float array of shape ``batch + (width,)``.

    A width-1 signal may drop its last axis (shape ``batch``); a scalar is accepted for
    an unbatched estimator (``batch == ()``).

    Raises
    ------
    ValueError
        On a non-numeric value, a wrong shape or non-finite entries.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {value!r}") from None
    if arr.shape == (*batch, width):
        pass
    elif width == 1 and arr.shape == batch:
        arr = arr[..., None]
    else:
        alt = f" or {batch}" if width == 1 else ""
        raise ValueError(f"{name} must have shape {(*batch, width)}{alt}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr
