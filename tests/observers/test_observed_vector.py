"""``RotorFrictionObserved-v0``'s native vector env (observers.rotor.observed_vector).

The reference is Gymnasium's ``SyncVectorEnv`` of N single ``ObservedRotorEnv`` with the
same arguments and autoreset mode, seeded ``s + i``: the estimates must agree to 1e-10,
everything else (rewards, episode ends, plant states, noise streams) exactly or to the
plant vector env's round-off.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import rotor_gym  # noqa: F401  (registers the ids)
from observers import implicit_kernel
from observers.rotor.observed_vector import ObservedRotorVectorEnv
from observers.rotor.wrapper import ObservedRotorEnv

ENV_ID = "RotorFrictionObserved-v0"
ATOL_X_HAT = 1e-10
ATOL_PLANT = 1e-10  # the plant vector env against single plants (tests/rotor_gym)


def _vector(n: int, **kw: Any) -> Any:
    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)


def _sync(n: int, observer_kwargs: dict[str, Any] | None = None, **kw: Any) -> SyncVectorEnv:
    mode = kw.pop("autoreset_mode", AutoresetMode.NEXT_STEP)
    return SyncVectorEnv(
        [lambda: ObservedRotorEnv(observer_kwargs, **kw) for _ in range(n)], autoreset_mode=mode
    )


def _actions(n: int, steps: int, seed: int = 0) -> list[np.ndarray]:
    """Held random voltages (stick, breakaways, reversals, clipping) and a stretch of the
    paper's 2 V (stick-slip)."""
    rng = np.random.default_rng(seed)
    out, a = [], np.zeros((n, 1), dtype=np.float32)
    for k in range(steps):
        if k % 25 == 0:
            a = rng.uniform(-1.3, 1.3, (n, 1)).astype(np.float32)
        if 120 <= k < 150:
            a = np.full((n, 1), 0.4, dtype=np.float32)
        out.append(a.copy())
    return out


def _close(a: Any, b: Any, atol: float, what: str) -> float:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    assert a.shape == b.shape, what
    err = float(np.max(np.abs(a - b))) if a.size else 0.0
    assert err <= atol, (what, err)
    return err


def _check_info(i1: dict[str, Any], i2: dict[str, Any]) -> float:
    """Same keys and masks; values equal (estimates to 1e-10). Returns the x^ deviation."""
    keys = {k for k in i2 if not k.startswith("_") and k not in ("final_obs", "final_info")}
    assert keys <= set(i1), keys - set(i1)
    for k in keys:
        np.testing.assert_array_equal(i1[f"_{k}"], i2[f"_{k}"], err_msg=k)
    m = i2["_x_hat"]
    err = _close(i1["x_hat"][m], i2["x_hat"][m], ATOL_X_HAT, "info x_hat")
    _close(i1["estimation_error"][m], i2["estimation_error"][m], ATOL_X_HAT, "estimation_error")
    _close(i1["state"][m], i2["state"][m], ATOL_PLANT, "state")
    for k in ("stuck", "u", "time", "y_saturated", "y_saturated_steps"):
        np.testing.assert_array_equal(i1[k][m], i2[k][m], err_msg=k)
    return err


def _compare(n: int, steps: int, seed: int = 11, **kw: Any) -> dict[str, float]:
    """Step the vector env and N single observed envs side by side; assert equality."""
    okw = kw.pop("observer_kwargs", None)
    ve, se = _vector(n, observer_kwargs=okw, **kw), _sync(n, okw, **kw)
    o1, i1 = ve.reset(seed=seed)
    o2, i2 = se.reset(seed=seed)
    err = {"x_hat": _close(o1, o2, ATOL_X_HAT, "reset obs"), "ends": 0.0, "slip": 0.0}
    _check_info(i1, i2)
    for a in _actions(n, steps):
        r1, r2 = ve.step(a), se.step(a)
        err["x_hat"] = max(err["x_hat"], _close(r1[0], r2[0], ATOL_X_HAT, "obs"))
        _close(r1[1], r2[1], ATOL_PLANT, "reward")
        np.testing.assert_array_equal(r1[2], r2[2])
        np.testing.assert_array_equal(r1[3], r2[3])
        _check_info(r1[4], r2[4])
        if "final_obs" in r2[4]:
            fm = r2[4]["_final_obs"]
            np.testing.assert_array_equal(r1[4]["_final_obs"], fm)
            for i in np.flatnonzero(fm):
                _close(r1[4]["final_obs"][i], r2[4]["final_obs"][i], ATOL_X_HAT, "final_obs")
            _check_info(r1[4]["final_info"], r2[4]["final_info"])
        err["ends"] += float(np.sum(r1[3]))
        err["slip"] += float(np.sum(r1[4]["state"][:, 2] != 0.0))
    ve.close()
    se.close()
    return err


# ------------------------------------------------------------------ equality
def test_equals_single_observed_envs_across_autoresets() -> None:
    """NEXT_STEP autoreset with a short horizon: several episodes per sub-env."""
    seen = _compare(5, 200, horizon=0.8)
    assert seen["ends"] >= 5 * 2 and seen["slip"] > 30  # episodes ended; rotors slipped


def test_equals_single_observed_envs_noise_quantization_same_step() -> None:
    """Noisy, quantized y (the plant's seeded noise streams) and SAME_STEP autoreset:
    final estimates in final_obs/final_info, the observer restarts on the reset sample."""
    seen = _compare(
        4,
        160,
        horizon=0.7,
        noise_std=2e-3,
        quantization=2 * np.pi / 2000,
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    assert seen["ends"] >= 4 * 2 and seen["slip"] > 20


def test_equals_single_observed_envs_observer_kwargs() -> None:
    """observer_kwargs are those of the single env: sub-steps, rule, interpolation, x0_hat."""
    okw = {"substeps": 3, "method": "euler", "y_interp": "quadratic", "x0_hat": [1.0, -2.0, 0.5]}
    _compare(3, 40, horizon=0.12, observer_kwargs=okw)


@pytest.mark.skipif(not implicit_kernel.jit_enabled(), reason="numba not available")
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_observer_threads_give_the_same_run_bitwise(mode: AutoresetMode) -> None:
    """observer_threads splits the observers into blocks stepped by worker threads: the
    run is bit-identical to one thread, across autoresets and masked resets."""
    kw: dict[str, Any] = {"horizon": 0.5, "noise_std": 1e-3, "autoreset_mode": mode}
    one, split = _vector(7, observer_threads=1, **kw), _vector(7, observer_threads=3, **kw)
    assert len(split.unwrapped.observer._bufs) == 3
    assert len(one.unwrapped.observer._bufs) == 1
    for env in (one, split):
        env.reset(seed=4)
    for k, a in enumerate(_actions(7, 160)):
        r1, r2 = one.step(a), split.step(a)
        np.testing.assert_array_equal(r1[0], r2[0])
        np.testing.assert_array_equal(r1[4]["estimation_error"], r2[4]["estimation_error"])
        if "final_obs" in r1[4]:
            for i in np.flatnonzero(r1[4]["_final_obs"]):
                np.testing.assert_array_equal(r1[4]["final_obs"][i], r2[4]["final_obs"][i])
        if k == 90:
            mask = np.array([1, 0, 0, 1, 0, 1, 1], dtype=bool)
            opts = {"reset_mask": mask, "x0_hat": [0.5, 1.0, 1.5]}
            np.testing.assert_array_equal(one.reset(options=opts)[0], split.reset(options=opts)[0])


def test_disabled_autoreset_and_masked_reset() -> None:
    """DISABLED autoreset with reset_mask (partial resets), x0_hat per sub-env."""
    n = 3
    kw = {"horizon": 0.05, "autoreset_mode": AutoresetMode.DISABLED}
    ve, se = _vector(n, **kw), _sync(n, **kw)
    ve.reset(seed=[1, 2, 3])
    se.reset(seed=[1, 2, 3])
    a = np.full((n, 1), 0.4, dtype=np.float32)
    for _ in range(5):
        r1, r2 = ve.step(a), se.step(a)
        _close(r1[0], r2[0], ATOL_X_HAT, "obs")
    assert r1[3].all()
    with pytest.raises(RuntimeError, match="DISABLED"):
        ve.step(a)
    mask = np.array([True, False, True])
    x0 = np.array([[0.0, 0.0, 0.0], [9.0, 9.0, 9.0], [1.0, 2.0, 3.0]])
    o1, i1 = ve.reset(options={"reset_mask": mask, "x0_hat": x0})
    singles = se.envs
    for i in np.flatnonzero(mask):
        o, _ = singles[i].reset(options={"x0_hat": x0[i]})
        np.testing.assert_array_equal(o1[i], o)
    np.testing.assert_array_equal(i1["_x_hat"], mask)
    np.testing.assert_array_equal(o1[1], r1[0][1])  # not reset: the last estimate
    with pytest.raises(RuntimeError, match="DISABLED"):
        ve.step(a)  # sub-env 1 is still done
    ve.reset(options={"reset_mask": ~mask})
    singles[1].reset()
    for _ in range(3):
        o1 = ve.step(a)[0]
        for i, env in enumerate(singles):
            _close(o1[i], env.step(a[i])[0], ATOL_X_HAT, f"sub-env {i}")


# ------------------------------------------------------------------ API
def test_make_vec_spaces_metadata_and_info_keys() -> None:
    env = _vector(4)
    assert isinstance(env, ObservedRotorVectorEnv) and env.spec is not None
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.single_observation_space == gym.spaces.Box(-1e6, 1e6, (3,), np.float64)
    assert env.observation_space.shape == (4, 3) and env.action_space.shape == (4, 1)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs, np.full((4, 3), 3.0))  # the paper's x^(0)
    for key in ("x_hat", "estimation_error", "y_saturated", "y_saturated_steps", "state", "u"):
        assert info[f"_{key}"].all()
    obs2, rew, term, _, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs2) and rew.shape == (4,) and not term.any()
    np.testing.assert_array_equal(info["x_hat"], obs2)
    np.testing.assert_allclose(info["estimation_error"], env.states - obs2, rtol=0, atol=0)
    obs2[:] = 123.0  # returned arrays are not reused
    assert not np.any(env.step(env.action_space.sample())[0] == 123.0)
    assert env.observer is not None and env.observer.batch_shape == (4,)
    assert env.design is not None and env.x_hat.shape == (4, 3)
    env.close()


def test_gymnasium_vector_wrappers() -> None:
    env = gym.wrappers.vector.RecordEpisodeStatistics(_vector(3, horizon=0.05))
    env.reset(seed=0)
    episodes = 0
    for _ in range(12):
        _, _, _, _, info = env.step(np.zeros((3, 1), dtype=np.float32))
        if "episode" in info:
            episodes += int(info["_episode"].sum())
            assert np.all(info["episode"]["l"][info["_episode"]] == 5)
    assert episodes == 6
    norm = gym.wrappers.vector.NormalizeObservation(_vector(2))
    norm.reset(seed=0)
    assert norm.step(np.zeros((2, 1), dtype=np.float32))[0].shape == (2, 3)


def test_render_rgb_array() -> None:
    env = _vector(2, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros((2, 1), dtype=np.float32))
    frames = env.render()
    assert len(frames) == 2  # one per sub-env
    assert all(f.ndim == 3 and f.dtype == np.uint8 for f in frames)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"observer_kwargs": {"measurement": "encoders"}}, "measurement"),
        ({"observer_kwargs": {"substeps": 0}}, "substeps"),
        ({"observer_kwargs": {"x0_hat": [1.0, 2.0]}}, "x0_hat"),
        ({"observer_kwargs": {"gains": (1.0,)}}, "gains"),
        ({"num_envs": 0}, "num_envs"),
        ({"dt": -1.0}, "dt"),
        ({"autoreset_mode": "sometimes"}, "autoreset_mode"),
        ({"observer_threads": 0}, "observer_threads"),
        ({"observer_threads": 1.5}, "observer_threads"),
        ({"observer_threads": True}, "observer_threads"),
    ],
)
def test_constructor_validation(kwargs: dict[str, Any], match: str) -> None:
    kw = {"num_envs": 2, **kwargs}
    with pytest.raises(ValueError, match=match):
        ObservedRotorVectorEnv(**kw)


def test_bad_reset_options_and_actions_change_nothing() -> None:
    env = _vector(3)
    env.reset(seed=4)
    a = np.full((3, 1), 0.4, dtype=np.float32)
    env.step(a)
    x, s = env.x_hat, env.states
    for opts, match in (
        ({"x0_hat": np.zeros((2, 3))}, "x0_hat"),
        ({"x0_hat": [np.nan, 0.0, 0.0]}, "x0_hat"),
        ({"x0_hat": "abc"}, "x0_hat"),
        ({"reset_mask": np.array([1, 0, 1])}, "reset_mask"),
    ):
        with pytest.raises(ValueError, match=match):
            env.reset(options=opts)
        np.testing.assert_array_equal(env.x_hat, x)
        np.testing.assert_array_equal(env.states, s)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([[0.1], [np.nan], [0.0]], dtype=np.float32))
    np.testing.assert_array_equal(env.x_hat, x)


@pytest.mark.skipif(not implicit_kernel.jit_enabled(), reason="compares against the kernel")
def test_without_the_kernel_single_observers_give_the_same_run() -> None:
    """OBSERVERS_JIT=0: the env steps N single (numpy) observers; same estimates."""
    code = (
        "import json, numpy as np, gymnasium as gym, rotor_gym\n"
        "env = gym.make_vec('RotorFrictionObserved-v0', num_envs=3, "
        "vectorization_mode='vector_entry_point', horizon=0.1)\n"
        "assert env.observer is None\n"
        "env.reset(seed=5)\n"
        "for k in range(15):\n"
        "    o = env.step(np.full((3, 1), 0.1 * (k % 5), dtype=np.float32))[0]\n"
        "print(json.dumps(o.tolist()))\n"
    )
    env_vars = dict(os.environ, OBSERVERS_JIT="0")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env_vars
    )
    assert out.returncode == 0, out.stderr
    env = _vector(3, horizon=0.1)
    env.reset(seed=5)
    for k in range(15):
        o = env.step(np.full((3, 1), 0.1 * (k % 5), dtype=np.float32))[0]
    _close(o, json.loads(out.stdout.strip().splitlines()[-1]), ATOL_X_HAT, "fallback")


def test_encoder_measurement_solves_no_spr_design(monkeypatch: pytest.MonkeyPatch) -> None:
    """The encoder observer has its own design: the wrapper with ``measurement="encoders"``
    (as the template of the encoder vector env) neither solves nor certifies the SPR one."""
    from observers.rotor import wrapper

    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the SPR design was solved for the encoder observer")

    monkeypatch.setattr(wrapper, "rotor_design", refuse)
    monkeypatch.setattr(wrapper, "_certify", refuse)
    env = gym.make_vec(
        "RotorFrictionObservedEncoders-v0", num_envs=2, vectorization_mode="vector_entry_point"
    )
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2, 3) and env.unwrapped.design is not None
    single = wrapper.ObserverWrapper(
        gym.make("RotorFriction-v0", observe_encoders=True), measurement="encoders"
    )
    assert single.design is None and single.encoder_observer is not None
    assert single.observer is single.encoder_observer.observer
    env.close()


@pytest.mark.parametrize("env_id", [ENV_ID, "RotorFrictionObservedEncoders-v0"])
def test_unknown_reset_option_names_are_refused_changing_nothing(env_id: str) -> None:
    env, twin = (
        gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", noise_std=0.01)
        for _ in range(2)
    )
    a = np.full((3, 1), 0.4, dtype=np.float32)
    for e in (env, twin):
        e.reset(seed=3)
        e.step(a)
    name = type(env).__name__
    for bad in ({"State": np.zeros(3)}, {"x0_hat": np.zeros(3), "omega_ref": 3.0}):
        key = next(k for k in bad if k != "x0_hat")
        with pytest.raises(ValueError) as exc:
            env.reset(seed=9, options=bad)
        assert str(exc.value) == (
            f"options[{key!r}] is not a reset option of {name}; "
            "allowed: 'x0_hat', 'state', 'reset_mask'"
        )
    np.testing.assert_array_equal(env.step(a)[0], twin.step(a)[0])
    np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])
    mask = np.array([True, False, True])
    env.reset(options={"x0_hat": np.ones(3), "state": np.zeros(3), "reset_mask": mask})
    np.testing.assert_array_equal(env.states[mask], 0.0)
