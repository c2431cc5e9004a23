"""The vocabulary of what an RL policy observes: the registered policy env ids.

Each id of :data:`POLICY_ENVS` is registered by ``import rotor_gym`` (string entry
points :func:`agents.envs.policy_env` and :class:`agents.vector_envs.PolicyVectorEnv`)
and is the one name of what a policy sees: ``gym.make(id)``, RL-Zoo's ``--env id``, the
hyperparameter files, training configs, saved agents (``agent.json``'s ``env_id``) and
the evaluation harness (``evaluate(..., env_id=...)``) all name it. :data:`ALIASES` gives
each id a short name, accepted wherever an id is (:func:`policy_env_id`) and used in
display labels (:func:`alias_of`).

``RotorFrictionObservedTracking-v0`` (alias ``observer``)
    The SPR observer's estimate ``x_hat`` (:class:`observers.ObserverWrapper`), plus the
    set-point. The realistic case: only ``y = x1`` is measured.
``RotorFrictionObservedIntegral-v0`` (alias ``observer-integral``)
    The same features plus the integral of the estimated speed error
    ``z = sum dt (x_hat3 - omega_ref)`` (:class:`~agents.envs.features.IntegralErrorFeature`):
    the same information, with the memory an integral controller has, so that a
    memoryless policy can remove a steady offset. Anti-windup by a band: ``z``
    integrates only while ``|x_hat3 - omega_ref|`` is within 0.45 rad/s (5 % of the speed
    scale), so a start from rest leaves it near zero; a policy whose proportional part
    leaves the disc farther off has a frozen ``z`` and stays there.
``RotorFrictionObservedCondIntegral-v0`` (alias ``observer-cond-integral``)
    The same features with the LQI's anti-windup, conditional integration: ``z``
    integrates at any error and holds only while the voltage saturates
    (:func:`~agents.envs.features.integrate_speed_error`), so the integral keeps acting
    at any offset. A task of its own rather than a new version of the integral id: which
    anti-windup learns better depends on the estimate and the plant (``docs/agents.md``).
``RotorFrictionObservedTorqueIntegral-v0`` (alias ``observer-torque-integral``)
    The conditional-integration features plus the estimated disturbance torques on the
    two discs, ``(d_u, d_l) / Tsl`` (:class:`~agents.envs.features.TorqueFeatures`), from
    an estimator that estimates them: by default the encoder observer
    (:class:`observers.rotor.encoders.EncoderObserver`) with a faster torque estimate
    (:data:`TORQUE_ESTIMATOR`); the feed-forward undoes them as well (action 0 is
    ``u*(omega_ref) - (d_u + d_l) / km``). The task of a policy that rejects unknown
    loads: the torques tell it what the integral learns only slowly.
``RotorFrictionObservedResidual-v0`` (alias ``observer-residual``)
    The torque id's features, and an action that corrects the LQI's
    (:mod:`agents.envs.residual`): action 0 is the LQI on ``x_hat`` with the estimated
    torques fed forward, redesigned at every reset for the set-point. The policy starts
    from the baseline and learns what the linear design misses (residual policy
    learning).
``RotorFrictionFrameStack-v0`` (alias ``framestack``)
    The last ``n_frames`` raw measurements ``y`` and the previous actions, plus the
    set-point: no observer; the policy must infer the speeds itself.
``RotorFrictionState-v0`` (alias ``state``)
    The true state from ``info["state"]`` plus the set-point: an upper bound, not
    implementable on the hardware.

The ids that know the model (``x_hat`` and ``state``) act around the set-point's
steady-state input (``feedforward=True``, :class:`~agents.envs.features.SetpointFeedforward`:
action 0 is the LQI's feed-forward ``u*(omega_ref)``); ``feedforward=False`` makes the
action the normalised voltage itself. The frame-stack id knows no model and acts on the
voltage.

Every id is registered with the settings it trains with (:data:`TRAINING_DEFAULTS`, the
``env_kwargs`` of the shipped hyperparameter files): 10 s episodes (1000 steps), a new
set-point ``omega_ref ~ U(1.5, 6.5)`` at each reset, and a reward of two parts:

* the **benchmark's reward** ``exp(-0.5 ((x3 - omega_ref) / reward_width)^2)`` (minus
  the plant's effort term), returned in ``info["env_reward"]``; the evaluation harness
  (:func:`agents.evaluate`) always scores its scenarios with the plant's own reward;
* the **training-only shaping** ``-shaping |x3 - omega_ref| / speed``
  (:class:`~agents.envs.features.TrackingShaping`, zero on target), which gives a
  gradient away from the set-point, where the Gaussian is flat.

``gym.make(id, shaping=0.0, horizon=20.0, reward_width=1.0)`` gives the plant's own
reward and episode, as :func:`agents.evaluate` uses it.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = [
    "ALIASES",
    "BASE_ENV_ID",
    "POLICY_ENVS",
    "TORQUE_ESTIMATOR",
    "TRAINING_DEFAULTS",
    "PolicyEnvSpec",
    "alias_of",
    "base_observation",
    "policy_env_id",
    "policy_env_spec",
]

#: The plant every policy env wraps.
BASE_ENV_ID = "RotorFriction-v0"


class PolicyEnvSpec(NamedTuple):
    """What the policy env of an id is made of."""

    #: Base observation (:data:`agents.policies.OBSERVATIONS`): ``"x_hat"`` (an estimator
    #: in the loop), ``"y"`` (the raw measurement) or ``"state"`` (the true state).
    base: str
    #: Policy features over it: ``"setpoint"`` (:class:`~agents.envs.features.SetpointFeatures`),
    #: ``"integral"`` (those plus :class:`~agents.envs.features.IntegralErrorFeature`) or
    #: ``"framestack"`` (:class:`~agents.envs.features.FrameStackFeatures`).
    features: str
    #: Whether the action is a correction around the set-point's steady-state input
    #: (:class:`~agents.envs.features.SetpointFeedforward`) by default.
    feedforward: bool = False
    #: Anti-windup of the ``"integral"`` features
    #: (:data:`~agents.envs.features.WINDUP_MODES`): ``"band"`` or ``"saturation"``.
    windup: str = "band"
    #: Whether the estimated disc torques ``(d_u, d_l)`` follow the features
    #: (:class:`~agents.envs.features.TorqueFeatures`); the id then needs an estimator
    #: that estimates them, :data:`TORQUE_ESTIMATOR` unless ``observer_kwargs`` names one.
    torques: bool = False
    #: Whether the action is a correction on the LQI's (:mod:`agents.envs.residual`):
    #: with the feed-forward on, action 0 is the LQI on ``x_hat`` (with the torques fed
    #: forward when :attr:`torques` is set) instead of the feed-forward alone.
    residual: bool = False

    def size(self, n_frames: int = 8) -> int:
        """Length of the policy observation: 5 set-point features, one more with the
        integral, two more with the torques; ``2 n_frames + 1`` for the frame stack."""
        if self.features == "framestack":
            return 2 * int(n_frames) + 1
        return 5 + (self.features == "integral") + 2 * self.torques


#: The estimator of an id with torque features when ``observer_kwargs`` names none: the
#: encoder observer, its torque drift ten times the default
#: (:data:`observers.rotor.encoders.ENCODER_TUNING`). The default's torque estimate lags
#: a noise torque of 0.5 s correlation time; this one follows it and is still stick-slip
#: free on 2000-count encoders (docs/agents.md, "Torque features").
TORQUE_ESTIMATOR: dict[str, object] = {
    "estimator": "encoder",
    "estimator_options": {"tuning": {"torque_drift": 1.0}},
}


#: Registered id of every policy env -> what it observes.
POLICY_ENVS: dict[str, PolicyEnvSpec] = {
    "RotorFrictionObservedTracking-v0": PolicyEnvSpec("x_hat", "setpoint", True),
    "RotorFrictionObservedIntegral-v0": PolicyEnvSpec("x_hat", "integral", True),
    "RotorFrictionObservedCondIntegral-v0": PolicyEnvSpec("x_hat", "integral", True, "saturation"),
    "RotorFrictionObservedTorqueIntegral-v0": PolicyEnvSpec(
        "x_hat", "integral", True, "saturation", torques=True
    ),
    "RotorFrictionObservedResidual-v0": PolicyEnvSpec(
        "x_hat", "integral", True, "saturation", torques=True, residual=True
    ),
    "RotorFrictionFrameStack-v0": PolicyEnvSpec("y", "framestack", False),
    "RotorFrictionState-v0": PolicyEnvSpec("state", "setpoint", True),
}

#: Registered id -> the keyword arguments it trains with, its defaults in ``gym.make`` and
#: ``gym.make_vec`` (a test keeps them equal to the hyperparameter files' ``env_kwargs``).
#: The integral policy's Gaussian is sharper: with reward_width 0.5 it is flat within
#: ~0.05 rad/s of the set-point, so a small offset costs almost nothing.
TRAINING_DEFAULTS: dict[str, dict[str, float]] = {
    "RotorFrictionObservedTracking-v0": {"horizon": 10.0, "reward_width": 0.5, "shaping": 1.0},
    "RotorFrictionObservedIntegral-v0": {"horizon": 10.0, "reward_width": 0.15, "shaping": 1.0},
    "RotorFrictionObservedCondIntegral-v0": {
        "horizon": 10.0,
        "reward_width": 0.15,
        "shaping": 1.0,
    },
    "RotorFrictionObservedTorqueIntegral-v0": {
        "horizon": 10.0,
        "reward_width": 0.15,
        "shaping": 1.0,
    },
    "RotorFrictionObservedResidual-v0": {
        "horizon": 10.0,
        "reward_width": 0.05,
        "shaping": 1.0,
    },
    "RotorFrictionFrameStack-v0": {"horizon": 10.0, "reward_width": 0.5, "shaping": 1.0},
    "RotorFrictionState-v0": {"horizon": 10.0, "reward_width": 0.5, "shaping": 1.0},
}

#: Short alias -> registered id (the only other names of a policy env).
ALIASES: dict[str, str] = {
    "observer": "RotorFrictionObservedTracking-v0",
    "observer-integral": "RotorFrictionObservedIntegral-v0",
    "observer-cond-integral": "RotorFrictionObservedCondIntegral-v0",
    "observer-torque-integral": "RotorFrictionObservedTorqueIntegral-v0",
    "observer-residual": "RotorFrictionObservedResidual-v0",
    "framestack": "RotorFrictionFrameStack-v0",
    "state": "RotorFrictionState-v0",
}
_ALIAS_OF = {env_id: alias for alias, env_id in ALIASES.items()}


def policy_env_id(name: str) -> str:
    """The registered id of a policy env named by its id or its alias.

    ``"observer"`` -> ``"RotorFrictionObservedTracking-v0"``; an id is returned as is.

    Raises
    ------
    ValueError
        If ``name`` is neither.
    """
    if isinstance(name, str):
        if name in POLICY_ENVS:
            return name
        if name in ALIASES:
            return ALIASES[name]
    raise ValueError(
        f"unknown policy env {name!r}; expected one of {list(POLICY_ENVS)} "
        f"(or an alias {list(ALIASES)})"
    )


def policy_env_spec(name: str) -> PolicyEnvSpec:
    """:class:`PolicyEnvSpec` of a policy env (id or alias, :func:`policy_env_id`)."""
    return POLICY_ENVS[policy_env_id(name)]


def base_observation(name: str) -> str:
    """What the base env of a policy env observes: ``"x_hat"``, ``"y"`` or ``"state"``."""
    return policy_env_spec(name).base


def alias_of(name: str) -> str:
    """The short alias of a policy env (id or alias), e.g. for display labels."""
    return _ALIAS_OF[policy_env_id(name)]
