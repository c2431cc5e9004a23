"""The factories of the envs a controller sees: base envs and policy envs.

:func:`make_base_env` is ``RotorFriction-v0`` with a base observation of
:data:`agents.policies.OBSERVATIONS` (``"x_hat"``: an estimator in the loop, ``"y"``,
``"state"``), what the model-based controllers (:mod:`agents.baselines`) consume.
:func:`make_policy_env` puts the policy features (:mod:`agents.envs.features`) of a
policy env id (:mod:`agents.envs.ids`) on top, and :func:`policy_env` is the entry point
of the registered ids (flat keyword arguments, as ``gym.make`` and RL-Zoo give them).

What is in the loop for ``"x_hat"``: the SPR observer
(:class:`observers.ObserverWrapper`) by default, or any estimator of
:data:`observers.rotor.factory.ESTIMATORS` named by ``observer_kwargs["estimator"]``
(:func:`split_observer_kwargs`), through :class:`observers.EstimatorObservation`.
``observers`` is imported on first use, so this module (and ``import agents.envs``)
imports only the plant; neither torch nor stable-baselines3.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import rotor_gym  # noqa: F401  (registers RotorFriction-v0)
from agents.envs.features import (
    FrameStackFeatures,
    IntegralErrorFeature,
    SetpointFeatures,
    SetpointFeedforward,
    TorqueFeatures,
    TrackingShaping,
    TrueStateObservation,
    _base,
)
from agents.envs.ids import (
    BASE_ENV_ID,
    TORQUE_ESTIMATOR,
    TRAINING_DEFAULTS,
    policy_env_id,
    policy_env_spec,
)
from agents.envs.residual import LQIResidual
from agents.envs.setpoints import TRAINING_RANDOMIZE, SetpointRandomizer, randomize_tuple
from rotor_gym import RotorParams

__all__ = [
    "ESTIMATOR_KEYS",
    "estimator_kwargs",
    "feedforward_of",
    "make_base_env",
    "make_policy_env",
    "observer_wrapper_class",
    "policy_env",
    "split_observer_kwargs",
    "training_defaults",
    "with_default_estimator",
]


def observer_wrapper_class() -> type[gym.Wrapper]:
    """The SPR observer wrapper (:class:`observers.ObserverWrapper`), imported lazily."""
    try:
        from observers.wrapper import ObserverWrapper
    except ImportError as exc:  # pragma: no cover - depends on the observers package
        raise ValueError(
            f"the x_hat observation needs observers.wrapper.ObserverWrapper: {exc}"
        ) from None
    return ObserverWrapper


def split_observer_kwargs(
    observer_kwargs: Mapping[str, Any] | None,
) -> tuple[str | None, dict[str, Any], dict[str, Any]]:
    """``(estimator name or None, its options, the rest)`` of an ``observer_kwargs``.

    ``observer_kwargs["estimator"]`` names an estimator type of
    :data:`observers.rotor.factory.ESTIMATORS` (``None`` or absent: the SPR
    :class:`observers.ObserverWrapper`), ``"estimator_options"`` its options; the rest
    (``x0_hat``, or the ``ObserverWrapper``'s own) stays.

    Raises
    ------
    ValueError
        On options without an estimator, a name that is not a string, or keys other than
        ``x0_hat`` beside an estimator.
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


#: The ``observer_kwargs`` entries that choose the estimator (:func:`split_observer_kwargs`).
ESTIMATOR_KEYS = ("estimator", "estimator_options")


def estimator_kwargs(observer_kwargs: Mapping[str, Any] | None) -> dict[str, Any]:
    """The ``estimator``/``estimator_options`` entries of an ``observer_kwargs`` (those
    that are set): what an evaluation of a policy trained with it puts in the loop (the
    SPR observer's own options stay at the evaluation defaults)."""
    okw = dict(observer_kwargs or {})
    return {k: okw[k] for k in ESTIMATOR_KEYS if okw.get(k) is not None}


def with_default_estimator(
    env_id: str, observer_kwargs: Mapping[str, Any] | None
) -> dict[str, Any] | None:
    """``observer_kwargs`` of the policy env ``env_id`` with the id's default estimator:
    an id with torque features (:attr:`~agents.envs.ids.PolicyEnvSpec.torques`) gets
    :data:`~agents.envs.ids.TORQUE_ESTIMATOR` where ``observer_kwargs`` names no
    estimator; any other is returned as given."""
    if not policy_env_spec(env_id).torques:
        return None if observer_kwargs is None else dict(observer_kwargs)
    okw = dict(observer_kwargs or {})
    if okw.get("estimator") is None:
        okw.update(copy.deepcopy(TORQUE_ESTIMATOR))  # the caller may edit its options
    return okw


def make_base_env(
    observation: str,
    *,
    env_kwargs: dict[str, Any] | None = None,
    nominal_params: RotorParams | None = None,
    observer_kwargs: dict[str, Any] | None = None,
    randomize: tuple[float, float, float, float] | None = None,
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
        (and ``"estimator_options"``), that estimator of
        :data:`observers.rotor.factory.ESTIMATORS` instead of the SPR observer
        (:class:`observers.EstimatorObservation`, :func:`split_observer_kwargs`).
    randomize : (low, high, p_rest, p_slip), optional
        Wrap in :class:`~agents.envs.setpoints.SetpointRandomizer` (training).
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
        from observers.rotor.factory import build_estimator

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
        from observers.rotor.wrapper import EstimatorObservation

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
    env_id: str,
    *,
    env_kwargs: dict[str, Any] | None = None,
    nominal_params: RotorParams | None = None,
    observer_kwargs: dict[str, Any] | None = None,
    randomize: tuple[float, float, float, float] | None = None,
    n_frames: int = 8,
    shaping: float = 0.0,
    feedforward: bool | None = None,
) -> gym.Env[Any, Any]:
    """The env an RL policy of the policy env ``env_id`` sees (:mod:`agents.envs.ids`).

    Parameters are those of :func:`make_base_env`, plus ``n_frames`` for
    ``RotorFrictionFrameStack-v0``, ``shaping``, the weight of
    :class:`~agents.envs.features.TrackingShaping` (0: the env's reward, as in
    evaluation), and ``feedforward`` (:class:`~agents.envs.features.SetpointFeedforward`;
    ``None``: the id's default, :attr:`~agents.envs.ids.PolicyEnvSpec.feedforward`). The
    observation scales and the feed-forward are computed from ``nominal_params`` (what
    the designer knows).

    Raises
    ------
    ValueError
        If ``env_id`` names no policy env (:func:`~agents.envs.ids.policy_env_id`), or
        on a bad argument.
    """
    spec = policy_env_spec(env_id)
    if not (isinstance(shaping, (int, float)) and math.isfinite(shaping) and shaping >= 0.0):
        raise ValueError(f"shaping must be a finite number >= 0, got {shaping!r}")
    env = make_base_env(
        spec.base,
        env_kwargs=env_kwargs,
        nominal_params=nominal_params,
        observer_kwargs=with_default_estimator(env_id, observer_kwargs),
        randomize=randomize,
    )
    nominal = nominal_params if nominal_params is not None else _base(env).params
    if shaping > 0.0:
        env = TrackingShaping(env, nominal, shaping)
    if feedforward_of(env_id, feedforward):
        env = (
            LQIResidual(env, nominal, torques=spec.torques)
            if spec.residual
            else SetpointFeedforward(env, nominal, torques=spec.torques)
        )
    if spec.features == "framestack":
        return FrameStackFeatures(env, nominal, n_frames)
    if spec.features == "integral":
        env = IntegralErrorFeature(SetpointFeatures(env, nominal), nominal, windup=spec.windup)
        return TorqueFeatures(env, nominal) if spec.torques else env
    return SetpointFeatures(env, nominal)


def feedforward_of(env_id: str, feedforward: Any) -> bool:
    """``feedforward`` validated (a bool), or the id's default when ``None``."""
    if feedforward is None:
        return policy_env_spec(env_id).feedforward
    if not isinstance(feedforward, (bool, np.bool_)):
        raise ValueError(f"feedforward must be True, False or None, got {feedforward!r}")
    return bool(feedforward)


def policy_env(
    env_id: str,
    *,
    randomize: Mapping[str, float] | Sequence[float] | None = TRAINING_RANDOMIZE,
    shaping: float | None = None,
    n_frames: int = 8,
    observer_kwargs: dict[str, Any] | None = None,
    nominal_params: RotorParams | None = None,
    feedforward: bool | None = None,
    **env_kwargs: Any,
) -> gym.Env[Any, Any]:
    """Entry point of the registered ids of :data:`~agents.envs.ids.POLICY_ENVS`.

    ``gym.make("RotorFrictionObservedIntegral-v0", horizon=20.0)`` is
    :func:`make_policy_env` with the plant's keyword arguments given flat, as RL-Zoo's
    ``env_kwargs`` are, over the id's training settings
    (:data:`~agents.envs.ids.TRAINING_DEFAULTS`: ``horizon``, ``reward_width``,
    ``shaping``), which any argument given replaces. Imports neither torch nor
    stable-baselines3.

    Parameters
    ----------
    env_id : str
        The policy env: a registered id or its alias
        (:func:`~agents.envs.ids.policy_env_id`); the registry's ``kwargs`` give it.
    randomize : mapping or (low, high, p_rest[, p_slip]), optional
        Set-point distribution (:class:`~agents.envs.setpoints.SetpointRandomizer`;
        default :data:`~agents.envs.setpoints.TRAINING_RANDOMIZE`). ``None``: the fixed
        ``omega_ref`` of the plant.
    shaping : float, optional
        Weight of the training-only :class:`~agents.envs.features.TrackingShaping` term
        (0: the env's reward; default: the id's training setting).
    n_frames : int
        History length of ``RotorFrictionFrameStack-v0``.
    observer_kwargs : dict, optional
        Keyword arguments of the SPR observer (``x0_hat``, ``substeps``, ...), or an
        estimator by name (:func:`split_observer_kwargs`).
    nominal_params : RotorParams, optional
        The model the observer and the scales are built on (default: the plant's).
    feedforward : bool, optional
        Act around the set-point's steady-state input (default: the id's,
        :attr:`~agents.envs.ids.PolicyEnvSpec.feedforward`).
    **env_kwargs
        Keyword arguments of ``RotorFriction-v0`` (``horizon``, ``reward_width``, ...).
    """
    env_id = policy_env_id(env_id)
    shaping, env_kwargs = training_defaults(env_id, shaping, env_kwargs)
    return make_policy_env(
        env_id,
        env_kwargs=env_kwargs,
        nominal_params=nominal_params,
        observer_kwargs=observer_kwargs,
        randomize=randomize_tuple(randomize),
        n_frames=n_frames,
        shaping=shaping,
        feedforward=feedforward,
    )


def training_defaults(
    env_id: str, shaping: float | None, env_kwargs: Mapping[str, Any]
) -> tuple[float, dict[str, Any]]:
    """``(shaping, env_kwargs)`` of a registered policy id: the given ones over the id's
    :data:`~agents.envs.ids.TRAINING_DEFAULTS` (the one place both entry points take
    them from)."""
    defaults = dict(TRAINING_DEFAULTS[policy_env_id(env_id)])
    weight = defaults.pop("shaping")
    return (weight if shaping is None else shaping), {**defaults, **env_kwargs}


def _check_x0_hat(value: Any, name: str) -> Any:
    """:func:`observers.rotor.estimator.check_x0_hat`, imported on first use (so that
    importing the policy envs stays as light as the plant)."""
    from observers.rotor.estimator import check_x0_hat

    return check_x0_hat(value, name)
