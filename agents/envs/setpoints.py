"""Set-point randomisation: a new ``omega_ref`` (and maybe the paper's rest) at every reset.

The registered policy envs train over the whole stick-slip range: each reset draws
``omega_ref ~ U(low, high)`` and starts at the paper's rest ``x(0) = 0`` with probability
``p_rest`` (:data:`TRAINING_RANDOMIZE`, :class:`SetpointRandomizer`). The draws come from
a stream of their own (:func:`setpoint_rng`), so the batched envs
(:class:`agents.vector_envs.PolicyVectorEnv`) draw exactly what the single ones do.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from rotor_gym.task import check_option_keys, option_keys

__all__ = [
    "TRAINING_RANDOMIZE",
    "SetpointRandomizer",
    "check_randomize",
    "randomize_tuple",
    "setpoint_rng",
]

#: Set-point distribution of the registered ids: ``omega_ref ~ U(low, high)`` [rad/s],
#: start at the paper's rest ``x(0) = 0`` with probability ``p_rest``
#: (:class:`SetpointRandomizer`).
TRAINING_RANDOMIZE: dict[str, float] = {"low": 1.5, "high": 6.5, "p_rest": 0.5}


def randomize_tuple(
    randomize: Mapping[str, float] | Sequence[float] | None,
) -> tuple[float, float, float] | None:
    """``(low, high, p_rest)`` from a mapping with those keys or a sequence (``None`` stays).

    Raises
    ------
    ValueError
        On unknown keys or a wrong length.
    """
    if randomize is None:
        return None
    if isinstance(randomize, Mapping):
        unknown = set(randomize) - {"low", "high", "p_rest"}
        if unknown:
            raise ValueError(f"randomize has unknown keys {sorted(unknown)}")
        r = {**TRAINING_RANDOMIZE, **randomize}
        return float(r["low"]), float(r["high"]), float(r["p_rest"])
    try:
        low, high, p_rest = (float(v) for v in randomize)
    except (TypeError, ValueError):
        raise ValueError(
            f"randomize must be a mapping (low, high, p_rest) or a 3-sequence, got {randomize!r}"
        ) from None
    return low, high, p_rest


class SetpointRandomizer(gym.Wrapper[Any, Any, Any, Any]):
    """Draw a new set-point ``omega_ref`` at each reset (training over the whole range).

    At each reset ``omega_ref ~ U(low, high)`` (or ``options["omega_ref"]`` if given) and
    the start is the paper's rest ``x(0) = 0`` with probability ``p_rest`` (unless
    ``options["state"]`` is given), else the env's random pre-twisted rest. The two
    uniforms come from the wrapper's own generator (:func:`setpoint_rng`, seeded from the
    reset seed), so the env's own random streams are those of the plain env; the env
    is reset with ``options["omega_ref"]`` and, for a start at rest, reset a second time
    with ``options["state"] = 0`` (exactly what the batched version does).
    """

    def __init__(
        self, env: gym.Env[Any, Any], low: float, high: float, p_rest: float = 0.5
    ) -> None:
        super().__init__(env)
        self.low, self.high, self.p_rest = check_randomize(low, high, p_rest)
        self._rng: np.random.Generator | None = None
        #: The names ``reset(options=...)`` accepts: the env's (``omega_ref``, ``state``).
        self.reset_option_keys = option_keys(env)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if self.reset_option_keys is not None:  # before a draw: a refused reset changes nothing
            check_option_keys(options, self.reset_option_keys, type(self).__name__)
        if seed is not None or self._rng is None:
            self._rng = setpoint_rng(seed)
        opts = dict(options or {})
        w = float(self._rng.uniform(self.low, self.high))
        rest = bool(self._rng.uniform() < self.p_rest) and "state" not in opts
        if opts.get("omega_ref") is None:
            opts["omega_ref"] = w
        out = self.env.reset(seed=seed, options=opts)
        if rest:
            opts["state"] = [0.0, 0.0, 0.0]
            out = self.env.reset(options=opts)
        return out


def check_randomize(low: Any, high: Any, p_rest: Any) -> tuple[float, float, float]:
    """Validated ``(low, high, p_rest)`` of a set-point distribution.

    Raises
    ------
    ValueError
        Unless ``0 < low <= high`` (finite) and ``0 <= p_rest <= 1``.
    """
    try:
        lo, hi, p = float(low), float(high), float(p_rest)
    except (TypeError, ValueError):
        raise ValueError(f"randomize needs numbers, got {(low, high, p_rest)!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
        raise ValueError(f"need 0 < low <= high (finite), got low={low}, high={high}")
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"p_rest must be in [0, 1], got {p_rest}")
    return lo, hi, p


def setpoint_rng(seed: int | None) -> np.random.Generator:
    """Generator of the set-point draws for an env reset with ``seed`` (fresh entropy for
    ``None``): a stream of its own (spawn key 1 of the seed), independent of the env's."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(1,))))
