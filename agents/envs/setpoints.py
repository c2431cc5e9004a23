"""Set-point randomisation: a new ``omega_ref`` and a start state at every reset.

The registered policy envs train over the whole stick-slip range: each reset draws
``omega_ref ~ U(low, high)`` and one uniform ``r`` that picks the start
(:data:`TRAINING_RANDOMIZE`, :class:`SetpointRandomizer`):

* ``r < p_rest``: the paper's rest ``x(0) = 0``;
* ``p_rest <= r < p_rest + p_slip``: the slip equilibrium of ``omega_ref``
  (:func:`~agents.envs.features.slip_state`: both discs at ``omega_ref``, the twist that
  carries ``Tfl(omega_ref)``), where the policy's feedback is what matters;
* otherwise the plant's own random pre-twisted rest.

The draws come from a stream of their own (:func:`setpoint_rng`), so the batched envs
(:class:`agents.vector_envs.PolicyVectorEnv`) draw exactly what the single ones do.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from agents.envs.features import slip_state
from rotor_gym.task import check_option_keys, option_keys

__all__ = [
    "RANDOMIZE_KEYS",
    "START_MOVING",
    "START_PLANT",
    "START_REST",
    "TRAINING_RANDOMIZE",
    "SetpointRandomizer",
    "check_randomize",
    "randomize_tuple",
    "setpoint_rng",
    "start_kind",
]

#: Set-point distribution of the registered ids: ``omega_ref ~ U(low, high)`` [rad/s],
#: start at the paper's rest ``x(0) = 0`` with probability ``p_rest`` and at the slip
#: equilibrium of ``omega_ref`` with probability ``p_slip`` (:class:`SetpointRandomizer`).
TRAINING_RANDOMIZE: dict[str, float] = {"low": 1.5, "high": 6.5, "p_rest": 0.5, "p_slip": 0.25}
#: The keys of a set-point distribution, in the order of :func:`randomize_tuple`.
RANDOMIZE_KEYS = ("low", "high", "p_rest", "p_slip")
#: Start kinds (:func:`start_kind`): the plant's own start, the paper's rest, the slip
#: equilibrium of the set-point.
START_PLANT, START_REST, START_MOVING = 0, 1, 2


def start_kind(r: float, p_rest: float, p_slip: float) -> int:
    """The start picked by the uniform draw ``r`` (:data:`START_REST` for
    ``r < p_rest``, :data:`START_MOVING` for ``p_rest <= r < p_rest + p_slip``, else
    :data:`START_PLANT`): one draw for all kinds, so a distribution without moving starts
    draws what it always drew."""
    if r < p_rest:
        return START_REST
    return START_MOVING if r < p_rest + p_slip else START_PLANT


def randomize_tuple(
    randomize: Mapping[str, float] | Sequence[float] | None,
) -> tuple[float, float, float, float] | None:
    """``(low, high, p_rest, p_slip)`` from a mapping with those keys (missing ones from
    :data:`TRAINING_RANDOMIZE`) or a sequence of 3 (``p_slip = 0``) or 4 numbers
    (``None`` stays).

    Raises
    ------
    ValueError
        On unknown keys or a wrong length.
    """
    if randomize is None:
        return None
    if isinstance(randomize, Mapping):
        unknown = set(randomize) - set(RANDOMIZE_KEYS)
        if unknown:
            raise ValueError(f"randomize has unknown keys {sorted(unknown)}")
        r = {**TRAINING_RANDOMIZE, **randomize}
        return float(r["low"]), float(r["high"]), float(r["p_rest"]), float(r["p_slip"])
    try:
        values = [float(v) for v in randomize]
    except (TypeError, ValueError):
        values = []
    if len(values) not in (3, 4):
        raise ValueError(
            "randomize must be a mapping (low, high, p_rest, p_slip) or a sequence of 3 or "
            f"4 numbers, got {randomize!r}"
        )
    low, high, p_rest, p_slip = [*values, 0.0][:4]
    return low, high, p_rest, p_slip


class SetpointRandomizer(gym.Wrapper[Any, Any, Any, Any]):
    """Draw a new set-point ``omega_ref`` and a start at each reset (training over the
    whole range).

    At each reset ``omega_ref ~ U(low, high)`` (or ``options["omega_ref"]`` if given) and
    the start (unless ``options["state"]`` is given) is the paper's rest ``x(0) = 0`` with
    probability ``p_rest``, the slip equilibrium of ``omega_ref`` on the env's nominal
    parameters (:func:`~agents.envs.features.slip_state`) with probability ``p_slip``,
    else the env's random pre-twisted rest (:func:`start_kind`). The two uniforms come
    from the wrapper's own generator (:func:`setpoint_rng`, seeded from the reset seed),
    so the env's own random streams are those of the plain env; the env is reset with
    ``options["omega_ref"]`` and, for a start of its own, reset a second time with that
    ``options["state"]`` (exactly what the batched version does).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        low: float,
        high: float,
        p_rest: float = 0.5,
        p_slip: float = 0.0,
    ) -> None:
        super().__init__(env)
        self.low, self.high, self.p_rest, self.p_slip = check_randomize(low, high, p_rest, p_slip)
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
        kind = start_kind(float(self._rng.uniform()), self.p_rest, self.p_slip)
        if opts.get("omega_ref") is None:
            opts["omega_ref"] = w
        out = self.env.reset(seed=seed, options=opts)
        if kind != START_PLANT and "state" not in opts:
            params = self.env.unwrapped.params  # type: ignore[attr-defined]
            w_run = float(opts["omega_ref"])
            opts["state"] = [0.0] * 3 if kind == START_REST else slip_state(params, w_run)
            out = self.env.reset(options=opts)
        return out


def check_randomize(
    low: Any, high: Any, p_rest: Any, p_slip: Any = 0.0
) -> tuple[float, float, float, float]:
    """Validated ``(low, high, p_rest, p_slip)`` of a set-point distribution.

    Raises
    ------
    ValueError
        Unless ``0 < low <= high`` (finite), ``0 <= p_rest``, ``0 <= p_slip`` and
        ``p_rest + p_slip <= 1``.
    """
    try:
        lo, hi, p, q = float(low), float(high), float(p_rest), float(p_slip)
    except (TypeError, ValueError):
        raise ValueError(f"randomize needs numbers, got {(low, high, p_rest, p_slip)!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
        raise ValueError(f"need 0 < low <= high (finite), got low={low}, high={high}")
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"p_rest must be in [0, 1], got {p_rest}")
    if not (0.0 <= q <= 1.0 and p + q <= 1.0):
        raise ValueError(f"p_slip must be in [0, 1 - p_rest] = [0, {1.0 - p}], got {p_slip}")
    return lo, hi, p, q


def setpoint_rng(seed: int | None) -> np.random.Generator:
    """Generator of the set-point draws for an env reset with ``seed`` (fresh entropy for
    ``None``): a stream of its own (spawn key 1 of the seed), independent of the env's."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(1,))))
