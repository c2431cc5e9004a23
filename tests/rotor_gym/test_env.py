"""Contracts of RotorFriction-v0: env checkers, determinism, pickling, bad input."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import rotor_gym
from rotor_gym import RotorParams
from rotor_gym.envs.rotor_friction import RotorFrictionEnv
from rotor_gym.simulation import simulate

A_PAPER = np.array([0.4], dtype=np.float32)  # u = 2 V

VARIANTS = [
    {},
    {"noise_std": 1e-3, "quantization": 2 * np.pi / 2000},
    {"observe_encoders": True, "quantization": 2 * np.pi / 4000},
    {"dt": 0.05, "omega_ref": 5.0, "params": RotorParams(Tsl=0.2)},
    {"render_mode": "rgb_array"},
]


@pytest.mark.parametrize("kwargs", VARIANTS)
def test_gymnasium_check_env_no_warnings(kwargs: dict) -> None:
    env = gym.make("RotorFriction-v0", **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("kwargs", VARIANTS[:3])
def test_sb3_check_env_no_warnings(kwargs: dict) -> None:
    env = gym.make("RotorFriction-v0", **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)


def test_accurate_integrator_passes_checker_and_matches_event_mode() -> None:
    env = gym.make("RotorFriction-v0", integrator="accurate").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    fast = gym.make("RotorFriction-v0").unwrapped
    for e in (env, fast):
        e.reset(options={"state": [0.0, 0.0, 0.0]})
    for _ in range(150):
        _, _, _, _, i1 = env.step(A_PAPER)
        _, _, _, _, i2 = fast.step(A_PAPER)
    np.testing.assert_allclose(i1["state"], i2["state"], atol=1e-6)
    np.testing.assert_allclose(env.angles, fast.angles, atol=1e-6)  # theta_l integrated too
    assert fast.angles[1] > 0.1  # the lower disc has turned


def test_spaces_and_observation_is_only_y() -> None:
    env = gym.make("RotorFriction-v0")
    assert env.action_space == gym.spaces.Box(-1, 1, (1,), np.float32)
    assert env.observation_space.shape == (1,) and env.observation_space.dtype == np.float64
    assert np.all(np.isfinite(env.observation_space.high))
    obs, info = env.reset(seed=0, options={"state": [0.3, 1.2, 0.7]})
    assert obs.shape == (1,) and obs[0] == 0.3
    assert info["state"].dtype == np.float64 and info["state"].shape == (3,)
    np.testing.assert_array_equal(info["state"], [0.3, 1.2, 0.7])
    assert info["stuck"] is False
    obs, _, _, _, info = env.step(A_PAPER)
    assert obs[0] == info["state"][0]  # y = x1, nothing else


def test_env_reproduces_the_paper_open_loop() -> None:
    env = gym.make("RotorFriction-v0")
    _, info = env.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})
    assert info["stuck"]
    states, stuck = [info["state"]], [info["stuck"]]
    truncated, n = False, 0
    while not truncated:
        _, r, terminated, truncated, info = env.step(A_PAPER)
        assert not terminated and -0.01 <= r <= 1.0
        states.append(info["state"])
        stuck.append(info["stuck"])
        n += 1
    assert n == 2000 and info["time"] == pytest.approx(20.0)  # 20 s horizon
    X = np.array(states)
    u = 5.0 * float(A_PAPER[0])  # the float32 action is 2 V up to 3e-8
    np.testing.assert_allclose(X, simulate(np.zeros(3), np.full(2000, u), 0.01), atol=1e-12)
    s = np.array(stuck[1000:])
    assert s.any() and (~s).any()  # stick-slip: exact zero alternates with slip
    assert np.all(X[1000:][s, 2] == 0.0) and np.all(X[1000:][~s, 2] > 0.0)


def test_seeded_determinism_and_default_start() -> None:
    def rollout(seed: int) -> np.ndarray:
        env = gym.make("RotorFriction-v0", noise_std=0.01)
        obs, info = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [np.concatenate([obs, info["state"]])]
        for _ in range(100):
            obs, _, _, _, info = env.step(env.action_space.sample())
            out.append(np.concatenate([obs, info["state"]]))
        return np.array(out)

    a, b, c = rollout(7), rollout(7), rollout(8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # documented start distribution: at rest, stuck, |x1| <= 1, |x2| <= 0.5
    env = gym.make("RotorFriction-v0")
    for seed in range(20):
        _, info = env.reset(seed=seed)
        x = info["state"]
        assert info["stuck"] and abs(x[0]) <= 1.0 and abs(x[1]) <= 0.5 and x[2] == 0.0


def test_pickle_round_trip_mid_episode() -> None:
    env = gym.make("RotorFriction-v0", noise_std=0.01, render_mode="rgb_array")
    env.reset(seed=3)
    for _ in range(50):
        env.step(A_PAPER)
    env.render()
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(50):
        o1, r1, _, _, i1 = env.step(A_PAPER)
        o2, r2, _, _, i2 = clone.step(A_PAPER)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(i1["state"], i2["state"])
        assert r1 == r2


@pytest.mark.parametrize(
    "action",
    [
        np.array([np.nan], np.float32),
        np.array([np.inf], np.float32),
        np.array([0.1, 0.2], np.float32),
        np.zeros((1, 1, 2)),
        "half",
    ],
)
def test_bad_action_raises_and_leaves_state_unchanged(action: object) -> None:
    env = gym.make("RotorFriction-v0").unwrapped
    env.reset(seed=0, options={"state": [1.0, 2.0, 0.5]})
    env.step(A_PAPER)
    before = (env.state.copy(), env.angles, env.time)
    with pytest.raises(ValueError):
        env.step(action)  # type: ignore[arg-type]
    assert np.array_equal(env.state, before[0]) and env.angles == before[1]
    assert env.time == before[2]


def test_actions_are_clipped_to_the_hardware_limit() -> None:
    env = gym.make("RotorFriction-v0").unwrapped
    env.reset(options={"state": [0.0, 0.0, 0.0]})
    _, _, _, _, info = env.step(np.array([3.0], np.float32))
    assert info["u"] == 5.0


def test_bad_reset_options_and_constructor_args() -> None:
    env = gym.make("RotorFriction-v0")
    with pytest.raises(ValueError, match="state"):
        env.reset(options={"state": [0.0, np.nan, 0.0]})
    with pytest.raises(ValueError, match="state"):
        env.reset(options={"state": [0.0, 0.0]})
    for kwargs, field in [
        ({"dt": 0.0}, "dt"),
        ({"dt": np.nan}, "dt"),
        ({"noise_std": -1.0}, "noise_std"),
        ({"quantization": -1e-3}, "quantization"),
        ({"horizon": 0}, "horizon"),
        ({"omega_ref": np.inf}, "omega_ref"),
        ({"integrator": "euler"}, "integrator"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"params": {"Ju": 1.0}}, "params"),
    ]:
        with pytest.raises(ValueError, match=field):
            RotorFrictionEnv(**kwargs)


def test_reset_can_change_the_set_point() -> None:
    env = gym.make("RotorFriction-v0").unwrapped
    env.reset(options={"state": [0.0, 3.0, 3.0], "omega_ref": 3.0})
    _, r, _, _, info = env.step(np.array([0.0], np.float32))
    assert env.omega_ref == 3.0
    assert r == pytest.approx(np.exp(-0.5 * (info["state"][2] - 3.0) ** 2))
    with pytest.raises(ValueError, match="omega_ref"):
        env.reset(options={"omega_ref": "fast"})


def test_quantization_models_incremental_encoders() -> None:
    q = 2 * np.pi / 2000
    env = gym.make("RotorFriction-v0", quantization=q, observe_encoders=True).unwrapped
    obs, _ = env.reset(options={"state": [0.0, 0.0, 0.0]})
    for _ in range(300):
        obs, _, _, _, info = env.step(A_PAPER)
    y, th_u, th_l = obs
    assert y == pytest.approx(th_u - th_l)
    for th in (th_u, th_l):
        assert abs(th / q - round(th / q)) < 1e-6  # whole encoder increments
    assert abs(y - info["state"][0]) <= 2 * q
    true_u, true_l = env.angles
    assert 0 <= true_u - th_u < q + 1e-12 and 0 <= true_l - th_l < q + 1e-12


def test_render_rgb_array() -> None:
    env = gym.make("RotorFriction-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step(A_PAPER)
    frame = env.render()
    assert frame.shape == (400, 640, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # something was drawn
    env.close()


def test_import_is_light_and_string_id_registers() -> None:
    code = (
        "import sys, gymnasium as gym\n"
        "env = gym.make('rotor_gym:RotorFriction-v0')\n"
        "env.reset(seed=0)\n"
        "heavy = [m for m in ('torch', 'cvxpy', 'stable_baselines3') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert rotor_gym.ENV_ID in gym.registry


def test_render_human_on_a_dummy_display(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # no screen on CI: SDL's dummy video
    env = gym.make("RotorFriction-v0", render_mode="human")
    env.reset(seed=0)
    for _ in range(3):
        env.step(A_PAPER)
    assert env.render() is None  # human mode draws to the window, returns nothing
    env.close()


@pytest.mark.parametrize(
    ("module", "forbidden"),
    [
        ("rotor_gym", ("observers", "agents", "torch", "cvxpy", "stable_baselines3")),
        ("observers", ("agents", "torch", "stable_baselines3", "rotor_gym.envs.rotor_friction")),
    ],
)
def test_package_arrows_point_one_way(module: str, forbidden: tuple[str, ...]) -> None:
    code = (
        f"import sys, {module}\n"
        f"bad = [m for m in {forbidden!r} if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


# ------------------------------------------------- stiff parameters, atomic rejection
def test_rejected_reset_changes_nothing() -> None:
    """A bad option rejects the whole reset: the set-point, state and RNG stay."""
    env = RotorFrictionEnv()
    env.reset(seed=3, options={"state": [0.5, 0.1, 0.0]})
    env.step(A_PAPER)
    before = (env.state, env.omega_ref, env.time, env.np_random.bit_generator.state)
    for options in (
        {"omega_ref": 7.0, "state": [np.nan, 0.0, 0.0]},
        {"omega_ref": True},
        {"omega_ref": 2.0, "state": {"x1": 0.0}},
        {"state": "0 0 0"},
        {"state": [0.0, 0.0, 1j]},
    ):
        with pytest.raises(ValueError, match=r"options\['(omega_ref|state)'\]"):
            env.reset(seed=11, options=options)
        assert np.array_equal(env.state, before[0]) and env.omega_ref == before[1]
        assert env.time == before[2] and env.np_random.bit_generator.state == before[3]
    with pytest.raises(ValueError, match="options"):
        env.reset(options=[("state", [0, 0, 0])])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "action",
    [
        np.array([0.5 + 0.5j]),
        np.array(["0.5"]),
        np.array([True]),
        {"u": 0.5},
        [True],
        0.5j,
    ],
)
def test_actions_of_the_wrong_kind_are_refused(action: object) -> None:
    env = RotorFrictionEnv()
    env.reset(seed=0)
    before = env.state
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning: refused before any conversion
        with pytest.raises(ValueError, match="action"):
            env.step(action)  # type: ignore[arg-type]
    assert np.array_equal(env.state, before) and env.time == 0.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"omega_ref": True}, "omega_ref"),
        ({"dt": "0.01"}, "dt"),
        ({"noise_std": 1j}, "noise_std"),
        ({"observe_encoders": "no"}, "observe_encoders"),
        ({"observe_encoders": 1}, "observe_encoders"),
        ({"horizon": {"s": 20}}, "horizon"),
        ({"integrator": 3}, "integrator"),
    ],
)
def test_constructor_coercion_policy(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        RotorFrictionEnv(**kwargs)


def test_env_raises_instead_of_observing_a_non_finite_state(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The step rule keeps every valid RotorParams finite; should a state still become
    non-finite, step raises and leaves the last finite state in place."""
    env = RotorFrictionEnv()
    env.reset(seed=0)
    before = env.state
    monkeypatch.setattr(env._stepper, "step", lambda *a: (np.inf, 0.0, np.nan, 0.0))
    with pytest.raises(FloatingPointError, match="non-finite"):
        env.step(A_PAPER)
    assert np.array_equal(env.state, before) and env.time == 0.0


def test_stiff_params_stay_finite_in_the_env() -> None:
    """Ju = 0.007 with random actions: a fixed 10 ms step goes non-finite (at step 1533,
    the observation reading -50); the shorter sub-steps keep the states finite."""
    env = RotorFrictionEnv(params=RotorParams(Ju=0.007))
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(1600):
        _, r, _, _, info = env.step(env.action_space.sample())
        assert np.all(np.isfinite(info["state"])) and np.isfinite(r)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 1e4}, r"dt = 10000\.0 s needs 1e\+06 sub-steps"),
        ({"max_step": 1e-12}, r"sub-steps of at most 1e-12 s"),
        ({"max_step": 1e-300}, r"at most 100000 per control period"),
    ],
)
def test_too_many_substeps_are_refused_at_construction(kwargs: dict, match: str) -> None:
    """Bounded work per step: both envs refuse a period of more than 100,000 sub-steps,
    naming dt and max_step, before anything is built."""
    with pytest.raises(ValueError, match=match):
        gym.make("RotorFriction-v0", **kwargs)
    with pytest.raises(ValueError, match=match):
        gym.make_vec("RotorFriction-v0", 2, vectorization_mode="vector_entry_point", **kwargs)


def test_tiny_dt_steps() -> None:
    env = gym.make("RotorFriction-v0", dt=1e-70, horizon=1e-68)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0], dtype=np.float32))
    assert np.isfinite(info["state"]).all()


@pytest.mark.parametrize("state", [[1e78, 0.0, 0.0], [0.0, 0.0, 1e300], [0.0, -1.0001e4, 0.0]])
def test_states_beyond_the_physical_range_are_refused_by_both_envs(state: list) -> None:
    """One behaviour for single and vector env: a start state beyond +-1e4 is refused at
    reset (nothing changes), a state within it steps to a finite state."""
    env = gym.make("RotorFriction-v0")
    env.reset(seed=0)
    before = env.unwrapped.state
    with pytest.raises(ValueError, match=r"options\['state'\] must lie within"):
        env.reset(options={"state": state})
    np.testing.assert_array_equal(env.unwrapped.state, before)
    vec = gym.make_vec("RotorFriction-v0", 2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match=r"options\['state'\] must lie within"):
        vec.reset(options={"state": state})
    edge = np.clip(state, -1e4, 1e4)
    for e in (env, vec):
        e.reset(options={"state": edge})
        obs = e.step(np.zeros(e.action_space.shape, dtype=np.float32))[0]
        assert np.isfinite(obs).all()


def test_episode_length_is_bounded() -> None:
    with pytest.raises(ValueError, match=r"horizon / dt = 1e\+300 / 1e-10"):
        gym.make("RotorFriction-v0", horizon=1e300, dt=1e-10)


def test_the_shells_take_a_task_or_its_arguments() -> None:
    from rotor_gym.task import RotorTask

    task = RotorTask(dt=0.02, omega_ref=2.0)
    env = gym.make("RotorFriction-v0", task=task)
    assert env.unwrapped.task is task and env.unwrapped.dt == 0.02
    vec = gym.make_vec("RotorFriction-v0", 2, vectorization_mode="vector_entry_point", task=task)
    assert vec.unwrapped.task is task
    assert gym.make("RotorFriction-v0", dt=0.02, omega_ref=2.0).unwrapped.task == task
    with pytest.raises(ValueError, match="not both"):
        gym.make("RotorFriction-v0", task=task, dt=0.01)
    with pytest.raises(ValueError, match="task must be a RotorTask"):
        gym.make("RotorFriction-v0", task={"dt": 0.01})
    with pytest.raises(TypeError, match=r"unexpected argument\(s\) \['dtt'\]"):
        gym.make("RotorFriction-v0", dtt=0.01)


def test_unknown_reset_option_names_are_refused_changing_nothing() -> None:
    env, twin = RotorFrictionEnv(noise_std=0.01), RotorFrictionEnv(noise_std=0.01)
    for e in (env, twin):
        e.reset(seed=3)
        e.step(A_PAPER)
    for bad in ({"State": [0.0, 0.0, 0.0]}, {"state": [0.0, 0.0, 0.0], "x0_hat": [1.0] * 3},
                {"omega_ref": 2.0, "other": None}):  # fmt: skip
        key = next(k for k in bad if k not in ("state", "omega_ref"))
        with pytest.raises(ValueError) as exc:
            env.reset(seed=9, options=bad)
        assert str(exc.value) == (
            f"options[{key!r}] is not a reset option of RotorFriction-v0; "
            "allowed: 'omega_ref', 'state'"
        )
    assert env.reset_option_keys == ("omega_ref", "state")
    assert env.omega_ref == twin.omega_ref and np.array_equal(env.state, twin.state)
    np.testing.assert_array_equal(env.step(A_PAPER)[0], twin.step(A_PAPER)[0])  # same noise
    np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])  # same RNG
