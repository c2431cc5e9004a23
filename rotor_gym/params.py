"""Physical parameters of the two-disc rotor (Table I of the seed paper).

The model is (12)-(13) of Juloski et al., *Observer Design for an Experimental Rotor
System with Discontinuous Friction*::

    x1' = x2 - x3
    x2' = (km/Ju) u - (k_theta/Ju) x1 - (bup/Ju) x2
    x3' = (k_theta/Jl) x1 - Tfl(x3)/Jl

with states x1 = theta_u - theta_l (string twist), x2 = upper-disc speed, x3 = lower-disc
speed, input u the amplifier voltage, and Tfl the set-valued Stribeck friction (13).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

__all__ = ["DEFAULT_PARAMS", "RotorParams"]

# Field name -> (lower bound, strict).  ``None`` means any finite value is allowed.
_CONSTRAINTS: dict[str, tuple[float, bool] | None] = {
    "Ju": (0.0, True),
    "km": (0.0, True),
    "bup": (0.0, False),
    "k_theta": (0.0, True),
    "Jl": (0.0, True),
    "Tsl": (0.0, False),
    "T1": None,
    "T2": None,
    "w1": (0.0, False),
    "w2": (0.0, False),
    "bl": (0.0, False),
    "u_max": (0.0, True),
}


@dataclass(frozen=True)
class RotorParams:
    """Identified parameters of the rotor, defaults from Table I of the paper.

    Parameters
    ----------
    Ju : float
        Inertia of the upper (driven) disc [kg m^2/rad]. Must be > 0.
    km : float
        Motor constant (amplifier + gearbox) [Nm/V]. Must be > 0.
    bup : float
        Viscous friction of the upper disc, ``Tfu(x2) = bup*x2`` [Nms/rad]. Must be >= 0.
    k_theta : float
        Torsional stiffness of the string [Nm/rad]. Must be > 0.
    Jl : float
        Inertia of the lower (braked) disc [kg m^2/rad]. Must be > 0.
    Tsl : float
        Static friction level of the lower disc, ``Tfl(0) = [-Tsl, Tsl]`` [Nm]. Must be >= 0.
    T1, T2 : float
        Amplitudes of the two Stribeck terms of (13) [Nm] (``T2 < 0`` gives the hump).
    w1, w2 : float
        Rates of the two Stribeck terms of (13) [s/rad]. Must be >= 0.
    bl : float
        Viscous friction of the lower disc [Nms/rad]. Must be >= 0.
    u_max : float
        Hardware limit of the amplifier input, ``|u| <= u_max`` [V]. Must be > 0.

    Raises
    ------
    ValueError
        If a field is non-finite or violates its sign constraint; the message names it.
    """

    Ju: float = 0.4765
    km: float = 3.9950
    bup: float = 2.2247
    k_theta: float = 0.0727
    Jl: float = 0.0326
    Tsl: float = 0.1642
    T1: float = 0.0603
    T2: float = -0.2267
    w1: float = 5.7468
    w2: float = 0.2941
    bl: float = 0.0109
    u_max: float = 5.0

    def __post_init__(self) -> None:
        for name, rule in _CONSTRAINTS.items():
            raw = getattr(self, name)
            if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                try:
                    value = float(raw)
                except (TypeError, ValueError):
                    raise ValueError(
                        f"RotorParams.{name} must be a real number, got {raw!r}"
                    ) from None
            else:
                value = float(raw)
            if not math.isfinite(value):
                raise ValueError(f"RotorParams.{name} must be finite, got {raw!r}")
            if rule is not None:
                bound, strict = rule
                if (strict and value <= bound) or (not strict and value < bound):
                    op = ">" if strict else ">="
                    raise ValueError(f"RotorParams.{name} must be {op} {bound}, got {raw!r}")
            object.__setattr__(self, name, value)

    def replace(self, **changes: Any) -> RotorParams:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """Plain ``dict`` of the fields (JSON friendly)."""
        return dataclasses.asdict(self)


DEFAULT_PARAMS = RotorParams()
