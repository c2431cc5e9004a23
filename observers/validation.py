"""Argument checks of the generic observer library: clear ``ValueError``s naming the argument.

The library (:mod:`observers.lure` ... :mod:`observers.discrete`) depends on no plant, so
it keeps its own copy of the project's coercion policy (that of
:mod:`rotor_gym.validation`; a test keeps the two equal): a **real number** is a Python
``int`` or ``float``, a numpy integer or floating scalar, or a 0-d numpy array of such a
dtype. ``bool`` (``True`` is not 1.0), ``complex``, strings (``"0.5"`` is not parsed),
``None`` and other objects are rejected. A **matrix** (:func:`as_matrix`) is a finite
real 2-D array of the required shape.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["as_matrix", "real_number"]

_REAL_KINDS = ("i", "u", "f")


def _as_real(name: str, value: Any) -> float:
    """``value`` as a float if it is a real number under the policy, else ``ValueError``."""
    t = type(value)
    if t is float or t is int:
        return float(value)
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a real number, not a bool, got {value!r}")
    if isinstance(value, (np.integer, np.floating)):
        return float(value)
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in _REAL_KINDS:
        return float(value)
    if isinstance(value, (int, float)):  # subclasses (not bool, handled above)
        return float(value)
    raise ValueError(f"{name} must be a real number, got {value!r}")


def real_number(name: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    """``value`` as a finite float (``positive``: > 0, ``nonneg``: >= 0).

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : Any
        The value to check (see the module docstring for what counts as a real number).
    positive, nonneg : bool
        Require ``> 0`` or ``>= 0``.

    Returns
    -------
    float
        The checked value.

    Raises
    ------
    ValueError
        Naming ``name``, if the value is not a finite real number in range.
    """
    v = _as_real(name, value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonneg and v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def as_matrix(
    value: ArrayLike, name: str, shape: tuple[int | None, int | None]
) -> NDArray[np.float64]:
    """Convert ``value`` to a finite 2-D float array of the given shape.

    A 1-D input is taken as a column when the row count is fixed (and not 1) and the column
    count is free or 1 (``B``, ``G``, ``L``), otherwise as a row (``C``, ``H``).
    ``None`` in ``shape`` accepts any size along that axis.

    Parameters
    ----------
    value : array_like
        The matrix.
    name : str
        Name used in error messages.
    shape : tuple of (int or None)
        Required ``(rows, cols)``.

    Returns
    -------
    ndarray
        A read-only ``float64`` copy of shape ``shape``.

    Raises
    ------
    ValueError
        If ``value`` is not numeric, not finite, or has the wrong shape.
    """
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real matrix, got {value!r}") from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        column = shape[0] not in (None, 1) and shape[1] in (None, 1)
        arr = arr.reshape(-1, 1) if column else arr.reshape(1, -1)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be 2-D, got shape {arr.shape}")
    for axis, want in enumerate(shape):
        if want is not None and arr.shape[axis] != want:
            raise ValueError(
                f"{name} must have shape {tuple('*' if s is None else s for s in shape)}, "
                f"got {arr.shape}"
            )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    arr.setflags(write=False)
    return arr
