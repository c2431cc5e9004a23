"""The torque features of ``RotorFrictionObservedTorqueIntegral-v0``: the encoder
observer's estimated disc torques after the conditional-integration features."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rotor_gym  # noqa: F401  (registers every id)
from agents.envs import TORQUE_ESTIMATOR, policy_env_spec, with_default_estimator
from agents.envs.features import slip_input
from agents.training import make_config
from agents.vector_envs import PolicyVectorEnv
from rotor_gym import DEFAULT_PARAMS

TORQUE_ID = "RotorFrictionObservedTorqueIntegral-v0"
LOAD = 0.03  # N m on the lower disc, constant


def test_the_spec_and_the_default_estimator() -> None:
    spec = policy_env_spec("observer-torque-integral")
    assert (spec.base, spec.features, spec.windup, spec.torques) == (
        "x_hat", "integral", "saturation", True,
    )  # fmt: skip
    assert spec.size() == 8
    assert with_default_estimator(TORQUE_ID, None) == TORQUE_ESTIMATOR
    named = {"estimator": "encoder", "x0_hat": [1.0, 1.0, 1.0]}
    assert with_default_estimator(TORQUE_ID, named) == named  # a named one is kept
    assert with_default_estimator("observer-cond-integral", None) is None
    # the training config writes the default out, so agent.json and the parity target name it
    config = make_config("ppo", TORQUE_ID)
    assert config.observer_kwargs == TORQUE_ESTIMATOR


def test_the_features_are_the_estimated_torques_and_measure_a_load() -> None:
    p = DEFAULT_PARAMS
    env = gym.make(TORQUE_ID, disturbance={"lower": {"kind": "constant", "value": LOAD}})
    obs, _ = env.reset(seed=1, options={"omega_ref": 3.5})
    estimator = env.get_wrapper_attr("estimator")
    np.testing.assert_array_equal(obs[6:], 0.0)  # d^ = 0 at a reset
    u_star = slip_input(p, 3.5)
    for _ in range(1500):  # 15 s of the feed-forward alone (it stick-slips: no feedback)
        d_u, d_l = estimator.disturbance  # the estimate the observation came from
        obs, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
        # the action 0 is the LQI's feed-forward with the torque estimates (12)
        u = np.float32(np.clip((u_star - (d_u + d_l) / p.km) / p.u_max, -1.0, 1.0))
        assert info["u"] == pytest.approx(p.u_max * float(u), rel=1e-6)
    np.testing.assert_array_equal(obs[6:], (estimator.disturbance / p.Tsl).astype(np.float32))
    # the lower-disc torque estimate finds the load through stick and slip
    d_u, d_l = obs[6:] * p.Tsl
    assert abs(d_l - LOAD) < 0.1 * LOAD and abs(d_u) < 0.1 * LOAD
    # without the feed-forward the action is the voltage itself
    raw = gym.make(TORQUE_ID, feedforward=False)
    raw.reset(seed=1)
    assert raw.step(np.zeros(1, dtype=np.float32))[4]["u"] == 0.0


def test_batched_rows_equal_the_single_envs() -> None:
    noise = {"lower": {"kind": "noise", "std": 0.01, "tau": 0.5}}
    n, steps = 3, 120
    vec = PolicyVectorEnv(n, env_id=TORQUE_ID, disturbance=noise)
    singles = [gym.make(TORQUE_ID, disturbance=noise) for _ in range(n)]
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(steps, n, 1)).astype(np.float32)
    v_obs, _ = vec.reset(seed=5)
    s_obs = [e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(v_obs, np.stack(s_obs))
    for k in range(steps):
        v_obs, v_rew, *_ = vec.step(actions[k])
        for i, e in enumerate(singles):
            o, r, *_ = e.step(actions[k, i])
            np.testing.assert_array_equal(v_obs[i], o)
            assert v_rew[i] == pytest.approx(r, abs=1e-12)
    assert np.any(v_obs[:, 6:] != 0.0)


@pytest.mark.parametrize("env_id", [TORQUE_ID, "RotorFrictionObservedResidual-v0"])
@pytest.mark.parametrize("estimator", ["spr", "numdiff"])
def test_an_estimator_without_torques_is_refused(env_id: str, estimator: str) -> None:
    with pytest.raises(ValueError, match="torque features need an estimator of the disc torques"):
        gym.make(env_id, observer_kwargs={"estimator": estimator})
    with pytest.raises(ValueError, match="torque features need an estimator of the disc torques"):
        PolicyVectorEnv(2, env_id=env_id, observer_kwargs={"estimator": estimator})
