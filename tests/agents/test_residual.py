"""``RotorFrictionObservedResidual-v0``: the action corrects the LQI's
(:mod:`agents.envs.residual`)."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

import rotor_gym  # noqa: F401  (registers every id)
from agents.baselines import LQIController
from agents.envs import TORQUE_ESTIMATOR, policy_env_spec, with_default_estimator
from agents.envs.residual import RESIDUAL_LQI_Q, RESIDUAL_LQI_R
from agents.policies import ScenarioContext
from agents.training import make_config
from agents.vector_envs import PolicyVectorEnv
from observers.rotor.encoders import EncoderObserver
from rotor_gym import DEFAULT_PARAMS

RESIDUAL_ID = "RotorFrictionObservedResidual-v0"
LOAD = {"lower": {"kind": "constant", "value": 0.03}}  # N m on the lower disc
TUNING = TORQUE_ESTIMATOR["estimator_options"]["tuning"]  # type: ignore[index]


def test_the_spec_and_the_default_estimator() -> None:
    spec = policy_env_spec("observer-residual")
    assert (spec.base, spec.features, spec.windup, spec.torques, spec.residual) == (
        "x_hat", "integral", "saturation", True, True,
    )  # fmt: skip
    assert spec.size() == 8
    assert with_default_estimator(RESIDUAL_ID, None) == TORQUE_ESTIMATOR
    assert make_config("ppo", RESIDUAL_ID).observer_kwargs == TORQUE_ESTIMATOR


def test_action_zero_is_the_lqi_with_torque_feedforward() -> None:
    """Against an independent loop: the plant, the encoder observer and the LQI stepped by
    hand. The states agree exactly, and the LQI rejects the load."""
    p, w = DEFAULT_PARAMS, 3.5
    env = gym.make(RESIDUAL_ID, randomize=None, omega_ref=w, disturbance=LOAD)
    env.reset(seed=2)
    plant = gym.make("RotorFriction-v0", omega_ref=w, disturbance=LOAD, observe_encoders=True)
    obs, _ = plant.reset(seed=2)
    lqi = LQIController(Q=RESIDUAL_LQI_Q, R=RESIDUAL_LQI_R)
    lqi.reset(ScenarioContext("reference", w, 0.01, p))
    est = EncoderObserver(p, 0.01, tuning=dict(TUNING))
    x_hat = est.reset(np.array([3.0, 3.0, 3.0]), np.asarray(obs, dtype=np.float64))
    for _ in range(800):
        action = lqi(x_hat, torques=est.disturbance)
        obs, _, _, _, ref = plant.step(action)
        x_hat = est.update(np.array([ref["u"]]), np.asarray(obs, dtype=np.float64))
        _, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
        assert info["u"] == ref["u"]
        np.testing.assert_array_equal(info["state"], ref["state"])
    assert abs(info["state"][2] - w) < 0.01  # tracking under the load after 8 s


def test_the_residual_adds_to_the_lqi_and_the_lqi_is_redesigned_at_reset() -> None:
    p = DEFAULT_PARAMS
    env = gym.make(RESIDUAL_ID)
    rng = np.random.default_rng(0)
    for w in (2.0, 5.5):
        env.reset(seed=3, options={"omega_ref": w})
        wrapper = env.get_wrapper_attr("lqi")
        assert wrapper.design.equilibrium.omega == w
        for _ in range(50):
            a = rng.uniform(-0.3, 0.3, size=1).astype(np.float32)
            base = copy.deepcopy(wrapper)(
                env.get_wrapper_attr("_x_hat"),
                torques=env.get_wrapper_attr("estimator").disturbance,
            )
            _, _, _, _, info = env.step(a)
            expected = p.u_max * np.clip(np.float64(a[0]) + float(base[0]), -1.0, 1.0)
            assert info["u"] == pytest.approx(expected, rel=1e-6)
    raw = gym.make(RESIDUAL_ID, feedforward=False)  # the voltage itself
    raw.reset(seed=1)
    assert raw.step(np.zeros(1, dtype=np.float32))[4]["u"] == 0.0


def test_batched_rows_equal_the_single_envs_through_resets() -> None:
    noise = {"lower": {"kind": "noise", "std": 0.01, "tau": 0.5}}
    n, steps = 3, 130  # 0.5 s episodes: two autoresets, each redesigns the LQI
    vec = PolicyVectorEnv(n, env_id=RESIDUAL_ID, disturbance=noise, horizon=0.5)
    singles = [gym.make(RESIDUAL_ID, disturbance=noise, horizon=0.5) for _ in range(n)]
    rng = np.random.default_rng(1)
    actions = rng.uniform(-0.2, 0.2, size=(steps, n, 1)).astype(np.float32)
    v_obs, _ = vec.reset(seed=7)
    s_obs = [e.reset(seed=7 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(v_obs, np.stack(s_obs))
    done = np.zeros(n, dtype=bool)
    resets = 0
    for k in range(steps):
        v_obs, v_rew, v_term, v_trunc, _ = vec.step(actions[k])
        for i, e in enumerate(singles):
            if done[i]:  # NEXT_STEP: this step of the vector env is the reset
                o, _ = e.reset()
                resets += 1
            else:
                o, r, *_ = e.step(actions[k, i])
                assert v_rew[i] == pytest.approx(r, abs=1e-12)
            np.testing.assert_array_equal(v_obs[i], o)
        done = np.logical_or(v_term, v_trunc)
    assert resets >= 2 * n


def test_the_builtin_lqi_torques_is_that_lqi_in_the_harness() -> None:
    """``--policy lqi-torques`` runs what the LQI stepped by hand on the scenario does."""
    from agents.baselines import builtin_policy
    from agents.evaluation import evaluate
    from agents.scenarios import load_suite

    ctrl, label, kwargs = builtin_policy("lqi-torques")
    assert kwargs == {"env_id": RESIDUAL_ID} and ctrl.feedforward
    assert "torque" in label
    suite = load_suite("mismatch-v1").select(["torque-both-noise"])
    (sc,) = suite.scenarios
    (result,) = evaluate(ctrl, suite, record=True, **kwargs).results
    p = DEFAULT_PARAMS
    env = gym.make("RotorFriction-v0", **{**sc.env_kwargs(p), "observe_encoders": True})
    obs, info = env.reset(seed=sc.seed, options=sc.reset_options())
    lqi = LQIController(Q=RESIDUAL_LQI_Q, R=RESIDUAL_LQI_R)
    lqi.reset(ScenarioContext(sc.name, sc.omega_ref, 0.01, p))
    est = EncoderObserver(p, 0.01, tuning=dict(TUNING))
    x0 = sc.x0_hat if sc.x0_hat is not None else (3.0, 3.0, 3.0)
    x_hat = est.reset(np.asarray(x0, dtype=np.float64), np.asarray(obs, dtype=np.float64))
    states = [info["state"]]
    for _ in range(env.unwrapped.max_steps):
        obs, _, _, _, info = env.step(lqi(x_hat, torques=est.disturbance))
        x_hat = est.update(np.array([info["u"]]), np.asarray(obs, dtype=np.float64))
        states.append(info["state"])
    assert result.trajectory is not None
    np.testing.assert_array_equal(result.trajectory.x, np.asarray(states))
    # it follows the noise torques (the LQI without the feed-forward: 0.16 rad/s)
    assert 0.01 < result.metrics["tracking_rms"] < 0.05


def test_the_leaderboard_records_ppo_robust_at_its_bar() -> None:
    """The generated leaderboard (checked against the shipped agents elsewhere) holds
    ``ppo-robust`` at 0 % stuck and a mean RMS <= 1e-3 rad/s on ``mismatch-v1``."""
    import json
    from pathlib import Path

    board = json.loads((Path(__file__).parents[2] / "docs" / "leaderboard.json").read_text())
    row = next(r for r in board["suites"]["mismatch-v1"] if r["name"] == "ppo-robust")
    assert row["stuck_fraction"] == 0.0 and row["n_stick_slip_free"] == row["n_scenarios"]
    assert row["tracking_rms"] <= 1e-3


@pytest.mark.slow
def test_ppo_robust_meets_its_bar_on_mismatch_v1() -> None:
    """The shipped agent itself, scored again (about 1 min on 2 cores)."""
    from agents.evaluation import evaluate
    from agents.training import load_agent

    agent = load_agent("ppo-robust")
    assert agent.env_id == RESIDUAL_ID
    aggregate = evaluate(agent, "mismatch-v1", record=False, n_jobs=2).aggregate
    assert aggregate["stuck_fraction"] == 0.0
    assert aggregate["tracking_rms"] <= 1e-3
