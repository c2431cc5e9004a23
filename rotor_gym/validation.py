"""Argument checks shared by the environments: clear ``ValueError``s naming the argument."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["real_number"]


def real_number(name: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    """``value`` as a finite float (``positive``: > 0, ``nonneg``: >= 0), else ``ValueError``."""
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
