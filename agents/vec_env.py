"""An SB3 ``VecEnv`` over any Gymnasium ``VectorEnv``: :class:`SB3VecEnv`.

Stable-Baselines3 trains only on its own ``VecEnv`` API (auto-reset in the same step,
``terminal_observation`` and ``TimeLimit.truncated`` in a list of per-env info dicts).
:class:`SB3VecEnv` gives that API to a Gymnasium vector env, whatever its autoreset
mode:

* ``SAME_STEP``: the vector env already returns the reset observation; the final one is
  ``info["final_obs"]`` and the final info ``info["final_info"]``;
* ``NEXT_STEP`` (Gymnasium's default, the native rotor vector envs) and ``DISABLED``: the
  sub-envs that finished are reset at once with ``reset(options={"reset_mask": done})``
  (Gymnasium >= 1.1 vector envs and the project's native ones support it), so the next
  step never spends an env-step on a reset.

Over the same seeds it yields the observations, rewards, dones and terminal observations
of SB3's ``DummyVecEnv`` over the single envs (``tests/agents/test_sb3_adapter.py``)::

    envs = gym.make_vec("RotorFrictionObservedIntegral-v0", num_envs=8,
                        vectorization_mode="vector_entry_point")
    model = PPO("MlpPolicy", VecMonitor(SB3VecEnv(envs)))
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv, VectorEnv
from numpy.typing import NDArray

from rotor_gym.extras import requires_extra

with requires_extra("agents.vec_env (the SB3 adapter)"):
    from stable_baselines3.common.env_util import is_wrapped
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn

__all__ = ["SB3VecEnv", "split_info"]

#: Keys of a vector env's info that carry the autoreset's final step (not per-env info).
_FINAL_KEYS = ("final_obs", "_final_obs", "final_info", "_final_info")


def split_info(info: dict[str, Any], num_envs: int) -> list[dict[str, Any]]:
    """Per-env dicts of a Gymnasium vector info (dict of arrays with ``"_key"`` masks).

    A key whose mask ``"_key"`` is False for sub-env ``i`` is left out of ``i``'s dict;
    nested dicts are split the same way; the autoreset's ``final_obs``/``final_info``
    are left out (the adapter turns them into ``terminal_observation``). Entries of 1-D
    numeric arrays become Python scalars (what a single env's info holds), rows of
    higher-dimensional arrays stay arrays.
    """
    out: list[dict[str, Any]] = [{} for _ in range(num_envs)]
    full: dict[int, bool] = {}  # mask.all() per mask object (the native envs share one)
    for key, value in info.items():
        if key in _FINAL_KEYS or (key[:1] == "_" and key[1:] in info):
            continue
        mask = info.get("_" + key)
        if isinstance(value, dict):
            rows: list[Any] = split_info(value, num_envs)
        elif type(value) is np.ndarray and value.ndim == 1 and value.dtype.kind in "biuf":
            rows = value.tolist()  # Python scalars, as a single env's info (and faster)
        else:
            rows = list(value)
        if mask is not None:
            every = full.get(id(mask))
            if every is None:
                every = full[id(mask)] = bool(mask.all())
        if mask is None or every:
            for d, v in zip(out, rows, strict=True):
                d[key] = v
        else:
            for i in np.flatnonzero(mask).tolist():
                out[i][key] = rows[i]
    return out


class SB3VecEnv(VecEnv):
    """Stable-Baselines3 ``VecEnv`` over a Gymnasium ``VectorEnv``.

    Parameters
    ----------
    vector_env : gymnasium.vector.VectorEnv
        Any vector env (``gym.make_vec`` in any mode, a native one, or a vector wrapper).
        Its ``metadata["autoreset_mode"]`` (default ``NEXT_STEP``) says how it resets.

    Attributes
    ----------
    vector_env : VectorEnv
        The wrapped vector env.

    Notes
    -----
    * ``seed(s)`` then ``reset()`` resets sub-env ``i`` with seed ``s + i`` (as
      ``DummyVecEnv``); ``set_options`` must give the same options to every sub-env (a
      vector env takes one options dict).
    * ``get_attr``/``set_attr``/``env_method``/``env_is_wrapped`` reach the sub-env objects
      of ``SyncVectorEnv`` and ``AsyncVectorEnv``. A native vector env has no sub-env
      objects: ``get_attr`` returns row ``i`` of an ``(N, ...)`` array attribute or the
      shared value, ``set_attr`` sets a shared attribute for all sub-envs at once (or rows
      of an array attribute), ``env_method`` calls a method of the vector env once for
      all sub-envs, and ``env_is_wrapped`` is False.
    * ``render()`` shows the vector env's frames (``render_mode="rgb_array"``).
    """

    def __init__(self, vector_env: VectorEnv[Any, Any, Any]) -> None:
        if not isinstance(vector_env, VectorEnv):
            raise ValueError(
                f"vector_env must be a gymnasium.vector.VectorEnv, got {type(vector_env).__name__}"
            )
        self.vector_env = vector_env
        mode = vector_env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self.autoreset_mode = AutoresetMode(mode)
        self._actions: NDArray[Any] | None = None
        super().__init__(
            vector_env.num_envs,
            vector_env.single_observation_space,
            vector_env.single_action_space,
        )
        self._dtype = self.observation_space.dtype

    # ------------------------------------------------------------------ core API
    def reset(self) -> NDArray[Any]:
        """Reset all sub-envs (with the seeds of :meth:`seed` and the options of
        :meth:`set_options`, used once)."""
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options else {}
        if any(o != options for o in self._options):
            raise ValueError("SB3VecEnv.set_options: a vector env takes one options dict")
        venv: Any = self.vector_env  # seeds: one per sub-env (Gymnasium types them as int)
        obs, info = venv.reset(seed=seeds, options=dict(options) or None)
        self.reset_infos = split_info(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return np.asarray(obs, dtype=self._dtype).copy()

    def step_async(self, actions: NDArray[Any]) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async(actions)")
        obs, rewards, terminated, truncated, info = self.vector_env.step(self._actions)
        self._actions = None
        obs = np.array(obs, dtype=self._dtype, copy=True)
        terminated = np.asarray(terminated, dtype=np.bool_)
        truncated = np.asarray(truncated, dtype=np.bool_)
        dones = terminated | truncated
        infos = split_info(info, self.num_envs)
        if dones.any():
            idx = np.flatnonzero(dones)
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                finals = split_info(info.get("final_info", {}), self.num_envs)
                for i in idx.tolist():
                    self.reset_infos[i] = infos[i]
                    infos[i] = finals[i]
                    infos[i]["terminal_observation"] = np.asarray(info["final_obs"][i])
            else:
                for i in idx.tolist():
                    infos[i]["terminal_observation"] = obs[i].copy()
                obs2, rinfo = self.vector_env.reset(options={"reset_mask": dones})
                obs[idx] = np.asarray(obs2, dtype=self._dtype)[idx]
                rsplit = split_info(rinfo, self.num_envs)
                for i in idx.tolist():
                    self.reset_infos[i] = rsplit[i]
        for i in range(self.num_envs):
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, np.asarray(rewards, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.vector_env.close()

    # ------------------------------------------------------------------ rendering
    def get_images(self) -> Sequence[NDArray[Any] | None]:
        if self.render_mode != "rgb_array":
            return [None]
        frames: Any = self.vector_env.render()
        if frames is None:
            return [None]
        return list(frames) if isinstance(frames, (tuple, list)) else [frames]

    # ------------------------------------------------------------------ sub-env access
    def _subenvs(self) -> list[Any] | None:
        env: Any = self.vector_env
        while not isinstance(env, (SyncVectorEnv, AsyncVectorEnv)):
            inner = getattr(env, "env", None)  # a VectorWrapper
            if inner is None:
                return None
            env = inner
        return list(env.envs) if isinstance(env, SyncVectorEnv) else None

    def _async(self) -> AsyncVectorEnv | None:
        env: Any = self.vector_env
        while env is not None and not isinstance(env, AsyncVectorEnv):
            env = getattr(env, "env", None)
        return env

    def _indices(self, indices: int | Iterable[int] | None) -> list[int]:
        idx = list(self._get_indices(indices))
        for i in idx:
            if not (isinstance(i, (int, np.integer)) and 0 <= i < self.num_envs):
                raise ValueError(f"indices must be in [0, {self.num_envs}), got {indices!r}")
        return [int(i) for i in idx]

    def get_attr(self, attr_name: str, indices: int | Iterable[int] | None = None) -> list[Any]:
        """Attribute ``attr_name`` of the sub-envs ``indices``."""
        idx = self._indices(indices)
        if attr_name == "render_mode":
            return [self.vector_env.render_mode] * len(idx)
        subenvs = self._subenvs()
        if subenvs is not None:
            return [subenvs[i].get_wrapper_attr(attr_name) for i in idx]
        aenv = self._async()
        if aenv is not None:
            values = aenv.get_attr(attr_name)
            return [values[i] for i in idx]
        value = getattr(self.vector_env, attr_name)  # AttributeError as for DummyVecEnv
        if isinstance(value, np.ndarray) and value.ndim >= 1 and len(value) == self.num_envs:
            return [value[i] for i in idx]
        return [value] * len(idx)

    def set_attr(
        self, attr_name: str, value: Any, indices: int | Iterable[int] | None = None
    ) -> None:
        """Set ``attr_name`` on the sub-envs ``indices`` (see the class notes)."""
        idx = self._indices(indices)
        subenvs = self._subenvs()
        if subenvs is not None:
            for i in idx:
                subenvs[i].set_wrapper_attr(attr_name, value)
            return
        aenv = self._async()
        if aenv is not None:
            if len(idx) != self.num_envs:
                raise ValueError("set_attr on an AsyncVectorEnv sets every sub-env (indices=None)")
            aenv.set_attr(attr_name, value)
            return
        current = getattr(self.vector_env, attr_name, None)
        if isinstance(current, np.ndarray) and current.ndim >= 1 and len(current) == self.num_envs:
            current[idx] = value
        elif len(idx) == self.num_envs:
            setattr(self.vector_env, attr_name, value)
        else:
            raise ValueError(
                f"{type(self.vector_env).__name__}.{attr_name} is shared by all sub-envs; "
                "set it with indices=None"
            )

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: int | Iterable[int] | None = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call ``method_name`` of the sub-envs ``indices`` (see the class notes)."""
        idx = self._indices(indices)
        subenvs = self._subenvs()
        if subenvs is not None:
            return [
                subenvs[i].get_wrapper_attr(method_name)(*method_args, **method_kwargs)
                for i in idx
            ]
        aenv = self._async()
        if aenv is not None:
            values = aenv.call(method_name, *method_args, **method_kwargs)
            return [values[i] for i in idx]
        if len(idx) != self.num_envs:
            raise ValueError(
                f"{type(self.vector_env).__name__} steps its sub-envs together: "
                "env_method calls the vector env's method once, with indices=None"
            )
        result = getattr(self.vector_env, method_name)(*method_args, **method_kwargs)
        return [result] * len(idx)

    def env_is_wrapped(
        self, wrapper_class: type[Any], indices: int | Iterable[int] | None = None
    ) -> list[bool]:
        """Whether the sub-envs are wrapped in ``wrapper_class`` (False for native ones)."""
        idx = self._indices(indices)
        subenvs = self._subenvs()
        if subenvs is not None:
            return [is_wrapped(subenvs[i], wrapper_class) for i in idx]
        return [False] * len(idx)
