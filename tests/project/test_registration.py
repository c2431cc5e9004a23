"""Every registered id: episode length in the spec (no TimeLimit that could cut a longer
horizon), no reward threshold, the same truncation in every vectorisation mode, and
Gymnasium's vector render convention (one frame per sub-env)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rotor_gym  # noqa: F401  (registers the ids)
from agents.envs.ids import TRAINING_DEFAULTS
from rotor_gym.registration import ENV_SPECS

IDS = list(ENV_SPECS)


def _default_steps(env_id: str) -> int:
    """The episode length of ``gym.make(env_id)``: the plant's 20 s, or a policy id's
    training horizon, at 10 ms."""
    return round(TRAINING_DEFAULTS.get(env_id, {}).get("horizon", 20.0) / 0.01)


def _steps_to_truncation(env: gym.Env, limit: int) -> int:
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    for k in range(1, limit + 1):
        _, _, terminated, truncated, _ = env.step(action)
        assert not terminated
        if truncated:
            return k
    raise AssertionError(f"no truncation within {limit} steps")


def _has_time_limit(env: gym.Env) -> bool:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, gym.wrappers.TimeLimit):
            return True
        env = env.env
    return False


@pytest.mark.parametrize("env_id", IDS)
def test_spec_reports_the_envs_own_episode_length(env_id: str) -> None:
    registered = gym.spec(env_id)
    assert registered.max_episode_steps is None  # else gym.make adds a TimeLimit
    assert registered.reward_threshold is None  # no return means "solved" (registration)
    env = gym.make(env_id)
    assert not _has_time_limit(env)
    assert env.spec is not None and env.spec.max_episode_steps == _default_steps(env_id)
    assert _default_steps(env_id) == (2000 if env_id not in TRAINING_DEFAULTS else 1000)
    assert env.spec.id == env_id
    # a longer horizon or a shorter period is not cut at the default length
    assert gym.make(env_id, horizon=30.0).spec.max_episode_steps == 3000
    assert gym.make(env_id, horizon=10.0, dt=0.005).spec.max_episode_steps == 2000
    short = gym.make(env_id, horizon=0.3)
    assert short.spec.max_episode_steps == 30 == _steps_to_truncation(short, 100)


@pytest.mark.parametrize("env_id", ["RotorFriction-v0", "RotorFrictionObservedIntegral-v0"])
def test_a_time_limit_from_the_spec_agrees_with_the_envs_truncation(env_id: str) -> None:
    env = gym.make(env_id, horizon=0.25)
    remade = gym.make(env.spec)  # the spec's max_episode_steps becomes a TimeLimit
    assert _has_time_limit(remade) and remade.spec.max_episode_steps == 25
    remade.reset(seed=0)
    a = np.zeros(remade.action_space.shape, dtype=np.float32)
    for k in range(1, 26):
        *_, truncated, _ = remade.step(a)
        base = remade.unwrapped
        assert truncated == (k == 25) == (base.max_steps <= k)  # the env truncates too
    # a TimeLimit asked for explicitly reports its own length and cuts there
    capped = gym.make(env_id, horizon=0.25, max_episode_steps=10)
    assert capped.spec.max_episode_steps == 10 == _steps_to_truncation(capped, 30)


@pytest.mark.parametrize("env_id", IDS)
def test_vector_entry_point_reports_and_truncates_at_the_same_length(env_id: str) -> None:
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point",
                        horizon=0.2)  # fmt: skip
    assert venv.spec.max_episode_steps == 20
    venv.reset(seed=0)
    a = np.zeros(venv.action_space.shape, dtype=np.float32)
    for k in range(1, 21):
        *_, truncated, _ = venv.step(a)
        assert truncated.tolist() == [k == 20] * 2
    venv.close()
    assert gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point",
                        horizon=30.0).spec.max_episode_steps == 3000  # fmt: skip


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_sync_and_async_sub_envs_truncate_at_their_spec_length(mode: str) -> None:
    venv = gym.make_vec("RotorFriction-v0", num_envs=2, vectorization_mode=mode, horizon=0.2)
    lengths = venv.get_attr("spec")
    assert [s.max_episode_steps for s in lengths] == [20, 20]
    venv.reset(seed=0)
    a = np.zeros(venv.action_space.shape, dtype=np.float32)
    for k in range(1, 21):
        *_, truncated, _ = venv.step(a)
        assert truncated.tolist() == [k == 20] * 2
    venv.close()


@pytest.mark.parametrize(
    "env_id", ["RotorFriction-v0", "RotorFrictionObserved-v0", "RotorFrictionState-v0"]
)
def test_vector_render_gives_one_frame_per_sub_env(env_id: str) -> None:
    """Gymnasium's ``VectorEnv.render``: a tuple of ``num_envs`` frames; frame ``i`` is the
    single env's frame reset with seed ``s + i`` (the same state and traces)."""
    pytest.importorskip("pygame")
    n = 3
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        render_mode="rgb_array")  # fmt: skip
    venv.reset(seed=5)
    a = np.array([[0.1], [0.5], [0.9]], dtype=np.float32)
    for _ in range(3):
        venv.step(a)
    frames = venv.render()
    assert isinstance(frames, tuple) and len(frames) == n
    assert all(f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3 for f in frames)
    assert not np.array_equal(frames[0], frames[2])  # different states, different frames
    if env_id == "RotorFriction-v0":
        for i in range(n):
            single = gym.make(env_id, render_mode="rgb_array")
            single.reset(seed=5 + i)
            for _ in range(3):
                single.step(a[i])
            assert np.array_equal(single.render(), frames[i])
            single.close()
    venv.close()
