"""``env.spec.max_episode_steps`` from the env's own episode length: :class:`EpisodeSpec`.

Every env of the project truncates itself after ``max_steps = round(horizon / dt)``
steps, and ``horizon`` and ``dt`` are keyword arguments of ``gym.make``. A
``max_episode_steps`` in the registry would not follow them: Gymnasium's ``make`` wraps
every env of a spec with ``max_episode_steps=N`` in ``TimeLimit(N)`` (and passes ``N`` to
a vector entry point), which would cut ``gym.make(id, horizon=30.0)`` at the default
length.
So the ids are registered without it (``rotor_gym.registration``), no ``TimeLimit`` is
added, and the spec that ``gym.make`` sets on the env reports the env's own length
instead: ``gym.make("RotorFriction-v0").spec.max_episode_steps == 2000``,
``gym.make(id, horizon=30.0).spec.max_episode_steps == 3000``, and ``gym.make(env.spec)``
rebuilds an env with a ``TimeLimit`` that agrees with its own truncation. A
``TimeLimit`` the caller asks for (``gym.make(id, max_episode_steps=n)``) reports its
own ``n`` (the episode then ends at the smaller of the two).
"""

from __future__ import annotations

import dataclasses

from gymnasium.envs.registration import EnvSpec

__all__ = ["EpisodeSpec"]


class EpisodeSpec:
    """Mixin of an env (or vector env) with an episode length ``max_steps``: its ``spec``
    (set by ``gym.make`` / ``gym.make_vec``) reports ``max_episode_steps = max_steps``
    where the spec leaves it unset (see the module docstring)."""

    max_steps: int

    @property
    def spec(self) -> EnvSpec | None:
        """The spec ``gym.make`` set, with ``max_episode_steps`` the env's own episode
        length when the spec has none."""
        spec: EnvSpec | None = self.__dict__.get("_episode_spec")
        if spec is None or spec.max_episode_steps is not None:
            return spec
        return dataclasses.replace(spec, max_episode_steps=int(self.max_steps))

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        self.__dict__["_episode_spec"] = value
