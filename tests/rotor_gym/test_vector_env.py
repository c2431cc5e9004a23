"""Native vector env ``RotorFrictionVectorEnv`` against the single env.

The reference is ``SyncVectorEnv`` of ``RotorFrictionEnv`` (Gymnasium's own vectoriser,
same autoreset semantics). Both run the one stepper (:mod:`rotor_gym.stepper`), so states,
observations, stick decisions, truncations, noise and rewards are identical bit for bit
(the batch's ``exp`` is the C library's, as ``math.exp``: ``rotor_gym.rewards.exp_rows``).
"""

from __future__ import annotations

import math
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from hypothesis import given, settings
from hypothesis import strategies as st

import rotor_gym  # noqa: F401  (registers RotorFriction-v0)
from rotor_gym.batched import BatchedRotorStepper, batched_transition
from rotor_gym.envs.rotor_friction import RotorFrictionEnv
from rotor_gym.envs.vector import RotorFrictionVectorEnv
from rotor_gym.params import RotorParams
from rotor_gym.simulation import RotorStepper

ENV_ID = "RotorFriction-v0"
ATOL = 0.0  # rewards vs the single env: bit for bit, as states and observations
COMPLEX = RotorParams(bup=0.1)  # complex stick eigenvalues
REPEATED = RotorParams(bup=math.sqrt(4.0 * 0.0727 * 0.4765))  # repeated stick eigenvalue


def _vector(num_envs: int, **kw: Any) -> RotorFrictionVectorEnv:
    env = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **kw)
    assert isinstance(env, RotorFrictionVectorEnv)
    return env


def _sync(num_envs: int, **kw: Any) -> SyncVectorEnv:
    mode = kw.pop("autoreset_mode", AutoresetMode.NEXT_STEP)
    return SyncVectorEnv(
        [lambda: RotorFrictionEnv(**kw) for _ in range(num_envs)],
        autoreset_mode=mode,
    )


def _actions(num_envs: int, steps: int, seed: int = 0) -> list[np.ndarray]:
    """Held random voltages (stick-slip, breakaways, reversals), out-of-range values
    (clipping), and a stretch of the paper's constant 2 V (stick-slip limit cycle)."""
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    a = np.zeros((num_envs, 1), dtype=np.float32)
    for k in range(steps):
        if k % 15 == 0:
            a = rng.uniform(-1.3, 1.3, (num_envs, 1)).astype(np.float32)
        if 150 <= k < 230:
            a = np.full((num_envs, 1), 0.4, dtype=np.float32)
        out.append(a.copy())
    return out


def _compare(
    num_envs: int, steps: int, seed: int = 7, stepper: str = "auto", **kw: Any
) -> dict[str, float]:
    """Step the native and the Sync vector env side by side; assert equality, return the
    largest deviations and coverage counts. ``stepper``: the vector env's executor."""
    ve, se = _vector(num_envs, stepper=stepper, **kw), _sync(num_envs, **kw)
    o1, i1 = ve.reset(seed=seed)
    o2, i2 = se.reset(seed=seed)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(i1["state"], i2["state"])
    err = {"obs": 0.0, "state": 0.0, "reward": 0.0}
    seen = {"stuck": 0, "slip": 0, "negative": 0, "autoreset": 0}
    for a in _actions(num_envs, steps):
        r1, r2 = ve.step(a), se.step(a)
        err["obs"] = max(err["obs"], float(np.max(np.abs(r1[0] - r2[0]))))
        err["reward"] = max(err["reward"], float(np.max(np.abs(r1[1] - r2[1]))))
        err["state"] = max(err["state"], float(np.max(np.abs(r1[4]["state"] - r2[4]["state"]))))
        np.testing.assert_array_equal(r1[2], r2[2])
        np.testing.assert_array_equal(r1[3], r2[3])
        np.testing.assert_array_equal(r1[4]["stuck"], r2[4]["stuck"])
        np.testing.assert_array_equal(r1[4]["u"], r2[4]["u"])
        np.testing.assert_array_equal(r1[4]["time"], r2[4]["time"])
        assert set(r2[4]) <= set(r1[4])
        if "final_obs" in r2[4]:
            np.testing.assert_array_equal(r1[4]["_final_obs"], r2[4]["_final_obs"])
            for i in np.flatnonzero(r2[4]["_final_obs"]):
                np.testing.assert_allclose(
                    r1[4]["final_obs"][i], r2[4]["final_obs"][i], rtol=0, atol=ATOL
                )
                np.testing.assert_allclose(
                    r1[4]["final_info"]["state"][i],
                    r2[4]["final_info"]["state"][i],
                    rtol=0,
                    atol=ATOL,
                )
        x3 = r1[4]["state"][:, 2]
        seen["stuck"] += int(np.sum(x3 == 0.0))
        seen["slip"] += int(np.sum(x3 > 0.0))
        seen["negative"] += int(np.sum(x3 < 0.0))
        seen["autoreset"] += int(np.sum(r1[4]["time"] == 0.0))
    for key, value in err.items():
        assert value <= ATOL, (key, value)
    ve.close()
    se.close()
    return {**err, **seen}


# ------------------------------------------------------------------ equality to single envs
@pytest.mark.parametrize("stepper", ["auto", "python"])
def test_equals_single_envs_default(stepper: str) -> None:
    res = _compare(40 if stepper == "auto" else 8, 300, stepper=stepper)
    # the trajectory exercises stick, slip and reversal (negative lower-disc speeds)
    n = 40 if stepper == "auto" else 8
    assert res["stuck"] > 25 * n and res["slip"] > 25 * n and res["negative"] > 7 * n
    assert res["state"] == 0.0 and res["obs"] == 0.0  # one stepper: bit for bit


def test_equals_single_envs_noise_quantization_encoders_autoreset() -> None:
    res = _compare(
        24,
        260,
        horizon=0.6,  # 60 steps: several autoresets
        noise_std=0.01,
        quantization=2.0 * math.pi / 2000.0,
        observe_encoders=True,
    )
    assert res["obs"] == 0.0 and res["autoreset"] >= 96


def test_equals_single_envs_same_step_multi_substep_params() -> None:
    _compare(16, 200, horizon=0.5, dt=0.03, noise_std=0.02, autoreset_mode="SameStep")
    _compare(16, 150, params=COMPLEX)
    _compare(16, 150, params=REPEATED, max_step=0.004)


def test_batched_transition_api() -> None:
    states = np.array([[0.0, 0.0, 0.0], [2.0, 0.5, 0.0], [0.3, 1.0, 2.0], [-1.0, -1.0, -2.5]])
    new, dth = batched_transition(states, [2.0, 0.0, -3.0, 5.0], 0.01)
    st = RotorStepper()
    for i in range(4):
        x = states[i]
        ref = st.step(float(x[0]), float(x[1]), float(x[2]), [2.0, 0.0, -3.0, 5.0][i], 0.01)
        assert tuple(new[i]) == ref[:3] and dth[i] == ref[3]
    assert new[0, 2] == 0.0 and dth[0] == 0.0  # |k x1| <= Tsl: stays stuck, exactly
    new2, _ = batched_transition(states, 1.0, 0.02)  # scalar u for all rotors
    assert new2.shape == (4, 3)
    for bad in (np.zeros((4, 2)), np.array([[np.nan, 0.0, 0.0]])):
        with pytest.raises(ValueError, match="states"):
            batched_transition(bad, 0.0, 0.01)
    with pytest.raises(ValueError, match="u must"):
        batched_transition(states, [1.0, 2.0], 0.01)
    with pytest.raises(ValueError, match="dt"):
        batched_transition(states, 0.0, -0.01)
    with pytest.raises(ValueError, match="sub-steps"):
        batched_transition(states, 0.0, 1e4)
    with pytest.raises(ValueError, match="max_step"):
        BatchedRotorStepper(max_step=0.0)
    with pytest.raises(ValueError, match="RotorParams"):
        BatchedRotorStepper(params={"Ju": 1.0})  # type: ignore[arg-type]


def test_stick_is_exact() -> None:
    env = _vector(64)
    env.reset(seed=0)  # all start stuck with |k x1| < Tsl
    p = env.params
    for _ in range(30):
        _, _, _, _, info = env.step(np.full((64, 1), 0.05, dtype=np.float32))
        x = info["state"]
        assert np.all(x[:, 2] == 0.0)  # 0.25 V never breaks the brake loose
        assert np.all(info["stuck"])
        assert np.all(np.abs(p.k_theta * x[:, 0]) <= p.Tsl)
    # after breakaway and stop, x3 is exactly 0.0 again whenever reported stuck
    for _ in range(300):
        _, _, _, _, info = env.step(np.full((64, 1), 0.4, dtype=np.float32))
        stuck = info["stuck"]
        assert np.all(info["state"][stuck, 2] == 0.0)
        assert np.all(np.abs(p.k_theta * info["state"][stuck, 0]) <= p.Tsl * (1 + 1e-12))


# ------------------------------------------------------------------ API and contracts
def test_make_vec_spaces_metadata() -> None:
    env = _vector(5)
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.single_action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert env.action_space.shape == (5, 1) and env.action_space.dtype == np.float32
    assert env.single_observation_space.shape == (1,)
    assert env.observation_space.shape == (5, 1) and env.observation_space.dtype == np.float64
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert info["state"].shape == (5, 3) and info["stuck"].dtype == np.bool_
    assert info["u"].shape == (5,) and info["time"].shape == (5,)
    assert all(info[f"_{k}"].all() for k in ("state", "stuck", "u", "time"))
    obs2, rew, term, trunc, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs2)
    assert rew.shape == (5,) and rew.dtype == np.float64
    assert term.dtype == np.bool_ and trunc.dtype == np.bool_ and not term.any()
    # returned data is not reused
    obs2[:] = 123.0
    obs3, *_ = env.step(env.action_space.sample())
    assert not np.any(obs3 == 123.0)
    enc = _vector(3, observe_encoders=True)
    assert enc.single_observation_space.shape == (3,) and enc.observation_space.shape == (3, 3)
    o, _ = enc.reset(seed=0)
    assert enc.observation_space.contains(o) and np.all(o[:, 2] == 0.0)
    assert "num_envs=5" in repr(env) and env.spec is not None and env.spec.id == ENV_ID


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2.5}, "num_envs"),
        ({"dt": -0.01}, "dt"),
        ({"horizon": 0.0}, "horizon"),
        ({"noise_std": -1.0}, "noise_std"),
        ({"omega_ref": float("nan")}, "omega_ref"),
        ({"integrator": "accurate"}, "integrator"),
        ({"render_mode": "human"}, "render_mode"),
        ({"autoreset_mode": "sometimes"}, "autoreset_mode"),
        ({"max_episode_steps": 0}, "max_episode_steps"),
        ({"params": {"Ju": 1.0}}, "params"),
    ],
)
def test_constructor_validation(kwargs: dict[str, object], match: str) -> None:
    kw = {"num_envs": 2, **kwargs}
    with pytest.raises(ValueError, match=match):
        RotorFrictionVectorEnv(**kw)  # type: ignore[arg-type]


def test_seeding_matches_single_env_streams() -> None:
    """Sub-env i reset with seed s reproduces RotorFrictionEnv reset with seed s: initial
    state and the whole noise stream (pre-drawn in blocks, rewound on early resets)."""
    n = 4
    env = _vector(n, noise_std=0.05)
    seeds = [11, None, 13, 2**40]
    obs, info = env.reset(seed=[11, 12, 13, 2**40])
    singles = [RotorFrictionEnv(noise_std=0.05) for _ in range(n)]
    ref = [s.reset(seed=sd) for s, sd in zip(singles, [11, 12, 13, 2**40], strict=True)]
    for i in range(n):
        assert obs[i, 0] == ref[i][0][0]
        np.testing.assert_array_equal(info["state"][i], ref[i][1]["state"])
    assert env.np_random_seed == (11, 12, 13, 2**40)
    a = np.full((n, 1), 0.3, dtype=np.float32)
    for _ in range(25):
        obs, *_ = env.step(a)
        for i in range(n):
            o = singles[i].step(a[i])[0]
            assert abs(obs[i, 0] - o[0]) <= ATOL
    # reset mid-episode without seed: the single env continues its stream
    obs, info = env.reset(seed=seeds)
    for i, s in enumerate(singles):
        o, inf = s.reset(seed=seeds[i])
        assert obs[i, 0] == o[0]
        np.testing.assert_array_equal(info["state"][i], inf["state"])
    for _ in range(7):
        env.step(a)
        for s, ai in zip(singles, a, strict=True):
            s.step(ai)
    obs, info = env.reset()  # early reset: rewinds the pre-drawn noise block
    for i, s in enumerate(singles):
        o, inf = s.reset()
        assert obs[i, 0] == o[0]
        np.testing.assert_array_equal(info["state"][i], inf["state"])
    # int seed s -> s + i, and reproducibility
    o1, i1 = env.reset(seed=5)
    o2, i2 = env.reset(seed=5)
    assert data_equivalence(o1, o2, exact=True) and data_equivalence(i1, i2, exact=True)
    assert env.np_random_seed == (5, 6, 7, 8)
    s6 = RotorFrictionEnv(noise_std=0.05)
    assert s6.reset(seed=6)[0][0] == o1[1, 0]
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed="abc")  # type: ignore[arg-type]


def test_next_step_autoreset_semantics() -> None:
    n = 3
    env = _vector(n, horizon=0.05)  # 5 steps
    env.reset(seed=0)
    a = np.full((n, 1), 0.5, dtype=np.float32)
    for k in range(1, 6):
        _, rew, term, trunc, info = env.step(a)
        assert not term.any()
        assert trunc.all() == (k == 5) and (trunc.any() == (k == 5))
        assert np.allclose(info["time"], 0.01 * k)
    # the step after truncation resets: reset obs, reward 0, flags False, time 0, u 0
    obs, rew, term, trunc, info = env.step(a)
    assert np.all(rew == 0.0) and not term.any() and not trunc.any()
    assert np.all(info["time"] == 0.0) and np.all(info["u"] == 0.0)
    assert np.all(info["state"][:, 2] == 0.0) and np.all(np.abs(info["state"][:, 0]) <= 1.0)
    np.testing.assert_array_equal(obs[:, 0], info["state"][:, 0])
    _, rew, _, trunc, info = env.step(a)
    assert np.all(rew != 0.0) and not trunc.any() and np.allclose(info["time"], 0.01)


def test_same_step_and_disabled_autoreset_and_reset_mask() -> None:
    n = 4
    env = _vector(n, horizon=0.03, autoreset_mode=AutoresetMode.SAME_STEP)
    assert env.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    env.reset(seed=0)
    a = np.zeros((n, 1), dtype=np.float32)
    env.step(a)
    env.step(a)
    obs, _, _, trunc, info = env.step(a)
    assert trunc.all() and info["_final_obs"].all()
    assert np.all(info["time"] == 0.0)  # already reset, in the same step
    np.testing.assert_array_equal(obs[:, 0], info["state"][:, 0])
    assert all(fo.shape == (1,) for fo in info["final_obs"])
    assert np.allclose(info["final_info"]["time"], 0.03)
    env = _vector(n, horizon=0.02, autoreset_mode="Disabled")
    env.reset(seed=0)
    env.step(a)
    _, _, _, trunc, _ = env.step(a)
    assert trunc.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        env.step(a)
    before = env.states
    mask = np.array([True, False, True, False])
    _, info = env.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(info["_state"], mask)
    np.testing.assert_array_equal(env.states[~mask], before[~mask])  # others untouched
    assert np.all(env.time[mask] == 0.0) and np.all(env.time[~mask] == 0.02)
    with pytest.raises(RuntimeError):
        env.step(a)  # sub-envs 1 and 3 are still done
    env.reset(options={"reset_mask": ~mask})
    env.step(a)
    for bad in (np.zeros(n, dtype=np.bool_), np.ones(n), np.ones(n + 1, dtype=np.bool_)):
        with pytest.raises(ValueError, match="reset_mask"):
            env.reset(options={"reset_mask": bad})


def test_reset_state_option() -> None:
    env = _vector(3)
    states = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, -3.0], [4.0, 0.0, 0.0]])
    obs, info = env.reset(options={"state": states})
    np.testing.assert_array_equal(info["state"], states)
    np.testing.assert_array_equal(obs[:, 0], states[:, 0])
    _, info = env.reset(options={"state": [0.5, 0.0, 0.0]})  # (3,): all sub-envs
    np.testing.assert_array_equal(info["state"], np.tile([0.5, 0.0, 0.0], (3, 1)))
    for bad in (np.zeros((2, 3)), np.zeros((3, 2)), [[np.inf, 0.0, 0.0]] * 3):
        with pytest.raises(ValueError, match="state"):
            env.reset(options={"state": bad})


def test_bad_actions_raise_and_leave_state_unchanged() -> None:
    env = _vector(4, noise_std=0.01)
    env.reset(seed=0)
    env.step(np.full((4, 1), 0.5, dtype=np.float32))
    snap = (env.states, env.angles, env.time.copy(), env._npos.copy())
    bad_actions: list[Any] = [
        np.array([[0.1], [np.nan], [0.0], [0.0]], dtype=np.float32),
        np.array([[0.1], [np.inf], [0.0], [0.0]]),
        np.zeros((3, 1), dtype=np.float32),
        np.zeros((4, 2), dtype=np.float32),
        "abc",
    ]
    for bad in bad_actions:
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
        np.testing.assert_array_equal(env.states, snap[0])
        np.testing.assert_array_equal(env.angles[1], snap[1][1])
        np.testing.assert_array_equal(env.time, snap[2])
        np.testing.assert_array_equal(env._npos, snap[3])  # no noise drawn either
    # out-of-range actions are clipped like the single env's; (N,) is accepted too
    _, _, _, _, info = env.step(np.array([3.0, -7.0, 1.0, -1.0]))
    np.testing.assert_array_equal(info["u"], [5.0, -5.0, 5.0, -5.0])
    with pytest.raises(ResetNeeded):
        _vector(2).step(np.zeros((2, 1), dtype=np.float32))


def test_rejected_reset_changes_nothing_and_coercion_policy() -> None:
    """For the vector env too: a bad option rejects the whole reset (states, seeds
    and noise streams stay), constructor arguments follow the one coercion policy."""
    env = _vector(3, noise_std=0.01)
    env.reset(seed=4)
    env.step(np.full((3, 1), 0.4, dtype=np.float32))
    snap = (env.states, env.time.copy(), env.np_random_seed, env._npos.copy())
    mask = np.array([True, False, True])
    for options in (
        {"state": [[np.nan, 0.0, 0.0]] * 3, "reset_mask": mask},
        {"state": [[0.0, 0.0, True]] * 3},
        {"state": "zeros"},
        {"state": np.zeros((3, 3), dtype=complex)},
        {"reset_mask": [True, False, True]},
    ):
        with pytest.raises(ValueError, match="options"):
            env.reset(seed=9, options=options)
        np.testing.assert_array_equal(env.states, snap[0])
        np.testing.assert_array_equal(env.time, snap[1])
        assert env.np_random_seed == snap[2]
        np.testing.assert_array_equal(env._npos, snap[3])
    for kwargs, field in (
        ({"observe_encoders": "no"}, "observe_encoders"),
        ({"omega_ref": True}, "omega_ref"),
        ({"dt": "0.01"}, "dt"),
        ({"noise_std": 1j}, "noise_std"),
    ):
        with pytest.raises(ValueError, match=field):
            RotorFrictionVectorEnv(num_envs=2, **kwargs)  # type: ignore[arg-type]


def test_non_finite_states_raise(monkeypatch: pytest.MonkeyPatch) -> None:
    env = _vector(2)
    env.reset(seed=0)

    def blow_up(X: np.ndarray, u: np.ndarray, dt: float) -> None:
        X[1, 1] = np.inf

    monkeypatch.setattr(env._stepper, "advance", blow_up)
    with pytest.raises(FloatingPointError, match=r"sub-envs \[1\]"):
        env.step(np.zeros((2, 1), dtype=np.float32))


@pytest.mark.parametrize("stepper", ["compiled", "python"])
def test_steep_stribeck_crossings_equal_single_envs(
    stepper: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Large voltages and start speeds cross the steep Stribeck region fast: the vector
    env splits those sub-steps exactly like the single env (the plain-Python executor's
    split count shows the crossings happen)."""
    from rotor_gym import stepper as algorithm

    n = 20
    rng = np.random.default_rng(7)
    states = np.column_stack(
        (rng.uniform(-40, 40, n), rng.uniform(-20, 20, n), rng.uniform(-25, 25, n))
    )
    vec = _vector(n, stepper=stepper)
    vec.reset(options={"state": states})
    singles = [RotorFrictionEnv() for _ in range(n)]
    for e, x in zip(singles, states, strict=True):
        e.reset(options={"state": x})
    a = np.zeros((n, 1), dtype=np.float32)
    splits = [0]
    pieces = algorithm._pieces

    def counting_pieces(*args: Any) -> int:
        q = pieces(*args)
        splits[0] += q > 1
        return q

    monkeypatch.setattr(algorithm, "_pieces", counting_pieces)  # the Python executor's
    probe = RotorStepper(jit=False)
    for k in range(120):
        if k % 10 == 0:
            a = rng.uniform(-1.0, 1.0, (n, 1)).astype(np.float32)
        vec.step(a)
        for e, ai in zip(singles, a, strict=True):
            x = e.unwrapped.state
            probe.step(*x, 5.0 * float(ai[0]), 0.01)
            e.step(ai)
    ref = np.array([e.state for e in singles])
    assert splits[0] > 0  # the trajectories do cross steeply
    np.testing.assert_array_equal(vec.states, ref)


def test_gymnasium_vector_wrappers_and_pickle() -> None:
    env = gym.wrappers.vector.RecordEpisodeStatistics(_vector(3, horizon=0.05))
    env.reset(seed=0)
    episodes = 0
    for _ in range(12):
        _, _, _, _, info = env.step(np.zeros((3, 1), dtype=np.float32))
        if "episode" in info:
            episodes += int(info["_episode"].sum())
            assert np.all(info["episode"]["l"][info["_episode"]] == 5)
    assert episodes == 6
    raw = _vector(2, noise_std=0.01)
    raw.reset(seed=3)
    clone = pickle.loads(pickle.dumps(raw))
    a = np.full((2, 1), 0.2, dtype=np.float32)
    assert data_equivalence(raw.step(a), clone.step(a), exact=True)


def test_render_rgb_array_one_frame_per_sub_env() -> None:
    env = _vector(2, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros((2, 1), dtype=np.float32))
    frames = env.render()
    assert isinstance(frames, tuple) and len(frames) == 2  # Gymnasium's VectorEnv convention
    for f in frames:
        assert f.ndim == 3 and f.shape[2] == 3 and f.dtype == np.uint8
    env.close()
    assert env.closed
    with pytest.warns(UserWarning, match="render"):
        assert _vector(1).render() is None


def test_unknown_reset_option_names_are_refused_changing_nothing() -> None:
    env, twin = (RotorFrictionVectorEnv(num_envs=3, noise_std=0.01) for _ in range(2))
    a = np.full((3, 1), 0.4, dtype=np.float32)
    for e in (env, twin):
        e.reset(seed=3)
        e.step(a)
    for bad in ({"State": np.zeros(3)}, {"omega_ref": 3.0},
                {"reset_mask": np.array([True, False, True]), "x0_hat": np.zeros(3)}):  # fmt: skip
        key = next(k for k in bad if k not in ("state", "reset_mask"))
        with pytest.raises(ValueError) as exc:
            env.reset(seed=9, options=bad)
        assert str(exc.value) == (
            f"options[{key!r}] is not a reset option of RotorFriction-v0 (vector); "
            "allowed: 'state', 'reset_mask'"
        )
    np.testing.assert_array_equal(env.states, twin.states)
    np.testing.assert_array_equal(env.step(a)[0], twin.step(a)[0])
    np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-700.0, 5.0), min_size=1, max_size=300))
def test_batched_exp_is_math_exp(xs: list[float]) -> None:
    """The batched rewards' exp (``rotor_gym.rewards.exp_in_place``, compiled or not) is
    ``math.exp`` bit for bit, where numpy's vectorised ``exp`` is not always."""
    from rotor_gym import plant_kernel
    from rotor_gym.rewards import exp_in_place

    ref = [math.exp(v) for v in xs]
    assert exp_in_place(np.array(xs)).tolist() == ref
    assert plant_kernel.kernel(False).exp_rows(np.array(xs)).tolist() == ref
