"""What an RL policy sees: the training envs, as wrappers over ``RotorFriction-v0``.

Each is a registered Gymnasium id (:data:`POLICY_ENVS`, registered by ``import
rotor_gym`` with string entry points, so ``gym.make(id)`` and RL-Zoo's ``--env id`` need
no other import). These ids are the project's one name for what a policy observes; the
short variant names (:data:`VARIANTS`) and the former keys ``RotorFriction-v0-<variant>``
are accepted as aliases everywhere a variant is asked for.

``RotorFrictionObservedTracking-v0`` (variant ``observer``)
    The SPR observer's estimate ``x_hat`` (:class:`observers.ObserverWrapper`), plus the
    set-point. The realistic case: only ``y = x1`` is measured.
``RotorFrictionObservedIntegral-v0`` (variant ``observer-integral``)
    The ``observer`` features plus the integral of the estimated speed error
    ``z = sum dt (x_hat3 - omega_ref)`` (:class:`IntegralErrorFeature`): the same
    information, with the memory an integral controller has, so that a memoryless
    policy can remove a steady offset.
``RotorFrictionFrameStack-v0`` (variant ``framestack``)
    The last ``n_frames`` raw measurements ``y`` and the previous actions, plus the
    set-point: no observer; the policy must infer the speeds itself.
``RotorFrictionState-v0`` (variant ``state``)
    The true state from ``info["state"]`` plus the set-point: an upper bound, not
    implementable on the hardware.

Every policy observation ends with the set-point features ``(omega_ref, s - omega_ref)``
(``s`` = estimated/true lower-disc speed; for ``framestack`` only ``omega_ref``), and all
entries are scaled to order one by :class:`ObservationScale`, whose scales are computed
from :class:`RotorParams` (breakaway twist ``Tsl/k_theta`` and top steady speed at
``u_max``), not hand-picked. A registered id draws a new set-point at every reset
(:data:`TRAINING_RANDOMIZE`, the training task over the whole stick-slip range); its
keyword arguments are those of :func:`policy_env`.

Model-based controllers (:mod:`agents.baselines`) use the unscaled base observation
(``x_hat``, ``y`` or ``state``) via :func:`make_base_env`.

Three layers, three names: what an RL policy sees is one of the ids above; what a
model-based controller consumes is a base signal of :data:`agents.policies.OBSERVATIONS`
(``x_hat`` = the observation of ``RotorFrictionObserved-v0``, ``y`` = that of
``RotorFriction-v0``, ``state`` = its ``info["state"]``); what an estimator consumes is a
measurement of :data:`observers.rotor.estimator.MEASUREMENTS` (``y``, ``encoders``,
``state``). The batched versions of the
policy envs (their ``vector_entry_point``) are in :mod:`agents.vector_envs`.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from scipy.optimize import brentq

import rotor_gym  # noqa: F401  (registers RotorFriction-v0)
from rotor_gym import RotorParams, friction_torque

__all__ = [
    "BASE_ENV_ID",
    "POLICY_ENVS",
    "TRAINING_RANDOMIZE",
    "VARIANTS",
    "EstimatorObservation",
    "FrameStackFeatures",
    "IntegralErrorFeature",
    "ObservationScale",
    "SetpointFeatures",
    "SetpointRandomizer",
    "TrackingShaping",
    "TrueStateObservation",
    "base_observation",
    "build_estimator",
    "check_randomize",
    "env_key",
    "make_base_env",
    "make_policy_env",
    "observer_wrapper_class",
    "policy_env",
    "randomize_tuple",
    "setpoint_rng",
    "split_env_key",
    "split_observer_kwargs",
]

BASE_ENV_ID = "RotorFriction-v0"

#: Registered id of every policy env -> its variant (what the policy observes).
POLICY_ENVS: dict[str, str] = {
    "RotorFrictionObservedTracking-v0": "observer",
    "RotorFrictionObservedIntegral-v0": "observer-integral",
    "RotorFrictionFrameStack-v0": "framestack",
    "RotorFrictionState-v0": "state",
}
_ID_OF_VARIANT = {v: k for k, v in POLICY_ENVS.items()}

#: Short variant names (aliases of the ids of :data:`POLICY_ENVS`, same order).
VARIANTS = ("observer", "framestack", "state", "observer-integral")

_BASE_OF_VARIANT = {
    "observer": "x_hat",
    "framestack": "y",
    "state": "state",
    "observer-integral": "x_hat",
}

#: Set-point distribution of the registered ids: ``omega_ref ~ U(low, high)`` [rad/s],
#: start at the paper's rest ``x(0) = 0`` with probability ``p_rest``
#: (:class:`SetpointRandomizer`).
TRAINING_RANDOMIZE: dict[str, float] = {"low": 1.5, "high": 6.5, "p_rest": 0.5}


def _base(env: gym.Env[Any, Any]) -> Any:
    """The unwrapped ``RotorFrictionEnv`` (typed ``Any``: its attributes are not on ``Env``)."""
    return env.unwrapped


def env_key(variant: str) -> str:
    """Registered id of a variant (``"observer"`` -> ``"RotorFrictionObservedTracking-v0"``);
    an id or a former key is accepted too."""
    return _ID_OF_VARIANT[split_env_key(variant)]


def base_observation(variant: str) -> str:
    """What the base env of an RL ``variant`` observes: ``"x_hat"``, ``"y"`` or ``"state"``."""
    return _BASE_OF_VARIANT[split_env_key(variant)]


def split_env_key(key: str) -> str:
    """Variant of a policy env: its registered id (``"RotorFrictionState-v0"`` ->
    ``"state"``), the variant name itself, or the former key ``"RotorFriction-v0-state"``.

    Raises
    ------
    ValueError
        If ``key`` names no policy env.
    """
    if key in POLICY_ENVS:
        return POLICY_ENVS[key]
    if key in VARIANTS:
        return key
    prefix = BASE_ENV_ID + "-"
    if isinstance(key, str) and key.startswith(prefix) and key[len(prefix) :] in VARIANTS:
        return key[len(prefix) :]
    raise ValueError(
        f"unknown env key {key!r}; expected one of {list(POLICY_ENVS)} "
        f"(or a variant name {list(VARIANTS)})"
    )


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


def observer_wrapper_class() -> type[gym.Wrapper]:
    """The SPR observer wrapper (:class:`observers.ObserverWrapper`), imported lazily."""
    try:
        from observers.wrapper import ObserverWrapper
    except ImportError as exc:  # pragma: no cover - depends on the observers package
        raise ValueError(
            f"the observer variant needs observers.wrapper.ObserverWrapper: {exc}"
        ) from None
    return ObserverWrapper


class ObservationScale:
    """Scales that make the observation entries of order one, computed from the model.

    Attributes
    ----------
    twist : float
        ``Tsl / k_theta`` [rad]: the string twist at which the lower disc breaks away.
    speed : float
        The steady slip speed at ``u = u_max`` [rad/s] (root of
        ``km u_max = bup w + Tfl(w)``), the largest speed a constant input sustains.
    """

    def __init__(self, params: RotorParams) -> None:
        p = params
        self.twist = p.Tsl / p.k_theta if p.Tsl > 0.0 else 1.0

        def residual(w: float) -> float:
            return p.bup * w + float(friction_torque(w, p)) - p.km * p.u_max

        hi = 1.0
        while residual(hi) < 0.0 and hi < 1e6:
            hi *= 2.0
        self.speed = float(brentq(residual, 1e-9, hi)) if residual(1e-9) < 0.0 else 1.0

    def state(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scale a state-like vector ``(x1, x2, x3)``."""
        return np.array((x[0] / self.twist, x[1] / self.speed, x[2] / self.speed))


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

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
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


class TrackingShaping(gym.Wrapper[Any, Any, Any, Any]):
    """Training-only dense reward: ``r_env - weight * |x3 - omega_ref| / speed_scale``.

    The env's Gaussian tracking reward is nearly flat far from the set-point (a stuck
    disc earns about 0 whatever the voltage), which starves exploration from rest. The
    shaping term gives a gradient everywhere; it is zero on target, so the optimum is
    unchanged. Evaluation always reports the env's own reward.
    """

    def __init__(self, env: gym.Env[Any, Any], params: RotorParams, weight: float) -> None:
        super().__init__(env)
        if not (math.isfinite(weight) and weight >= 0.0):
            raise ValueError(f"shaping weight must be finite and >= 0, got {weight!r}")
        self.weight = float(weight)
        self.speed = ObservationScale(params).speed

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        err = abs(float(info["state"][2]) - float(_base(self.env).omega_ref))
        info["env_reward"] = float(reward)
        return obs, float(reward) - self.weight * err / self.speed, terminated, truncated, info


class TrueStateObservation(gym.ObservationWrapper[NDArray[np.float64], Any, Any]):
    """Observation = the true state ``info["state"]`` (upper-bound variant only)."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float64)

    def observation(self, observation: Any) -> NDArray[np.float64]:
        return np.asarray(_base(self.env).state, dtype=np.float64)


class SetpointFeatures(gym.ObservationWrapper[NDArray[np.float32], Any, Any]):
    """Scaled ``(x1, x2, x3)``-like observation plus ``(omega_ref, x3 - omega_ref)``.

    For the ``observer`` and ``state`` variants: the inner observation is a 3-vector
    ``(x1, x2, x3)`` (estimate or true), output is 5 float32 entries, all scaled by
    :class:`ObservationScale`.
    """

    def __init__(self, env: gym.Env[Any, Any], params: RotorParams) -> None:
        super().__init__(env)
        self.scale = ObservationScale(params)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(5,), dtype=np.float32)

    def observation(self, observation: Any) -> NDArray[np.float32]:
        x = np.asarray(observation, dtype=np.float64).reshape(-1)
        w = float(_base(self.env).omega_ref)
        s = self.scale
        return np.concatenate((s.state(x), (w / s.speed, (x[2] - w) / s.speed))).astype(np.float32)


class IntegralErrorFeature(gym.Wrapper[NDArray[np.float32], Any, Any, Any]):
    """Append the scaled, clipped integral of the speed tracking error to the features.

    Wraps :class:`SetpointFeatures` (whose last entry is ``(s - omega_ref)/speed``, ``s``
    the estimated speed ``x_hat3``). Like the LQI's integrator (:mod:`agents.baselines`),
    ``z[k+1] = z[k] + dt e[k]`` with ``e[k] = s[k] - omega_ref`` the error of the
    observation the action was computed from, and ``z = 0`` at every reset. Anti-windup:
    ``z`` only integrates while ``|e| <= band`` (a stuck or accelerating disc does not
    wind it up, so the start from rest leaves ``z`` near zero), and it is clipped to
    ``|z| <= clip * twist``. The appended entry is ``z / twist``: ``z`` is an angle
    [rad], scaled like ``x1`` by the break-away twist ``Tsl/k_theta``
    (:class:`ObservationScale`), so it lies in ``[-clip, clip]``.

    Parameters
    ----------
    env : gym.Env
        An env whose observation is the 5-vector of :class:`SetpointFeatures`.
    params : RotorParams
        Nominal model (the scales).
    band : float
        Integration band as a fraction of the speed scale (default 0.05, i.e.
        0.45 rad/s for the default model).
    clip : float
        Bound of the appended (scaled) entry.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        params: RotorParams,
        band: float = 0.05,
        clip: float = 5.0,
    ) -> None:
        super().__init__(env)
        shape = env.observation_space.shape
        if shape != (5,):
            raise ValueError(f"IntegralErrorFeature needs the 5 setpoint features, got {shape}")
        for name, v in (("band", band), ("clip", clip)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        self.scale = ObservationScale(params)
        self.band = float(band) * self.scale.speed
        self.clip = float(clip)
        self.z = 0.0
        self._err = 0.0
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float32)

    def _obs(self, obs: Any) -> NDArray[np.float32]:
        feats = np.asarray(obs, dtype=np.float32).reshape(-1)
        self._err = float(feats[4]) * self.scale.speed
        return np.append(feats, np.float32(self.z / self.scale.twist))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self.z = 0.0
        return self._obs(obs), info

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        if abs(self._err) <= self.band:
            lim = self.clip * self.scale.twist
            dt = float(_base(self.env).dt)
            self.z = float(np.clip(self.z + dt * self._err, -lim, lim))
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._obs(obs), reward, terminated, truncated, info


class FrameStackFeatures(gym.Wrapper[NDArray[np.float32], Any, Any, Any]):
    """Last ``n_frames`` pairs ``(y/twist, previous action)`` plus ``omega_ref/speed``.

    Output: ``2 n_frames + 1`` float32 entries, oldest first; at reset the history is
    filled with the first measurement and zero actions.
    """

    def __init__(self, env: gym.Env[Any, Any], params: RotorParams, n_frames: int = 8) -> None:
        super().__init__(env)
        if int(n_frames) != n_frames or n_frames < 1:
            raise ValueError(f"n_frames must be a positive integer, got {n_frames!r}")
        self.n_frames = int(n_frames)
        self.scale = ObservationScale(params)
        self._frames: deque[tuple[float, float]] = deque(maxlen=self.n_frames)
        self.observation_space = spaces.Box(
            -np.inf, np.inf, shape=(2 * self.n_frames + 1,), dtype=np.float32
        )

    def _obs(self) -> NDArray[np.float32]:
        flat = [v for frame in self._frames for v in frame]
        flat.append(float(_base(self.env).omega_ref) / self.scale.speed)
        return np.asarray(flat, dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        y = float(np.asarray(obs).reshape(-1)[0]) / self.scale.twist
        self._frames.clear()
        self._frames.extend([(y, 0.0)] * self.n_frames)
        return self._obs(), info

    def step(self, action: Any) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        self._frames.append((float(np.asarray(obs).reshape(-1)[0]) / self.scale.twist, a))
        return self._obs(), reward, terminated, truncated, info


class EstimatorObservation(gym.Wrapper[NDArray[np.float64], Any, Any, Any]):
    """Observe the estimate ``x_hat`` of any :class:`observers.rotor.estimator.Estimator`.

    The estimators of the observer ablation (:data:`agents.ablation.estimators.OBSERVERS`:
    Luenberger, encoder differentiation, EKF, encoder observer, oracle, ...) in the loop,
    as :class:`observers.ObserverWrapper` puts the SPR observer there: the estimator gets
    the measurement it names (``y``, the encoder triple of ``observe_encoders=True``, or
    the true state) and the applied voltage ``info["u"]``; ``info`` gains ``"x_hat"`` and
    ``"estimation_error"``.

    Parameters
    ----------
    env : gym.Env
        ``RotorFriction-v0`` (with ``observe_encoders=True`` for an ``"encoders"``
        estimator).
    estimator : Estimator
        Batch shape ``()`` (one env).
    x0_hat : array_like, shape (3,)
        Initial estimate at every reset (``options["x0_hat"]`` overrides it).
    """

    def __init__(
        self, env: gym.Env[Any, Any], estimator: Any, x0_hat: Sequence[float] = (3.0, 3.0, 3.0)
    ) -> None:
        super().__init__(env)
        self.estimator = estimator
        self.x0_hat = _check_x0_hat(x0_hat, "x0_hat")
        width = env.observation_space.shape
        if estimator.measurement == "encoders" and width != (3,):
            raise ValueError(
                "an 'encoders' estimator needs RotorFriction-v0(observe_encoders=True)"
            )
        self.observation_space = spaces.Box(-1e6, 1e6, shape=(3,), dtype=np.float64)

    def _measurement(self, obs: Any, info: dict[str, Any]) -> NDArray[np.float64]:
        if self.estimator.measurement == "state":
            return np.asarray(info["state"], dtype=np.float64)
        m = np.asarray(obs, dtype=np.float64).reshape(-1)
        return m[:3].copy() if self.estimator.measurement == "encoders" else m[:1].copy()

    def _info(self, info: dict[str, Any], x_hat: NDArray[np.float64]) -> dict[str, Any]:
        info = dict(info)
        info["x_hat"] = x_hat.copy()
        if "state" in info:
            info["estimation_error"] = np.asarray(info["state"], dtype=np.float64) - x_hat
        return info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        opts = None if options is None else dict(options)
        x0 = self.x0_hat
        if opts is not None and "x0_hat" in opts:
            x0 = _check_x0_hat(opts.pop("x0_hat"), 'options["x0_hat"]')
        obs, info = self.env.reset(seed=seed, options=opts)
        x_hat = np.asarray(
            self.estimator.reset(x0, self._measurement(obs, info)), dtype=np.float64
        )
        return x_hat.copy(), self._info(info, x_hat)

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float64], SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        u = np.array([float(info["u"])])
        x_hat = np.asarray(
            self.estimator.update(u, self._measurement(obs, info)), dtype=np.float64
        )
        return x_hat.copy(), reward, terminated, truncated, self._info(info, x_hat)


def build_estimator(
    name: str, options: Mapping[str, Any] | None, nominal: RotorParams, dt: float
) -> Any:
    """An estimator of the observer ablation's table by name, on the ``nominal`` model.

    Raises
    ------
    ValueError
        Unknown name or option.
    """
    from agents.ablation.estimators import OBSERVERS

    if name not in OBSERVERS:
        raise ValueError(f"unknown estimator {name!r}; choose one of {sorted(OBSERVERS)}")
    entry = OBSERVERS[name]
    opts = dict(options or {})
    unknown = sorted(set(opts) - set(entry.options))
    if unknown:
        raise ValueError(
            f"estimator {name!r} has no options {unknown}; allowed: {sorted(entry.options)}"
        )
    return entry.build(nominal, dt, **opts)


def split_observer_kwargs(
    observer_kwargs: Mapping[str, Any] | None,
) -> tuple[str | None, dict[str, Any], dict[str, Any]]:
    """``(estimator name or None, its options, the rest)`` of an ``observer_kwargs``.

    ``observer_kwargs["estimator"]`` names an estimator of the ablation's table (``None``
    or absent: the SPR :class:`observers.ObserverWrapper`), ``"estimator_options"`` its
    options; the rest (``x0_hat``, or the ``ObserverWrapper``'s own) stays.
    """
    rest = dict(observer_kwargs or {})
    name = rest.pop("estimator", None)
    options = dict(rest.pop("estimator_options", None) or {})
    if name is None and options:
        raise ValueError("observer_kwargs: estimator_options without an estimator")
    if name is not None and not isinstance(name, str):
        raise ValueError(f"observer_kwargs['estimator'] must be a name, got {name!r}")
    if name is not None and set(rest) - {"x0_hat"}:
        raise ValueError(
            f"observer_kwargs for estimator {name!r} may hold only x0_hat besides "
            f"estimator/estimator_options, got {sorted(rest)}"
        )
    return name, options, rest


def make_base_env(
    observation: str,
    *,
    env_kwargs: dict[str, Any] | None = None,
    nominal_params: RotorParams | None = None,
    observer_kwargs: dict[str, Any] | None = None,
    randomize: tuple[float, float, float] | None = None,
) -> gym.Env[Any, Any]:
    """``RotorFriction-v0`` with the base observation ``"x_hat"``, ``"y"`` or ``"state"``.

    Parameters
    ----------
    observation : str
        ``"x_hat"``: wrapped in the SPR observer (designed on ``nominal_params``);
        ``"y"``: the raw measurement; ``"state"``: the true state.
    env_kwargs : dict, optional
        Passed to ``gym.make`` (``params`` is the *plant*).
    nominal_params : RotorParams, optional
        The model the observer is built on (default: the plant's parameters).
    observer_kwargs : dict, optional
        Extra arguments of ``ObserverWrapper`` (e.g. ``x0_hat``); with ``"estimator"``
        (and ``"estimator_options"``), that estimator of the ablation's table instead of
        the SPR observer (:class:`EstimatorObservation`, :func:`split_observer_kwargs`).
    randomize : (low, high, p_rest), optional
        Wrap in :class:`SetpointRandomizer` (training).
    """
    if observation not in ("x_hat", "y", "state"):
        raise ValueError(f"observation must be 'x_hat', 'y' or 'state', got {observation!r}")
    kwargs = dict(env_kwargs or {})
    name, est_options, okw = split_observer_kwargs(observer_kwargs)
    if observation != "x_hat" and name is not None:
        raise ValueError(
            f"observer_kwargs['estimator'] needs the x_hat observation, not {observation!r}"
        )
    estimator: Any = None
    if name is not None:
        probe: Any = gym.make(BASE_ENV_ID, **kwargs).unwrapped
        nominal = nominal_params if nominal_params is not None else probe.params
        estimator = build_estimator(name, est_options, nominal, float(probe.dt))
        probe.close()
        if estimator.measurement == "encoders":
            kwargs["observe_encoders"] = True
    env: gym.Env[Any, Any] = gym.make(BASE_ENV_ID, **kwargs)
    if randomize is not None:
        env = SetpointRandomizer(env, *randomize)
    if estimator is not None:
        env = EstimatorObservation(env, estimator, **okw)
    elif observation == "x_hat":
        plant = _base(env).params
        nominal = nominal_params if nominal_params is not None else plant
        cls: Any = observer_wrapper_class()
        env = cls(env, nominal_params=nominal, **okw)
    elif observation == "state":
        env = TrueStateObservation(env)
    return env


def make_policy_env(
    variant: str,
    *,
    env_kwargs: dict[str, Any] | None = None,
    nominal_params: RotorParams | None = None,
    observer_kwargs: dict[str, Any] | None = None,
    randomize: tuple[float, float, float] | None = None,
    n_frames: int = 8,
    shaping: float = 0.0,
) -> gym.Env[Any, Any]:
    """The env an RL policy of ``variant`` sees (see the module docstring).

    Parameters are those of :func:`make_base_env`, plus ``n_frames`` for ``framestack``
    and ``shaping``, the weight of :class:`TrackingShaping` (0: the env's reward, as in
    evaluation). The observation scales are computed from ``nominal_params`` (what the
    designer knows).
    """
    variant = split_env_key(variant)
    if not (isinstance(shaping, (int, float)) and math.isfinite(shaping) and shaping >= 0.0):
        raise ValueError(f"shaping must be a finite number >= 0, got {shaping!r}")
    env = make_base_env(
        _BASE_OF_VARIANT[variant],
        env_kwargs=env_kwargs,
        nominal_params=nominal_params,
        observer_kwargs=observer_kwargs,
        randomize=randomize,
    )
    nominal = nominal_params if nominal_params is not None else _base(env).params
    if shaping > 0.0:
        env = TrackingShaping(env, nominal, shaping)
    if variant == "framestack":
        return FrameStackFeatures(env, nominal, n_frames)
    if variant == "observer-integral":
        return IntegralErrorFeature(SetpointFeatures(env, nominal), nominal)
    return SetpointFeatures(env, nominal)


def policy_env(
    variant: str,
    *,
    randomize: Mapping[str, float] | Sequence[float] | None = TRAINING_RANDOMIZE,
    shaping: float = 0.0,
    n_frames: int = 8,
    observer_kwargs: dict[str, Any] | None = None,
    nominal_params: RotorParams | None = None,
    **env_kwargs: Any,
) -> gym.Env[Any, Any]:
    """Entry point of the registered ids of :data:`POLICY_ENVS` (flat keyword arguments).

    ``gym.make("RotorFrictionObservedIntegral-v0", horizon=10.0, shaping=1.0)`` is
    :func:`make_policy_env` with the plant's keyword arguments given flat, as RL-Zoo's
    ``env_kwargs`` are. Imports neither torch nor stable-baselines3.

    Parameters
    ----------
    variant : str
        A registered id or a variant name (:func:`split_env_key`).
    randomize : mapping or (low, high, p_rest), optional
        Set-point distribution (:class:`SetpointRandomizer`; default
        :data:`TRAINING_RANDOMIZE`). ``None``: the fixed ``omega_ref`` of the plant.
    shaping : float
        Weight of the training-only :class:`TrackingShaping` term (0: the env's reward).
    n_frames : int
        History length of ``framestack``.
    observer_kwargs : dict, optional
        Keyword arguments of the SPR observer (``x0_hat``, ``substeps``, ...).
    nominal_params : RotorParams, optional
        The model the observer and the scales are built on (default: the plant's).
    **env_kwargs
        Keyword arguments of ``RotorFriction-v0`` (``horizon``, ``reward_width``, ...).
    """
    return make_policy_env(
        variant,
        env_kwargs=env_kwargs,
        nominal_params=nominal_params,
        observer_kwargs=observer_kwargs,
        randomize=randomize_tuple(randomize),
        n_frames=n_frames,
        shaping=shaping,
    )


def _check_x0_hat(value: Any, name: str) -> Any:
    """:func:`observers.rotor.estimator.check_x0_hat`, imported on first use (so that
    importing the policy envs stays as light as the plant)."""
    from observers.rotor.estimator import check_x0_hat

    return check_x0_hat(value, name)
