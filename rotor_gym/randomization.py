"""Randomised physics: uniform factors on the nominal :class:`RotorParams`, drawn per reset.

``param_ranges={"Tsl": (0.9, 1.1), "Jl": (0.95, 1.05)}`` (an argument of every env of the
project, :class:`rotor_gym.task.RotorTask`) multiplies each named field of the nominal
parameters by a factor ``f ~ U(low, high)``, drawn at every reset from the env's own
generator (``np_random``; sub-env ``i`` of the vector env from its own, so it draws what
the single env seeded ``seed + i`` draws). :class:`ParamRanges` is the validated form.

The box of factors is checked once, when the env is made: every parameter constraint of
:class:`RotorParams` (signs, magnitudes, the stiffness bound, the static twist at full
voltage) and the sub-step bound of the task are monotone in each field, so they hold for
every draw if they hold at the corners of the box, and all corners are checked
(:func:`check_box`). ``u_max`` is not a field that can be randomised: it is the amplifier
limit that scales the action (``u = u_max a``), not a property of the plant.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from rotor_gym.params import RotorParams
from rotor_gym.validation import real_number

__all__ = ["FIXED_FIELDS", "RANDOMIZABLE", "ParamRanges", "check_box", "check_param_ranges"]

#: Fields that may not be randomised, with the reason.
FIXED_FIELDS: dict[str, str] = {
    "u_max": "the amplifier limit that scales the action (u = u_max a), not a property "
    "of the plant",
}
#: The :class:`RotorParams` fields ``param_ranges`` may name, in field order.
RANDOMIZABLE: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(RotorParams) if f.name not in FIXED_FIELDS
)


@dataclass(frozen=True)
class ParamRanges:
    """Validated ``param_ranges``: per field a factor range ``(low, high)``, ``0 < low <=
    high``, in :class:`RotorParams` field order (frozen and hashable).

    Build it with :meth:`from_mapping` (or :func:`check_param_ranges`).
    """

    fields: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    @classmethod
    def from_mapping(cls, ranges: Mapping[str, Any]) -> ParamRanges:
        """The ranges of a mapping ``{field: (low, high)}``.

        Raises
        ------
        ValueError
            For a mapping that is empty or not a mapping, a key that is no
            :class:`RotorParams` field or one that may not be randomised
            (:data:`FIXED_FIELDS`), a value that is not a pair of finite real numbers, a
            factor ``<= 0`` or ``low > high`` (the message names ``param_ranges[key]``).
        """
        return cls(*_normalise(ranges))

    def __post_init__(self) -> None:
        if not (
            isinstance(self.fields, tuple)
            and isinstance(self.low, tuple)
            and isinstance(self.high, tuple)
            and len(self.fields) == len(self.low) == len(self.high)
        ):
            raise ValueError("ParamRanges needs three tuples of equal length (use from_mapping)")
        rows = dict(zip(self.fields, zip(self.low, self.high, strict=True), strict=True))
        if len(rows) != len(self.fields) or _normalise(rows) != (self.fields, self.low, self.high):
            raise ValueError("ParamRanges: invalid or unordered fields (use from_mapping)")
        # the factor bounds as arrays: one rng.uniform call draws every factor
        object.__setattr__(self, "_arrays", (np.array(self.low), np.array(self.high)))

    def as_dict(self) -> dict[str, list[float]]:
        """``{field: [low, high]}`` (JSON friendly)."""
        return {f: [lo, hi] for f, lo, hi in zip(self.fields, self.low, self.high, strict=True)}

    def apply(self, nominal: RotorParams, factors: Any) -> RotorParams:
        """``nominal`` with each field of the ranges multiplied by its factor (validated).

        Raises
        ------
        ValueError
            If the result is not a valid :class:`RotorParams`.
        """
        fs = [float(v) for v in factors]
        return nominal.replace(
            **{f: getattr(nominal, f) * v for f, v in zip(self.fields, fs, strict=True)}
        )

    def draw(self, nominal: RotorParams, rng: np.random.Generator) -> RotorParams:
        """Parameters of one episode: :meth:`apply` with factors ``U(low, high)``, one
        uniform per field in field order, from ``rng``.

        Raises
        ------
        ValueError
            If the draw gives invalid parameters (impossible for a box that passed
            :func:`check_box`; ``rng`` has then advanced).
        """
        low, high = self._arrays  # type: ignore[attr-defined]
        return self.apply(nominal, rng.uniform(low, high))

    def corners(self) -> Iterator[tuple[float, ...]]:
        """The factor vectors of the corners of the box (fields with ``low == high``
        count once)."""
        ends = [
            (lo,) if lo == hi else (lo, hi) for lo, hi in zip(self.low, self.high, strict=True)
        ]
        return itertools.product(*ends)


def _normalise(ranges: Any) -> tuple[tuple[str, ...], tuple[float, ...], tuple[float, ...]]:
    """The checked ``(fields, low, high)`` of a ``param_ranges`` mapping (field order)."""
    if not isinstance(ranges, Mapping):
        raise ValueError(
            "param_ranges must be a mapping {field: (low, high)} of factor ranges, got "
            f"{type(ranges).__name__}"
        )
    if not ranges:
        raise ValueError("param_ranges must name at least one field (or be None)")
    rows: dict[str, tuple[float, float]] = {}
    for key, value in ranges.items():
        where = f"param_ranges[{key!r}]"
        if key in FIXED_FIELDS:
            raise ValueError(f"{where}: {key} cannot be randomised: {FIXED_FIELDS[key]}")
        if key not in RANDOMIZABLE:
            raise ValueError(
                f"{where}: unknown field; the RotorParams fields that can be randomised "
                f"are {list(RANDOMIZABLE)}"
            )
        if not isinstance(value, (tuple, list, np.ndarray)) or len(value) != 2:
            raise ValueError(f"{where} must be a pair (low, high) of factors, got {value!r}")
        lo = real_number(f"{where} low", value[0])
        hi = real_number(f"{where} high", value[1])
        if lo <= 0.0:
            raise ValueError(
                f"{where}: the factors must be > 0 (they multiply the nominal value), "
                f"got low = {lo!r}"
            )
        if lo > hi:
            raise ValueError(f"{where}: low = {lo!r} must be <= high = {hi!r}")
        rows[key] = (lo, hi)
    names = tuple(f for f in RANDOMIZABLE if f in rows)
    return names, tuple(rows[f][0] for f in names), tuple(rows[f][1] for f in names)


def check_param_ranges(value: Any) -> ParamRanges | None:
    """``param_ranges`` as :class:`ParamRanges` (``None`` stays ``None``).

    Raises
    ------
    ValueError
        See :meth:`ParamRanges.from_mapping`.
    """
    if value is None or isinstance(value, ParamRanges):
        return value
    return ParamRanges.from_mapping(value)


@lru_cache(maxsize=256)
def check_box(nominal: RotorParams, ranges: ParamRanges) -> RotorParams:
    """Check that every corner of the box of ``ranges`` around ``nominal`` is a valid
    :class:`RotorParams`, hence every draw is; return the stiffest corner (largest
    :attr:`RotorParams.stiffness`: the shortest sub-steps of the box, for the task's bound
    on the sub-steps per period).

    Raises
    ------
    ValueError
        Naming the corner (its factors) and the violated constraint.
    """
    stiffest = nominal
    for factors in ranges.corners():
        try:
            p = ranges.apply(nominal, factors)
        except ValueError as exc:
            corner = ", ".join(f"{f} x {v:g}" for f, v in zip(ranges.fields, factors, strict=True))
            raise ValueError(
                f"param_ranges: the corner ({corner}) of the box gives invalid parameters: {exc}"
            ) from None
        if p.stiffness > stiffest.stiffness:
            stiffest = p
    return stiffest
