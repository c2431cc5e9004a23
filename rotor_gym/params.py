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
from dataclasses import dataclass
from typing import Any

from rotor_gym.validation import real_number

__all__ = [
    "DEFAULT_PARAMS",
    "MAGNITUDE_MAX",
    "STIFFNESS_MAX",
    "TWIST_MAX",
    "RotorParams",
    "check_params",
]

#: Largest magnitude of any field: keeps every product of the model finite in float64.
MAGNITUDE_MAX = 1.0e6
#: Largest stiffness bound :attr:`RotorParams.stiffness` [1/s] (fastest time constant
#: 10 us): the steppers' step rule (``h <= 0.1/stiffness``) then needs at most ~1e4
#: sub-steps per 10 ms control period.
STIFFNESS_MAX = 1.0e5
#: Largest static twist at full voltage, ``km u_max / k_theta`` [rad] (Table I: 275 rad).
#: The closed-form stick solution is formed around it, so its rounding error grows like
#: ~1e-14 times it (measured against the DOP853 reference: 2e-8 at 2e6 rad, 4e-6 at
#: 2e8 rad); at most 1e6 rad keeps the states within ~1e-8 of the reference.
TWIST_MAX = 1.0e6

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
        If a field is not a real number (bools and strings are refused), non-finite,
        violates its sign constraint or exceeds ``MAGNITUDE_MAX`` in magnitude, or if the
        parameters are stiffer than ``STIFFNESS_MAX`` (see :attr:`stiffness`), or the
        static twist at full voltage ``km u_max / k_theta`` exceeds ``TWIST_MAX``; the
        message names the field(s) and the bound. Every parameter set that passes gives
        finite states for any input sequence: the steppers shorten their sub-steps to
        the stiffness.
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
            value = real_number(f"RotorParams.{name}", raw)
            if rule is not None:
                bound, strict = rule
                if (strict and value <= bound) or (not strict and value < bound):
                    op = ">" if strict else ">="
                    raise ValueError(f"RotorParams.{name} must be {op} {bound}, got {raw!r}")
            if abs(value) > MAGNITUDE_MAX:
                raise ValueError(
                    f"RotorParams.{name} must be at most {MAGNITUDE_MAX:g} in magnitude, "
                    f"got {raw!r}"
                )
            object.__setattr__(self, name, value)
        upper = (self.k_theta + self.bup) / self.Ju
        lower = self.stiffness
        if lower > STIFFNESS_MAX:
            fields = (
                "(k_theta + bup)/Ju"
                if upper >= lower
                else ("(k_theta + |T1| w1/2 + |T2| w2/2 + bl)/Jl")
            )
            raise ValueError(
                f"RotorParams too stiff: {fields} = {lower:.4g} 1/s exceeds the bound "
                f"{STIFFNESS_MAX:g} 1/s (raise Ju/Jl or lower the damping/stiffness terms)"
            )
        twist = self.km * self.u_max / self.k_theta
        if twist > TWIST_MAX:
            raise ValueError(
                f"RotorParams.k_theta too small for km and u_max: km*u_max/k_theta = "
                f"{twist:.4g} rad (the static twist at full voltage) exceeds the bound "
                f"{TWIST_MAX:g} rad, beyond which the stick solution loses accuracy"
            )

    @property
    def stiffness(self) -> float:
        """Bound ``rho`` [1/s] on the Jacobian of (12) over all slip states (infinity norm).

        Rows ``(0, 1, -1)``, ``(-k_theta/Ju, -bup/Ju, 0)`` and
        ``(k_theta/Jl, 0, -Tfl'(x3)/Jl)`` with ``|Tfl'| <= |T1| w1/2 + |T2| w2/2 + bl``
        (13). Table I: 8.9 1/s."""
        slope = abs(self.T1) * 0.5 * self.w1 + abs(self.T2) * 0.5 * self.w2 + self.bl
        return max(2.0, (self.k_theta + self.bup) / self.Ju, (self.k_theta + slope) / self.Jl)

    def replace(self, **changes: Any) -> RotorParams:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """Plain ``dict`` of the fields (JSON friendly)."""
        return dataclasses.asdict(self)


DEFAULT_PARAMS = RotorParams()


def check_params(params: Any) -> RotorParams:
    """``params`` if it is a :class:`RotorParams` (``None``: Table I), else ``ValueError``
    ("params must be a RotorParams")."""
    if params is None:
        return DEFAULT_PARAMS
    if not isinstance(params, RotorParams):
        raise ValueError(f"params must be a RotorParams, got {type(params).__name__}")
    return params
