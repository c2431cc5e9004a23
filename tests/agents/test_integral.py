"""``RotorFrictionObservedIntegral-v0``/``-v1``: integral-of-error feature, its anti-windup
and a tiny training."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

from agents.envs import (
    POLICY_ENVS,
    IntegralErrorFeature,
    ObservationScale,
    SetpointFeatures,
    alias_of,
    make_base_env,
    make_policy_env,
    policy_env_id,
)
from agents.envs.features import WINDUP_MODES, integrate_speed_error
from agents.evaluation import evaluate
from agents.scenarios import make_suite
from agents.training import load_agent, make_config, train
from rotor_gym import DEFAULT_PARAMS

KEY = "RotorFrictionObservedIntegral-v0"
KEY_COND = "RotorFrictionObservedCondIntegral-v0"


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


def test_cond_integral_differs_only_in_the_anti_windup() -> None:
    assert POLICY_ENVS[KEY]._replace(windup="saturation") == POLICY_ENVS[KEY_COND]
    assert (POLICY_ENVS[KEY].windup, POLICY_ENVS[KEY_COND].windup) == WINDUP_MODES
    assert policy_env_id("observer-cond-integral") == KEY_COND
    env = make_policy_env(KEY_COND, observer_kwargs={"substeps": 2})
    assert isinstance(env, IntegralErrorFeature) and env.windup == "saturation"
    check_env(env, warn=False)


def _state_feature(windup: str, clip: float = 5.0) -> IntegralErrorFeature:
    base = make_base_env("state", env_kwargs={"horizon": 5.0, "omega_ref": 3.5})
    return IntegralErrorFeature(
        SetpointFeatures(base, DEFAULT_PARAMS), DEFAULT_PARAMS, clip=clip, windup=windup
    )


def test_saturation_windup_integrates_any_offset_and_holds_at_the_bound() -> None:
    """v1: the stuck disc's error (-3.5 rad/s, far outside v0's band) is integrated while
    the voltage is inside the bounds, and held while it saturates, at either bound."""
    scale = ObservationScale(DEFAULT_PARAMS)
    env = _state_feature("saturation")
    obs, _ = env.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})
    dt = float(env.unwrapped.dt)
    z = 0.0
    for _ in range(20):  # 0 V: the disc stays stuck, err = -3.5 exactly
        err = float(obs[4]) * scale.speed
        obs, _, _, _, info = env.step(np.array([0.0], dtype=np.float32))
        assert info["u"] == 0.0
        z += dt * err
        assert float(obs[5]) * scale.twist == pytest.approx(z, rel=1e-6)
    assert z == pytest.approx(-20 * dt * 3.5, rel=1e-6)
    for a in (1.0, -1.0, 2.0):  # saturated: held (the action is clipped to the bound)
        held = float(obs[5])
        obs, *_ = env.step(np.array([a], dtype=np.float32))
        assert float(obs[5]) == held
    obs, _ = env.reset(seed=1)
    assert obs[5] == 0.0 and env.z == 0.0
    clipped = _state_feature("saturation", clip=0.05)
    obs, _ = clipped.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})
    for _ in range(200):
        obs, *_ = clipped.step(np.array([0.0], dtype=np.float32))
    assert obs[5] == pytest.approx(-0.05, rel=1e-6)
    with pytest.raises(ValueError, match="windup"):
        _state_feature("leaky")


@pytest.mark.parametrize("windup", WINDUP_MODES)
def test_integral_step_is_elementwise(windup: str) -> None:
    """The batched envs' arrays give, row for row, the single env's scalars."""
    rng = np.random.default_rng(3)
    z, err = rng.normal(size=64), rng.normal(scale=2.0, size=64)
    u = rng.uniform(-6.0, 6.0, size=64)
    kw = {"dt": 0.01, "z_max": 1.5, "windup": windup, "band": 0.45, "u_max": 5.0}
    rows = integrate_speed_error(z, err, u, **kw)
    one = [float(integrate_speed_error(float(a), float(b), float(c), **kw))
           for a, b, c in zip(z, err, u, strict=True)]  # fmt: skip
    np.testing.assert_array_equal(rows, one)
    held = (np.abs(err) > 0.45) if windup == "band" else (np.abs(u) >= 5.0)
    np.testing.assert_array_equal(rows[held], z[held])
    np.testing.assert_array_equal(rows[~held], np.clip(z + 0.01 * err, -1.5, 1.5)[~held])
    with pytest.raises(ValueError, match="windup"):
        integrate_speed_error(0.0, 0.0, 0.0, **{**kw, "windup": "none"})


@pytest.mark.parametrize("key", [KEY, KEY_COND])
def test_tiny_training_round_trip(tmp_path: Path, key: str) -> None:
    cfg = make_config("ppo", key)
    assert cfg.env_id == key
    tiny = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 2,
            "checkpoint_freq": 128, "eval_freq": 10**9,
            "env_kwargs": {"horizon": 1.0}}  # fmt: skip
    res = train("ppo", key, tmp_path / "run", n_timesteps=256, overrides=tiny,
                evaluate_during_training=False, tensorboard=False)  # fmt: skip
    agent = load_agent(tmp_path / "run")
    assert agent.env_id == key and agent.name == f"PPO ({alias_of(key)})"
    assert agent.model.observation_space.shape == (6,)
    assert agent.meta["num_timesteps"] == res.num_timesteps
    suite = make_suite("tiny", [{"name": "w3.5", "omega_ref": 3.5, "horizon": 1.0,
                                 "t_transient": 0.5}])  # fmt: skip
    ev = evaluate(agent, suite, record=False)
    assert ev.observation == key
    assert np.isfinite(ev.aggregate["episode_return"])
