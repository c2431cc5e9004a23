"""Argument checks shared by the packages: one coercion policy, clear ``ValueError``s.

The policy, for every number a user passes (constructor arguments, actions, reset options,
parameters): a **real number** is a Python ``int`` or ``float``, a numpy integer or
floating scalar, or a 0-d numpy array of such a dtype. Rejected with a ``ValueError`` that
names the argument: ``bool`` (``True`` is not 1.0 V), ``complex`` (no silent drop of the
imaginary part), strings (``"0.5"`` is not parsed), ``None``, dicts and other objects.
Arrays follow the same rule element-wise (:func:`real_array`). Flags must be real ``bool``
(:func:`flag`): ``"no"`` is not ``True``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["flag", "real_array", "real_number"]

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
    """``value`` as a finite float (``positive``: > 0, ``nonneg``: >= 0), else ``ValueError``.

    See the module docstring for what counts as a real number."""
    v = _as_real(name, value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonneg and v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def _check_elements(name: str, value: Any) -> None:
    """Reject nested lists/tuples holding anything but real numbers (bools, strings...)."""
    if isinstance(value, (list, tuple)):
        for v in value:
            _check_elements(name, v)
    elif isinstance(value, np.ndarray):
        if value.dtype.kind not in _REAL_KINDS:
            raise ValueError(f"{name} must hold real numbers, got dtype {value.dtype}")
    else:
        _as_real(name, value)


def real_array(
    name: str, value: Any, shape: tuple[int, ...] | None = None, *, finite: bool = True
) -> NDArray[np.float64]:
    """``value`` as a float64 array (a new array, never a view of the caller's data).

    Accepts numpy arrays of an integer or floating dtype and (nested) lists/tuples of real
    numbers; rejects bool, complex, string and object data, dicts and scalars of those
    kinds. ``shape``: the required shape; ``finite``: also reject NaN and inf.

    Raises
    ------
    ValueError
        Naming ``name``, on any violation.
    """
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in _REAL_KINDS:
            raise ValueError(f"{name} must hold real numbers, got dtype {value.dtype}")
        arr = np.array(value, dtype=np.float64)
    elif isinstance(value, (list, tuple)):
        _check_elements(name, value)
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a rectangular array of numbers") from None
    else:
        arr = np.array(_as_real(name, value), dtype=np.float64)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def flag(name: str, value: Any) -> bool:
    """``value`` if it is a ``bool`` (or numpy bool), else ``ValueError`` naming ``name``."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ValueError(f"{name} must be a bool (True or False), got {value!r}")
