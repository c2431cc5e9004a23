"""Sweeps that locate where a controller stops working (set-point, mismatch, noise).

Each sweep is an ad-hoc :class:`~agents.scenarios.Suite` built from a base scenario (the
paper's start ``x(0) = 0``, ``x_hat(0) = (3, 3, 3)``, 20 s, metrics after 10 s); run it
with :func:`agents.evaluate` and read ``settled``/``stuck_fraction`` per point.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from agents.scenarios import Suite, make_suite

__all__ = ["SWEEPS", "mismatch_sweep", "noise_sweep", "setpoint_sweep", "sweep_suite"]

_BASE: dict[str, Any] = {"horizon": 20.0, "t_transient": 10.0, "x0": [0.0, 0.0, 0.0],
                         "x0_hat": [3.0, 3.0, 3.0]}  # fmt: skip


def setpoint_sweep(omegas: Iterable[float], base: Mapping[str, Any] | None = None) -> Suite:
    """One scenario per set-point ``omega`` [rad/s]."""
    b = {**_BASE, **dict(base or {})}
    return make_suite(
        "sweep-setpoint", [{**b, "name": f"w{w:g}", "omega_ref": float(w)} for w in omegas]
    )


def mismatch_sweep(
    field: str,
    factors: Iterable[float],
    omega_ref: float = 3.5,
    base: Mapping[str, Any] | None = None,
) -> Suite:
    """Plant ``field`` scaled by each factor (the model stays nominal)."""
    b = {**_BASE, **dict(base or {})}
    return make_suite(
        f"sweep-mismatch-{field}",
        [{**b, "name": f"{field}x{f:g}", "omega_ref": omega_ref, "plant_scale": {field: f}}
         for f in factors],
    )  # fmt: skip


def noise_sweep(
    stds: Iterable[float],
    omega_ref: float = 3.5,
    base: Mapping[str, Any] | None = None,
    seed: int = 0,
) -> Suite:
    """Measurement-noise standard deviations [rad] on ``y``."""
    b = {**_BASE, **dict(base or {})}
    return make_suite(
        "sweep-noise",
        [{**b, "name": f"noise{s:g}", "omega_ref": omega_ref, "noise_std": float(s),
          "seed": seed} for s in stds],
    )  # fmt: skip


#: The sweeps of docs/agents.md, by name.
SWEEPS: dict[str, Any] = {
    "setpoint": lambda: setpoint_sweep(
        [0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 8.5, 8.8]
    ),
    "mismatch-Tsl": lambda: mismatch_sweep("Tsl", [0.5, 0.8, 1.2, 1.5, 2.0]),
    "mismatch-T2": lambda: mismatch_sweep("T2", [0.5, 0.8, 1.2, 1.5, 2.0]),
    "mismatch-km": lambda: mismatch_sweep("km", [0.7, 0.8, 0.9, 1.1, 1.2]),
    "mismatch-k_theta": lambda: mismatch_sweep("k_theta", [0.7, 0.8, 0.9, 1.1, 1.3]),
    "mismatch-Jl": lambda: mismatch_sweep("Jl", [0.5, 0.8, 1.2, 1.5, 2.0]),
    "mismatch-bup": lambda: mismatch_sweep("bup", [0.8, 0.9, 1.1, 1.2]),
    "noise": lambda: noise_sweep([1e-3, 3e-3, 1e-2, 3e-2, 0.1]),
}


def sweep_suite(name: str) -> Suite:
    """A named sweep of :data:`SWEEPS` (``ValueError`` for an unknown name)."""
    if name not in SWEEPS:
        raise ValueError(f"unknown sweep {name!r}; available: {sorted(SWEEPS)}")
    suite: Suite = SWEEPS[name]()
    return suite
