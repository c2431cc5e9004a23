"""The numpy actor equals ``model.predict(obs, deterministic=True)``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch
from stable_baselines3 import A2C, PPO, SAC, TD3

from agents.actors import TOLERANCE, numpy_actor
from agents.policies import as_policy

OBS = np.random.default_rng(1).normal(0.0, 2.0, size=(50, 3)).astype(np.float32)


def _check(model) -> None:
    actor = numpy_actor(model)
    assert actor is not None
    expected, _ = model.predict(OBS, deterministic=True)
    np.testing.assert_allclose(actor(OBS), expected, rtol=0, atol=2 * TOLERANCE)
    one, _ = model.predict(OBS[0], deterministic=True)
    assert actor(OBS[0]).shape == one.shape
    np.testing.assert_allclose(actor(OBS[0]), one, rtol=0, atol=2 * TOLERANCE)


@pytest.mark.parametrize(
    ("cls", "kwargs"),
    [
        (PPO, {}),
        (PPO, {"policy_kwargs": {"activation_fn": torch.nn.ReLU, "net_arch": [16, 8]}}),
        (PPO, {"use_sde": True, "policy_kwargs": {"squash_output": True, "log_std_init": -2}}),
        (A2C, {}),
        (SAC, {}),
        (TD3, {}),
    ],
)
def test_numpy_actor_equals_predict(cls, kwargs) -> None:
    env = gym.make("Pendulum-v1")  # action bounds [-2, 2]: scaling and clipping matter
    model = cls("MlpPolicy", env, seed=0, device="cpu", **kwargs)
    with torch.no_grad():  # move the output layer so the clip/squash is exercised
        for p in model.policy.parameters():
            p.add_(0.3 * torch.randn_like(p))
    _check(model)


def test_unsupported_activation_falls_back_to_predict() -> None:
    env = gym.make("Pendulum-v1")
    model = PPO(
        "MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"activation_fn": torch.nn.ELU}
    )
    assert numpy_actor(model) is None
    adapter = as_policy(model)  # the harness still runs it, through predict
    expected, _ = model.predict(OBS[0], deterministic=True)
    np.testing.assert_array_equal(adapter.act(OBS[0]), expected)


def test_discrete_actions_have_no_numpy_actor() -> None:
    model = PPO("MlpPolicy", gym.make("CartPole-v1"), seed=0, device="cpu")
    assert numpy_actor(model) is None
