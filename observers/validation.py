"""Argument checks of the generic observer library: clear ``ValueError``s naming the argument.

The library (:mod:`observers.lure` ... :mod:`observers.discrete`) depends on no plant, so
it keeps its own check instead of importing the rotor package's.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["real_number"]


def real_number(name: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    """``value`` as a finite float (``positive``: > 0, ``nonneg``: >= 0).

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : Any
        The value to check; ``bool`` is refused (``True`` is not a number here).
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
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonneg and v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v
