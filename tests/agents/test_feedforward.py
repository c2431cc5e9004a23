"""The set-point feed-forward of the policy envs: the LQI's steady-state input."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rotor_gym  # noqa: F401
from agents.baselines import slip_equilibrium
from agents.envs import POLICY_ENVS
from agents.envs.features import SetpointFeedforward, feedforward_action
from rotor_gym import RotorParams
from rotor_gym.simulation import simulate

P = RotorParams()


@settings(max_examples=40, deadline=None)
@given(st.floats(0.05, 9.0))
def test_feedforward_is_the_slip_equilibrium_input(w: float) -> None:
    assert feedforward_action(P, w) == pytest.approx(slip_equilibrium(P, w).u / P.u_max, rel=1e-12)
    arr = feedforward_action(P, np.array([w, w]))
    np.testing.assert_allclose(arr, feedforward_action(P, w), rtol=1e-15)


def test_the_feedforward_holds_the_slip_equilibrium_in_the_exact_plant() -> None:
    """From x* at a set-point on the rising branch, u* keeps both discs at omega_ref."""
    w = 6.0
    eq = slip_equilibrium(P, w)
    X = simulate(eq.x, np.full(500, feedforward_action(P, w) * P.u_max), 0.01)
    assert np.abs(X[:, 2] - w).max() < 1e-6 and np.abs(X[:, 1] - w).max() < 1e-6


def test_action_zero_is_the_feedforward_and_false_restores_the_voltage() -> None:
    env = gym.make("RotorFrictionObservedIntegral-v0", randomize=None, omega_ref=3.5)
    assert any(isinstance(e, SetpointFeedforward) for e in _stack(env))
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert info["u"] == pytest.approx(slip_equilibrium(P, 3.5).u, rel=1e-6)
    raw = gym.make("RotorFrictionObservedIntegral-v0", randomize=None, omega_ref=3.5,
                   feedforward=False)  # fmt: skip
    assert not any(isinstance(e, SetpointFeedforward) for e in _stack(raw))
    raw.reset(seed=0)
    assert raw.step(np.zeros(1, dtype=np.float32))[4]["u"] == 0.0
    with pytest.raises(ValueError, match="feedforward must be"):
        gym.make("RotorFrictionObservedIntegral-v0", feedforward="yes")


def test_which_ids_act_around_the_feedforward() -> None:
    assert {k: v.feedforward for k, v in POLICY_ENVS.items()} == {
        "RotorFrictionObservedTracking-v0": True,
        "RotorFrictionObservedIntegral-v0": True,
        "RotorFrictionObservedCondIntegral-v0": True,
        "RotorFrictionObservedTorqueIntegral-v0": True,
        "RotorFrictionObservedResidual-v0": True,  # on the LQI (test_residual.py)
        "RotorFrictionFrameStack-v0": False,  # the model-free policy knows no model
        "RotorFrictionState-v0": True,
    }


def test_vector_env_applies_the_same_feedforward() -> None:
    vec = gym.make_vec("RotorFrictionObservedIntegral-v0", num_envs=3,
                       vectorization_mode="vector_entry_point")  # fmt: skip
    vec.reset(seed=4)
    w = vec.omega_ref.copy()
    _, _, _, _, info = vec.step(np.zeros((3, 1), dtype=np.float32))
    np.testing.assert_allclose(info["u"], feedforward_action(P, w) * P.u_max, rtol=1e-6)
    vec.close()


def test_agents_record_their_feedforward(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from agents.artifacts import Agent, load_agent

    env = gym.make("RotorFrictionObservedIntegral-v0")
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, device="cpu")
    Agent(model, "RotorFrictionObservedIntegral-v0", 8, {"algo": "ppo"}, True).save(tmp_path)
    assert load_agent(tmp_path).feedforward is True
    meta = json.loads((tmp_path / "agent.json").read_text())
    del meta["feedforward"]  # agents trained on the raw voltage have none
    (tmp_path / "agent.json").write_text(json.dumps(meta))
    assert load_agent(tmp_path).feedforward is False
    meta["feedforward"] = 1
    (tmp_path / "agent.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="feedforward"):
        load_agent(tmp_path)


def _stack(env):
    while True:
        yield env
        if not hasattr(env, "env"):
            return
        env = env.env
