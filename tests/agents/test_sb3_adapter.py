"""agents.SB3VecEnv: any Gymnasium VectorEnv as an SB3 VecEnv, equal to DummyVecEnv."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

import agents
import rotor_gym  # noqa: F401  (registers the ids)
from agents.vec_env import SB3VecEnv, split_info

N = 3
KW = {"horizon": 0.3}  # 30 steps: several truncations in 75 steps


def _roll(venv: Any, steps: int = 75) -> tuple[np.ndarray, list[tuple[Any, ...]]]:
    venv.seed(7)
    first = venv.reset()
    rng = np.random.default_rng(1)
    out = []
    for _ in range(steps):
        a = rng.uniform(-1, 1, (N, 1)).astype(np.float32)
        obs, rew, done, infos = venv.step(a)
        out.append((
            obs.copy(), rew.copy(), done.copy(),
            [i.get("terminal_observation") for i in infos],
            [i["TimeLimit.truncated"] for i in infos],
        ))  # fmt: skip
    return first, out


def _same(ref: tuple[Any, Any], got: tuple[Any, Any]) -> int:
    """Assert equal sequences; return the number of terminal observations."""
    assert np.array_equal(ref[0], got[0])
    n_term = 0
    for (o1, r1, d1, t1, l1), (o2, r2, d2, t2, l2) in zip(ref[1], got[1], strict=True):
        assert o1.dtype == o2.dtype and np.array_equal(o1, o2)
        assert r1.dtype == r2.dtype and np.array_equal(r1, r2)
        assert np.array_equal(d1, d2) and l1 == l2
        for u, v in zip(t1, t2, strict=True):
            assert (u is None) == (v is None)
            if u is not None:
                assert np.array_equal(u, v)
                n_term += 1
    return n_term


CASES = [
    ("RotorFriction-v0", "vector_entry_point", None),  # native, NEXT_STEP
    ("RotorFriction-v0", "sync", "NextStep"),
    ("RotorFriction-v0", "sync", "SameStep"),
    ("RotorFrictionObserved-v0", "sync", "SameStep"),
    ("RotorFrictionState-v0", "vector_entry_point", None),  # batched policy envs
    ("RotorFrictionFrameStack-v0", "vector_entry_point", None),
    ("RotorFrictionObservedIntegral-v0", "vector_entry_point", None),
]


@pytest.mark.parametrize(("env_id", "mode", "autoreset"), CASES)
def test_same_sequence_as_dummy_vec_env(env_id: str, mode: str, autoreset: str | None) -> None:
    ref = _roll(DummyVecEnv([lambda: gym.make(env_id, **KW)] * N))
    vk = {"autoreset_mode": autoreset} if autoreset else None
    venv = gym.make_vec(env_id, num_envs=N, vectorization_mode=mode, vector_kwargs=vk, **KW)
    adapter = SB3VecEnv(venv)
    assert _same(ref, _roll(adapter)) == 2 * N
    adapter.close()


def test_exported_from_agents_and_rejects_non_vector_envs() -> None:
    assert agents.SB3VecEnv is SB3VecEnv
    with pytest.raises(ValueError, match=r"vector_env must be a gymnasium\.vector\.VectorEnv"):
        SB3VecEnv(gym.make("RotorFriction-v0"))  # type: ignore[arg-type]


def test_ppo_and_sac_learn_under_vec_monitor_and_vec_normalize() -> None:
    def make() -> Any:
        v = gym.make_vec("RotorFrictionObservedIntegral-v0", num_envs=2,
                         vectorization_mode="vector_entry_point", horizon=0.2)  # fmt: skip
        return VecNormalize(VecMonitor(SB3VecEnv(v)))

    env = make()
    ppo = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    ppo.learn(64)
    assert ppo.num_timesteps >= 64
    assert len(ppo.ep_info_buffer) >= 2  # VecMonitor saw the truncations (20 steps)
    sac = SAC("MlpPolicy", make(), learning_starts=16, batch_size=16, buffer_size=500,
              train_freq=4, seed=0, device="cpu")  # fmt: skip
    sac.learn(48)
    assert sac.num_timesteps >= 48
    assert np.all(np.isfinite(env.obs_rms.mean))


def test_attribute_access_render_and_close() -> None:
    # sub-env objects (SyncVectorEnv)
    sync = SB3VecEnv(gym.make_vec("RotorFriction-v0", num_envs=2, vectorization_mode="sync"))
    assert sync.get_attr("dt") == [0.01, 0.01]
    sync.set_attr("tag", "a")
    sync.set_attr("tag", "b", indices=[1])
    assert sync.get_attr("tag") == ["a", "b"]
    sync.reset()
    assert len(sync.env_method("reset", seed=1, indices=0)) == 1
    assert sync.env_is_wrapped(Monitor) == [False, False]
    with pytest.raises(AttributeError):
        sync.get_attr("no_such_attribute")
    with pytest.raises(ValueError, match="indices"):
        sync.get_attr("dt", indices=[5])
    sync.close()
    # native vector env: shared attributes and (N,) arrays
    native = SB3VecEnv(
        gym.make_vec("RotorFrictionState-v0", num_envs=3,
                     vectorization_mode="vector_entry_point", render_mode="rgb_array")
    )  # fmt: skip
    native.reset()
    assert native.get_attr("dt") == [0.01] * 3
    w = native.get_attr("omega_ref", indices=[0, 2])
    assert w == [native.vector_env.omega_ref[0], native.vector_env.omega_ref[2]]
    native.set_attr("omega_ref", 3.0, indices=[1])
    assert native.vector_env.omega_ref[1] == 3.0
    with pytest.raises(ValueError, match="indices=None"):
        native.set_attr("shaping", 1.0, indices=[0])
    with pytest.raises(ValueError, match="indices=None"):
        native.env_method("render", indices=[0])
    assert native.env_is_wrapped(Monitor) == [False] * 3
    frame = native.render()
    assert frame is not None and frame.ndim == 3 and frame.dtype == np.uint8
    native.close()


def test_seed_and_options_reach_the_vector_env() -> None:
    venv = gym.make_vec("RotorFrictionState-v0", num_envs=2,
                        vectorization_mode="vector_entry_point")  # fmt: skip
    adapter = SB3VecEnv(venv)
    adapter.seed(3)
    a = adapter.reset()
    adapter.seed(3)
    assert np.array_equal(a, adapter.reset())
    adapter.set_options({"omega_ref": 2.5})
    adapter.reset()
    assert np.array_equal(venv.omega_ref, [2.5, 2.5])
    adapter.set_options([{"omega_ref": 2.0}, {"omega_ref": 3.0}])
    with pytest.raises(ValueError, match="one options dict"):
        adapter.reset()


def test_split_info_honours_masks_and_nesting() -> None:
    info = {
        "a": np.array([1, 2]), "_a": np.array([True, False]),
        "d": {"x": np.array([3, 4]), "_x": np.array([True, True])}, "_d": np.array([True, True]),
        "final_obs": np.array([None, None]), "_final_obs": np.array([False, False]),
    }  # fmt: skip
    assert split_info(info, 2) == [{"a": 1, "d": {"x": 3}}, {"d": {"x": 4}}]


@pytest.mark.slow  # two tiny PPO trainings on the observed env (~10-25 s on 2 shared cores)
def test_training_env_is_batched_and_trains_as_dummy_vec_env() -> None:
    """agents.training's default env (batched + adapter) gives the same PPO weights as
    the DummyVecEnv of single envs, same seed."""
    import torch

    from agents.training import make_config, make_training_env

    cfg = make_config("ppo", "RotorFrictionObservedIntegral-v0",
                      overrides={"n_envs": 2, "env_kwargs": {"horizon": 0.3}})  # fmt: skip
    assert cfg.env_kwargs == {"horizon": 0.3, "reward_width": 0.15}
    assert cfg.shaping == 1.0 and cfg.observer_kwargs == {}  # the full 10-sub-step observer
    params = []
    for batched in (True, False):
        env = make_training_env(cfg, batched=batched)
        assert isinstance(getattr(env, "venv", None), SB3VecEnv) == batched
        model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=2, seed=0,
                    device="cpu")  # fmt: skip
        model.learn(128)
        params.append(torch.nn.utils.parameters_to_vector(model.policy.parameters()))
        assert len(model.ep_info_buffer) >= 2
    assert torch.equal(params[0], params[1])
