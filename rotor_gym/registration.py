"""Every Gymnasium id of the project, registered by ``import rotor_gym``.

Entry points are strings, so registering imports nothing: ``rotor_gym`` never imports
``observers`` or ``agents`` (the arrows stay ``agents -> observers -> rotor_gym``); the
module named by an entry point is imported only when ``gym.make`` builds that id.
"""

from __future__ import annotations

from typing import Any

from gymnasium.envs.registration import register, registry

__all__ = ["ENV_SPECS", "register_envs"]

#: id -> keyword arguments of :func:`gymnasium.register` (one row per id).
ENV_SPECS: dict[str, dict[str, Any]] = {
    "RotorFriction-v0": {
        "entry_point": "rotor_gym.envs.rotor_friction:RotorFrictionEnv",
        "vector_entry_point": "rotor_gym.envs.vector:RotorFrictionVectorEnv",
    },
    "RotorFrictionObserved-v0": {
        "entry_point": "observers.rotor.wrapper:ObservedRotorEnv",
    },
    # the encoder observer in the loop (observers.rotor.encoders; issue 12)
    "RotorFrictionObservedEncoders-v0": {
        "entry_point": "observers.rotor.wrapper:encoder_observed_env",
    },
}


def register_envs() -> None:
    """Register every id of :data:`ENV_SPECS` not yet in Gymnasium's registry."""
    for env_id, spec in ENV_SPECS.items():
        if env_id not in registry:
            # the env truncates itself at its horizon (20 s default): no TimeLimit
            register(id=env_id, max_episode_steps=None, **spec)
