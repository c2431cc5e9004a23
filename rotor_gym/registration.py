"""Every Gymnasium id of the project, registered by ``import rotor_gym``.

Entry points are strings, so registering imports nothing: ``rotor_gym`` never imports
``observers`` or ``agents`` (the arrows stay ``agents -> observers -> rotor_gym``); the
module named by an entry point is imported only when ``gym.make`` builds that id.

Episode length. Every env truncates itself after ``round(horizon / dt)`` steps (2000 at
the plant's defaults, 20 s at 10 ms; 1000 for the policy ids, whose defaults are their
10 s training episodes), and ``horizon`` and ``dt`` are ``gym.make`` arguments. The
spec that ``gym.make`` / ``gym.make_vec`` puts on the env reports that length,
``env.spec.max_episode_steps`` (:class:`rotor_gym.envs.episode_spec.EpisodeSpec`), also
for ``horizon=30.0`` (3000). The registry's own ``max_episode_steps`` stays ``None``
(:data:`REGISTERED_MAX_EPISODE_STEPS`): Gymnasium turns a registered value into a
``TimeLimit`` around every ``gym.make`` (and a ``max_episode_steps`` argument of the
vector entry point), which would cut a longer ``horizon`` or a shorter ``dt`` at the
default length. ``gym.make(id, max_episode_steps=n)`` still adds a ``TimeLimit(n)``.

Reward threshold. ``reward_threshold`` is ``None`` for every id
(:data:`REWARD_THRESHOLD`), as for Gymnasium's ``Pendulum-v1``: the return is a sum of
``exp(-((x3 - omega_ref)/reward_width)^2/2) - effort_weight a^2`` over the episode, so
it scales with ``horizon / dt`` and depends on ``reward_width``, ``effort_weight``,
``omega_ref`` and the start state, all arguments of every id (the policy ids add a
training-only shaping term, on by default): no single number means "solved" across them.
The project
measures success by the harness' stick-slip metrics (stuck fraction, tracking RMS,
settled) on versioned scenario suites (``agents.evaluate``).
"""

from __future__ import annotations

import sys
from typing import Any

from gymnasium.envs.registration import register, registry

__all__ = ["ENV_SPECS", "REGISTERED_MAX_EPISODE_STEPS", "REWARD_THRESHOLD", "register_envs"]

#: ``max_episode_steps`` of every registered spec: ``None``, so that ``gym.make`` adds no
#: ``TimeLimit`` that could cut a longer ``horizon`` (module docstring); the env's
#: ``spec.max_episode_steps`` is its own ``round(horizon / dt)``.
REGISTERED_MAX_EPISODE_STEPS: None = None
#: ``reward_threshold`` of every registered spec: ``None``, no return means "solved"
#: independently of the arguments (module docstring).
REWARD_THRESHOLD: None = None

#: id -> keyword arguments of :func:`gymnasium.register` (one row per id).
ENV_SPECS: dict[str, dict[str, Any]] = {
    "RotorFriction-v0": {
        "entry_point": "rotor_gym.envs.rotor_friction:RotorFrictionEnv",
        "vector_entry_point": "rotor_gym.envs.vector:RotorFrictionVectorEnv",
    },
    "RotorFrictionObserved-v0": {
        "entry_point": "observers.rotor.wrapper:ObservedRotorEnv",
        "vector_entry_point": "observers.rotor.observed_vector:ObservedRotorVectorEnv",
    },
    # the encoder observer in the loop (observers.rotor.encoders)
    "RotorFrictionObservedEncoders-v0": {
        "entry_point": "observers.rotor.wrapper:encoder_observed_env",
        "vector_entry_point": "observers.rotor.encoders_vector:EncoderObservedVectorEnv",
    },
    # the envs an RL policy sees (agents.envs.POLICY_ENVS): scaled features, a new
    # set-point at every reset; their factories import neither torch nor SB3
    "RotorFrictionObservedTracking-v0": {
        "entry_point": "agents.envs:policy_env",
        "vector_entry_point": "agents.vector_envs:PolicyVectorEnv",
        "kwargs": {"env_id": "RotorFrictionObservedTracking-v0"},
    },
    "RotorFrictionObservedIntegral-v0": {
        "entry_point": "agents.envs:policy_env",
        "vector_entry_point": "agents.vector_envs:PolicyVectorEnv",
        "kwargs": {"env_id": "RotorFrictionObservedIntegral-v0"},
    },
    "RotorFrictionObservedCondIntegral-v0": {
        "entry_point": "agents.envs:policy_env",
        "vector_entry_point": "agents.vector_envs:PolicyVectorEnv",
        "kwargs": {"env_id": "RotorFrictionObservedCondIntegral-v0"},
    },
    "RotorFrictionObservedTorqueIntegral-v0": {
        "entry_point": "agents.envs:policy_env",
        "vector_entry_point": "agents.vector_envs:PolicyVectorEnv",
        "kwargs": {"env_id": "RotorFrictionObservedTorqueIntegral-v0"},
    },
    "RotorFrictionObservedResidual-v0": {
        "entry_point": "agents.envs:policy_env",
        "vector_entry_point": "agents.vector_envs:PolicyVectorEnv",
        "kwargs": {"env_id": "RotorFrictionObservedResidual-v0"},
    },
    "RotorFrictionFrameStack-v0": {
        "entry_point": "agents.envs:policy_env",
        "vector_entry_point": "agents.vector_envs:PolicyVectorEnv",
        "kwargs": {"env_id": "RotorFrictionFrameStack-v0"},
    },
    "RotorFrictionState-v0": {
        "entry_point": "agents.envs:policy_env",
        "vector_entry_point": "agents.vector_envs:PolicyVectorEnv",
        "kwargs": {"env_id": "RotorFrictionState-v0"},
    },
}


def register_envs() -> None:
    """Register every id of :data:`ENV_SPECS` not yet in Gymnasium's registry."""
    for env_id, spec in ENV_SPECS.items():
        if env_id not in registry:
            # the env truncates itself at its horizon (20 s default) and reports it in
            # env.spec.max_episode_steps: no TimeLimit (module docstring)
            register(
                id=env_id,
                max_episode_steps=REGISTERED_MAX_EPISODE_STEPS,
                reward_threshold=REWARD_THRESHOLD,
                **spec,
            )
    _preload_in_forkserver()


def _preload_in_forkserver() -> None:
    """Let forkserver workers import ``rotor_gym`` before they unpickle an env factory.

    SB3's ``SubprocVecEnv`` starts its workers by forkserver where available; the server
    imports only ``__main__``, which is nothing for ``python -c`` or a notebook, so
    ``gym.make("<id>")`` in a worker would not find the ids. Adding ``rotor_gym`` to the
    server's preload list (once, before the server starts) registers them there too.
    """
    if sys.platform == "win32":  # no forkserver
        return
    import multiprocessing
    import multiprocessing.forkserver as forkserver

    current = list(getattr(forkserver._forkserver, "_preload_modules", ["__main__"]))
    if "rotor_gym" not in current:
        multiprocessing.set_forkserver_preload([*current, "rotor_gym"])
