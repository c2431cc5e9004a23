"""``RotorFrictionObservedIntegral-v0``: integral-of-error feature and a tiny training."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

from agents.envs import (
    IntegralErrorFeature,
    ObservationScale,
    SetpointFeatures,
    alias_of,
    make_base_env,
    make_policy_env,
    policy_env_id,
)
from agents.evaluation import evaluate
from agents.scenarios import make_suite
from agents.training import load_agent, make_config, train
from rotor_gym import DEFAULT_PARAMS

KEY = "RotorFrictionObservedIntegral-v0"


def _env(horizon: float = 2.0, omega_ref: float = 3.5) -> IntegralErrorFeature:
    env = make_policy_env(
        KEY,
        env_kwargs={"horizon": horizon, "omega_ref": omega_ref},
        observer_kwargs={"substeps": 2, "x0_hat": (0.0, 0.0, 0.0)},
    )
    assert isinstance(env, IntegralErrorFeature)
    return env


def test_key_and_space() -> None:
    assert policy_env_id("observer-integral") == KEY == policy_env_id(KEY)
    assert alias_of(KEY) == "observer-integral"
    with pytest.raises(ValueError, match="unknown policy env"):
        policy_env_id("RotorFriction-v0-observer-integral")
    env = _env()
    assert env.observation_space.shape == (6,)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6,) and obs.dtype == np.float32 and obs[5] == 0.0
    check_env(env, warn=False)


def test_integral_matches_lqi_recursion_and_resets() -> None:
    """Inside the band, z[k+1] = z[k] + dt (x_hat3[k] - w*); z = 0 after every reset."""
    w = 3.5
    env = _env(omega_ref=w)
    scale = ObservationScale(DEFAULT_PARAMS)
    # start near the slip equilibrium so the error stays mostly inside the band
    x_eq = [float(DEFAULT_PARAMS.Tsl / DEFAULT_PARAMS.k_theta), w, w]
    obs, _ = env.reset(seed=1, options={"state": x_eq, "x0_hat": x_eq})
    dt = float(env.unwrapped.dt)
    z = 0.0
    a = np.array([1.99 / DEFAULT_PARAMS.u_max], dtype=np.float32)  # ~ u* at 3.5 rad/s
    moved = False
    for _ in range(50):
        err = float(obs[4]) * scale.speed
        obs, *_ = env.step(a)
        if abs(err) <= env.band:
            z = z + dt * err
            moved = moved or abs(err) > 0.0
        assert float(obs[5]) * scale.twist == pytest.approx(z, abs=1e-5)
    assert moved and obs[5] != 0.0
    obs, _ = env.reset(seed=2)
    assert obs[5] == 0.0 and env.z == 0.0


def test_integral_is_clipped_and_frozen_outside_band() -> None:
    base = make_base_env("state", env_kwargs={"horizon": 5.0, "omega_ref": 3.5})
    env = IntegralErrorFeature(SetpointFeatures(base, DEFAULT_PARAMS), DEFAULT_PARAMS,
                               band=10.0, clip=0.05)  # fmt: skip
    obs, _ = env.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})
    for _ in range(200):  # stuck disc, full negative error, wide band: hits the clip
        obs, *_ = env.step(np.array([0.0], dtype=np.float32))
    assert obs[5] == pytest.approx(-0.05, rel=1e-6)
    narrow = IntegralErrorFeature(SetpointFeatures(base, DEFAULT_PARAMS), DEFAULT_PARAMS)
    obs, _ = narrow.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})
    for _ in range(50):  # error -3.5 rad/s is outside the default band: no wind-up
        obs, *_ = narrow.step(np.array([0.0], dtype=np.float32))
    assert obs[5] == 0.0
    with pytest.raises(ValueError, match="band"):
        IntegralErrorFeature(SetpointFeatures(base, DEFAULT_PARAMS), DEFAULT_PARAMS, band=0.0)
    with pytest.raises(ValueError, match="5 setpoint features"):
        IntegralErrorFeature(base, DEFAULT_PARAMS)


def test_tiny_training_round_trip(tmp_path: Path) -> None:
    cfg = make_config("ppo", KEY)
    assert cfg.env_id == KEY
    tiny = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 2,
            "checkpoint_freq": 128, "eval_freq": 10**9,
            "env_kwargs": {"horizon": 1.0}}  # fmt: skip
    res = train("ppo", KEY, tmp_path / "run", n_timesteps=256, overrides=tiny,
                evaluate_during_training=False, tensorboard=False)  # fmt: skip
    agent = load_agent(tmp_path / "run")
    assert agent.env_id == KEY and agent.name == "PPO (observer-integral)"
    assert agent.model.observation_space.shape == (6,)
    assert agent.meta["num_timesteps"] == res.num_timesteps
    suite = make_suite("tiny", [{"name": "w3.5", "omega_ref": 3.5, "horizon": 1.0,
                                 "t_transient": 0.5}])  # fmt: skip
    ev = evaluate(agent, suite, record=False)
    assert ev.observation == KEY
    assert np.isfinite(ev.aggregate["episode_return"])
