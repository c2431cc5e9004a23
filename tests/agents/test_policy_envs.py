"""The registered policy envs (agents.envs.POLICY_ENVS) and their batched versions."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rotor_gym  # noqa: F401  (registers every id)
from agents.envs import (
    ALIASES,
    POLICY_ENVS,
    TRAINING_RANDOMIZE,
    policy_env,
    policy_env_id,
)
from agents.envs.features import slip_state
from agents.vector_envs import PolicyVectorEnv
from rotor_gym import friction_torque
from rotor_gym.registration import ENV_SPECS

IDS = list(POLICY_ENVS)
DIMS = {"setpoint": 5, "integral": 6, "framestack": 17}
FRAMESTACK = "RotorFrictionFrameStack-v0"


def test_one_vocabulary_ids_and_aliases() -> None:
    assert set(ALIASES.values()) == set(POLICY_ENVS)
    for alias, env_id in ALIASES.items():
        assert env_id in ENV_SPECS and env_id in gym.registry
        assert isinstance(ENV_SPECS[env_id]["entry_point"], str)
        # the registry's kwargs name the policy env its entry points build
        (name,) = ENV_SPECS[env_id]["kwargs"].values()
        assert policy_env_id(name) == env_id
        assert policy_env_id(alias) == env_id == policy_env_id(env_id)
    for name in ("RotorFrictionPixels-v0", "RotorFriction-v0-state", "RotorFriction-v0"):
        with pytest.raises(ValueError, match="unknown policy env"):
            policy_env_id(name)


@pytest.mark.filterwarnings("ignore:.*infinity:UserWarning")  # features are unbounded
@pytest.mark.filterwarnings("ignore:.*different from the unwrapped:UserWarning")
@pytest.mark.parametrize("env_id", IDS)
def test_registered_id_passes_the_env_checker(env_id: str) -> None:
    env = gym.make(env_id, horizon=0.5)
    spec = POLICY_ENVS[env_id]
    n = 16 if env_id == FRAMESTACK else 8
    env = gym.make(env_id, horizon=0.5, n_frames=n) if env_id == FRAMESTACK else env
    assert env.observation_space.shape == ((2 * n + 1,) if env_id == FRAMESTACK else
                                           (DIMS[spec.features] + 2 * spec.torques,))  # fmt: skip
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    w = float(env.unwrapped.omega_ref)
    assert TRAINING_RANDOMIZE["low"] <= w <= TRAINING_RANDOMIZE["high"]
    obs2, _ = env.reset(seed=3)
    assert np.array_equal(obs, obs2) and float(env.unwrapped.omega_ref) == w


def test_factories_import_neither_torch_nor_sb3() -> None:
    code = (
        "import sys, gymnasium as gym, rotor_gym\n"
        f"for i in {IDS!r}:\n"
        "    e = gym.make(i, horizon=0.1); e.reset(seed=0); e.step(e.action_space.sample())\n"
        "    v = gym.make_vec(i, num_envs=2, vectorization_mode='vector_entry_point',"
        " horizon=0.1)\n"
        "    v.reset(seed=0); v.step(v.action_space.sample())\n"
        "bad = [m for m in ('torch', 'stable_baselines3') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_randomizer_draws_setpoint_and_rest_start() -> None:
    env = gym.make("RotorFrictionState-v0", horizon=0.2)
    ws, rest = [], 0
    for s in range(40):
        _, info = env.reset(seed=s)
        ws.append(float(env.unwrapped.omega_ref))
        rest += bool(np.all(info["state"] == 0.0))
    assert min(ws) >= 1.5 and max(ws) <= 6.5 and len(set(ws)) == 40
    assert 8 <= rest <= 32  # p_rest = 0.5
    _, info = env.reset(seed=0, options={"omega_ref": 2.0, "state": [0.1, 0.2, 0.0]})
    assert env.unwrapped.omega_ref == 2.0 and np.allclose(info["state"], [0.1, 0.2, 0.0])
    fixed = gym.make("RotorFrictionState-v0", randomize=None, omega_ref=4.0)
    fixed.reset(seed=1)
    assert fixed.unwrapped.omega_ref == 4.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"randomize": {"low": 1.0, "top": 2.0}}, "unknown keys"),
        ({"randomize": {"low": 3.0, "high": 2.0}}, "low <= high"),
        ({"randomize": {"p_rest": 1.5}}, "p_rest"),
        ({"randomize": (1.0, 2.0)}, "sequence of 3 or 4"),
        ({"randomize": {"p_slip": -0.1}}, "p_slip"),
        ({"randomize": {"p_rest": 0.6, "p_slip": 0.5}}, "p_slip must be in"),
        ({"shaping": -1.0}, "shaping"),
        ({"horizon": -1.0}, "horizon"),
    ],
)
def test_bad_kwargs_name_the_argument(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        policy_env("state", **kwargs)
    with pytest.raises(ValueError, match=match):
        PolicyVectorEnv(2, env_id="state", **kwargs)


def test_vector_bad_arguments() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        PolicyVectorEnv(0, env_id="state")
    with pytest.raises(ValueError, match="unknown policy env"):
        PolicyVectorEnv(2, env_id="pixels")
    with pytest.raises(ValueError, match="env_id is required"):
        PolicyVectorEnv(2)
    with pytest.raises(ValueError, match="SameStep"):
        PolicyVectorEnv(2, env_id="state", autoreset_mode="SameStep")
    with pytest.raises(ValueError, match="n_frames"):
        PolicyVectorEnv(2, env_id=FRAMESTACK, n_frames=0)
    v = PolicyVectorEnv(2, env_id="state")  # an alias is accepted
    assert v.env_id == "RotorFrictionState-v0"
    with pytest.raises(ValueError, match="reset_mask"):
        v.reset(options={"reset_mask": np.array([1, 0])})
    with pytest.raises(ValueError, match="seed"):
        v.reset(seed=[1, 2, 3])


def test_moving_starts_are_the_slip_equilibrium_and_keep_the_other_draws() -> None:
    """``p_slip``: that share of the starts is the slip equilibrium of the episode's
    set-point; the set-points and the rest starts are those drawn without it (one uniform
    picks the start kind), and the batched env draws the same starts."""
    kw = {"horizon": 0.2}
    plain = gym.make("RotorFrictionState-v0", **kw)
    moving = gym.make("RotorFrictionState-v0", randomize={"p_slip": 0.3}, **kw)
    venv = gym.make_vec("RotorFrictionState-v0", num_envs=40, randomize={"p_slip": 0.3},
                        vectorization_mode="vector_entry_point", **kw)  # fmt: skip
    _, vinfo = venv.reset(seed=0)
    params = moving.unwrapped.params
    kinds = []
    for s in range(40):
        _, a = plain.reset(seed=s)
        _, b = moving.reset(seed=s)
        w = float(moving.unwrapped.omega_ref)
        assert w == plain.unwrapped.omega_ref == venv.omega_ref[s]
        np.testing.assert_array_equal(vinfo["state"][s], b["state"])
        if np.all(a["state"] == 0.0):
            kinds.append("rest")
            assert np.all(b["state"] == 0.0)
        elif np.array_equal(b["state"], slip_state(params, w)):
            kinds.append("slip")
            assert b["state"][2] == w and params.k_theta * b["state"][0] == pytest.approx(
                float(friction_torque(w, params)), rel=1e-12
            )
        else:
            kinds.append("plant")
            np.testing.assert_array_equal(a["state"], b["state"])
    assert 4 <= kinds.count("slip") <= 20 and kinds.count("plant") >= 1


@pytest.mark.parametrize("env_id", IDS)
def test_batched_equals_single_envs(env_id: str) -> None:
    """Sub-env i of make_vec(id) is gym.make(id) reset with seed s + i: observations and
    rewards bit for bit, across NEXT_STEP autoresets (single env: reset() after done)."""
    n, kw = 3, {"horizon": 0.25, "shaping": 1.0}
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make(env_id, **kw) for _ in range(n)]
    obs, _ = venv.reset(seed=11)
    ref = np.stack([e.reset(seed=11 + i)[0] for i, e in enumerate(singles)])
    assert np.array_equal(obs, ref)
    rng = np.random.default_rng(0)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(60):
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        obs, rew, term, trunc, _ = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:
                o, r = e.reset()[0], 0.0
                resets += 1
            else:
                o, r, *_ = e.step(a[i])
            assert np.array_equal(obs[i], o) and rew[i] == r
        done = term | trunc
    assert resets == 2 * n
    assert np.array_equal(venv.omega_ref, [e.unwrapped.omega_ref for e in singles])


def test_batched_masked_reset_and_options() -> None:
    venv = PolicyVectorEnv(3, env_id="RotorFrictionObservedTracking-v0", horizon=1.0)
    _, info = venv.reset(seed=0, options={"omega_ref": [2.0, 3.0, 4.0], "x0_hat": [0, 0, 0]})
    assert np.array_equal(venv.omega_ref, [2.0, 3.0, 4.0])
    assert np.array_equal(info["x_hat"][:, :2], np.zeros((3, 2)))
    venv.step(np.zeros((3, 1), dtype=np.float32))
    before = venv.omega_ref.copy()
    mask = np.array([False, True, False])
    venv.reset(options={"reset_mask": mask})
    assert venv.omega_ref[0] == before[0] and venv.omega_ref[2] == before[2]
    assert venv.omega_ref[1] != before[1]
    venv.close()


ESTIMATORS = ["luenberger", "numdiff", "ekf", "encoder", "oracle"]


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_ablation_estimators_in_the_loop_single_and_batched(estimator: str) -> None:
    """observer_kwargs={"estimator": name}: the ablation's estimator instead of the SPR
    observer; the batched env equals the single ones (through autoresets)."""
    env_id, n = "RotorFrictionObservedIntegral-v0", 2
    kw = {"horizon": 0.2, "observer_kwargs": {"estimator": estimator}}
    single = gym.make(env_id, **kw)
    _, info = single.reset(seed=0)
    assert info["x_hat"].shape == (3,) and "estimation_error" in info
    if estimator == "oracle":
        assert np.array_equal(info["x_hat"], info["state"])
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    # the EKF restarts single rows: one batched filter; the others one per sub-env
    assert venv.unwrapped._batched == (estimator == "ekf")
    singles = [gym.make(env_id, **kw) for _ in range(n)]
    obs, _ = venv.reset(seed=4)
    assert np.array_equal(obs, np.stack([e.reset(seed=4 + i)[0] for i, e in enumerate(singles)]))
    rng = np.random.default_rng(1)
    done = np.zeros(n, dtype=bool)
    for _ in range(45):
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(a)
        for i, e in enumerate(singles):
            o, r = (e.reset()[0], 0.0) if done[i] else e.step(a[i])[:2]
            assert np.array_equal(obs[i], o) and rew[i] == r
        done = term | trunc
    assert info["x_hat"].shape == (n, 3)


def test_estimator_option_errors() -> None:
    with pytest.raises(ValueError, match="unknown estimator"):
        gym.make("RotorFrictionObservedTracking-v0", observer_kwargs={"estimator": "kalmanish"})
    with pytest.raises(ValueError, match="has no options"):
        policy_env("observer", observer_kwargs={"estimator": "ekf",
                                                "estimator_options": {"gain": 1.0}})  # fmt: skip
    with pytest.raises(ValueError, match="needs a policy env that observes x_hat"):
        PolicyVectorEnv(2, env_id="state", observer_kwargs={"estimator": "ekf"})
    with pytest.raises(ValueError, match="without an estimator"):
        policy_env("observer", observer_kwargs={"estimator_options": {"epsilon": 0.1}})


@pytest.mark.parametrize(
    ("env_id", "estimator"),
    [(i, None) for i in IDS]
    + [
        (i, "encoder" if POLICY_ENVS[i].torques else "luenberger")
        for i in IDS
        if POLICY_ENVS[i].base == "x_hat"
    ],
)
def test_unknown_reset_option_names_are_refused_changing_nothing(
    env_id: str, estimator: str | None
) -> None:
    """Single and batched policy envs refuse a misspelt option before any draw, and take
    every option of the layers they wrap."""
    observed = POLICY_ENVS[env_id].base == "x_hat"
    okw = {"estimator": estimator} if estimator else None
    for vector in (False, True):
        if vector:
            env, twin = (PolicyVectorEnv(2, env_id=env_id, observer_kwargs=okw) for _ in "ab")
            a = np.full((2, 1), 0.3, dtype=np.float32)
            good: dict[str, object] = {"reset_mask": np.array([True, False])}
        else:
            env, twin = (gym.make(env_id, observer_kwargs=okw) for _ in "ab")
            a = np.array([0.3], dtype=np.float32)
            good = {}
        for e in (env, twin):
            e.reset(seed=3)
            e.step(a)
        with pytest.raises(ValueError, match=r"options\['State'\] is not a reset option"):
            env.reset(seed=9, options={"State": [0.0, 0.0, 0.0]})
        with pytest.raises(ValueError, match=r"allowed: .*'omega_ref'.*'state'"):
            env.reset(seed=9, options={"omega_ref": 3.0, "Omega_ref": 2.0})
        np.testing.assert_array_equal(env.step(a)[0], twin.step(a)[0])
        np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])  # same set-point draws
        good.update({"omega_ref": 3.0, "state": [0.1, 0.0, 0.0]})
        if observed:
            good["x0_hat"] = [0.5, 0.5, 0.5]
        else:
            with pytest.raises(ValueError, match=r"options\['x0_hat'\]"):
                env.reset(options={"x0_hat": [0.5, 0.5, 0.5]})
        env.reset(options=good)
