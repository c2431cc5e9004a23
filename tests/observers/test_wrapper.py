"""Tests of observers.rotor.wrapper (ObserverWrapper, ObservedRotorEnv) on RotorFriction-v0."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rotor_gym  # noqa: F401  (registers RotorFriction-v0)
from observers import PAPER_K, PAPER_L, InfeasibleDesignError, ObserverWrapper, rotor_design
from rotor_gym import RotorParams

PAPER_ACTION = np.array([0.4], dtype=np.float32)  # u = 2 V


def _make(**kwargs):
    return ObserverWrapper(gym.make("RotorFriction-v0", dt=0.01), **kwargs)


def _run(env, n=2000):
    env.reset(options={"state": [0.0, 0.0, 0.0]})
    err = [np.linalg.norm(env.step(PAPER_ACTION)[4]["estimation_error"]) for _ in range(n)]
    return np.array(err)


def test_check_env_passes_without_warnings():
    env = _make()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    # gymnasium always notes that a wrapped env differs from env.unwrapped; nothing else
    others = [w for w in caught if "different from the unwrapped" not in str(w.message)]
    assert others == [], [str(w.message) for w in others]
    assert len(caught) <= 1


def test_spaces_reset_and_info():
    env = _make()
    assert env.observation_space == gym.spaces.Box(-1e6, 1e6, (3,), np.float64)
    obs, info = env.reset(seed=0, options={"state": [0.1, 0.0, 0.0]})
    np.testing.assert_array_equal(obs, [3.0, 3.0, 3.0])
    assert obs.dtype == np.float64 and obs in env.observation_space
    np.testing.assert_array_equal(info["estimation_error"], info["state"] - obs)
    obs, info = env.reset(options={"x0_hat": [1.0, 2.0, -1.0], "state": [0.0, 0.0, 0.0]})
    np.testing.assert_array_equal(obs, [1.0, 2.0, -1.0])
    np.testing.assert_array_equal(info["state"], [0.0, 0.0, 0.0])  # env options still used
    obs, _, _, _, info = env.step(PAPER_ACTION)
    np.testing.assert_array_equal(info["x_hat"], obs)
    np.testing.assert_array_equal(info["estimation_error"], info["state"] - obs)
    assert info["u"] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="x0_hat"):
        env.reset(options={"x0_hat": [1.0, np.nan, 0.0]})


def test_bad_action_raises_before_any_state_change():
    env = _make()
    env.reset(options={"state": [0.0, 0.0, 0.0]})
    env.step(PAPER_ACTION)
    x_hat = env.observer.x_hat
    state = env.unwrapped.state
    for bad in (np.array([np.nan], np.float32), np.zeros(2, np.float32)):
        with pytest.raises(ValueError):
            env.step(bad)
        np.testing.assert_array_equal(env.observer.x_hat, x_hat)
        np.testing.assert_array_equal(env.unwrapped.state, state)


def test_default_design_is_cached():
    a, b = _make(), _make()
    assert a.design is not None and a.design is b.design
    assert a.design is rotor_design(RotorParams())
    c = _make(nominal_params=RotorParams(Jl=0.04))
    assert c.design is not a.design and c.design.P[2, 2] == pytest.approx(0.04)


def test_paper_experiment_through_wrapper():
    err = _run(_make())
    late = err[999:]  # samples at t = 10 ... 20 s
    assert np.median(late) <= 1e-6  # measured 7.5e-7
    assert np.max(late) <= 5e-5  # measured 1.0e-5
    assert err[0] > 1.0  # starts from |e(0)| = sqrt(27)


def test_user_gains_paper():
    env = _make(gains=(PAPER_L, PAPER_K))
    # certified by default: the paper's gains are SPR, best certified rate 1.26 1/s
    assert env.design is not None and env.design.report.is_spr
    np.testing.assert_array_equal(env.design.L, PAPER_L)
    assert env.design.decay_rate == pytest.approx(1.26, abs=0.01)
    assert _make(gains=(PAPER_L, PAPER_K)).design is env.design  # cached per gains
    np.testing.assert_array_equal(env.observer.L, PAPER_L)
    err = _run(env, n=1500)
    assert np.median(err[999:]) < 1e-5


def test_user_gains_not_spr_are_refused_unless_opted_out():
    # L = 0, K = 0: A~ has the unstable pair 0.30 +- 1.46j, so no P certifies (6)
    zero = (np.zeros((3, 1)), np.zeros((1, 1)))
    base = gym.make("RotorFriction-v0", dt=0.01)
    with pytest.raises(InfeasibleDesignError, match="certify=False"):
        ObserverWrapper(base, gains=zero)
    env = _make(gains=zero, certify=False)  # explicit opt-out: used unchecked
    assert env.design is None
    np.testing.assert_array_equal(env.observer.L, zero[0])
    with pytest.raises(ValueError, match="certify"):
        _make(gains=zero, certify="no")
    with pytest.raises(ValueError, match="decay_rate"):
        _make(gains=zero, decay_rate=2.0)  # would be silently ignored
    with pytest.raises(ValueError):
        _make(gains=(np.full((3, 1), np.nan), np.zeros((1, 1))))


def test_saturated_y_is_flagged_and_counted():
    env = _make()
    _, info = env.reset(options={"state": [55.0, 0.0, 0.0]})  # twist beyond the sensor
    assert info["y_saturated"] and info["y_saturated_steps"] == 1
    assert info["state"][0] > 50.0 and env.observer.x_hat[0] == 3.0  # y read as 50
    for k in range(3):
        _, _, _, _, info = env.step(np.array([0.0], np.float32))
        assert info["y_saturated"] and info["y_saturated_steps"] == k + 2
    assert env.y_saturated_steps == 4
    _, info = env.reset(options={"state": [0.0, 0.0, 0.0]})  # the count is per episode
    assert not info["y_saturated"] and info["y_saturated_steps"] == 0
    _, _, _, _, info = env.step(PAPER_ACTION)
    assert not info["y_saturated"] and info["y_saturated_steps"] == 0


def test_model_mismatch_bounded_not_zero():
    env = _make(nominal_params=RotorParams(Jl=0.0326 * 1.1))
    err = _run(env, n=1500)
    assert 1e-3 < np.median(err[999:]) < 0.5  # biased by the 10% inertia error, bounded


def test_wrapper_bad_arguments():
    with pytest.raises(ValueError, match="x0_hat"):
        _make(x0_hat=[0.0, 0.0])
    with pytest.raises(ValueError, match="gains"):
        _make(gains=PAPER_L)
    with pytest.raises(ValueError, match="nominal_params"):
        _make(nominal_params={"Jl": 1.0})
    with pytest.raises(ValueError, match="params"):
        ObserverWrapper(gym.make("CartPole-v1"))


def test_observed_env_id_passes_checkers_with_zero_warnings() -> None:
    import warnings

    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    from observers import ObservedRotorEnv, ObserverWrapper

    env = gym.make("RotorFrictionObserved-v0", observer_kwargs={"substeps": 4})
    assert isinstance(env.unwrapped, ObservedRotorEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not a single warning, not even the wrapper notice
        gym_check(env.unwrapped)
        sb3_check(env, warn=True)
    # the same numbers as the wrapper on the same plant
    a = np.array([0.4], np.float32)
    wrapped = ObserverWrapper(gym.make("RotorFriction-v0"), substeps=4)
    o1, _ = env.reset(seed=5)
    o2, _ = wrapped.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    for _ in range(50):
        o1, r1, _, _, i1 = env.step(a)
        o2, r2, _, _, i2 = wrapped.step(a)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(i1["estimation_error"], i2["estimation_error"])
    assert r1 == r2


def test_observer_wrapper_is_the_estimator_wrapper_with_the_spr_estimator() -> None:
    """ObserverWrapper specialises EstimatorObservation: the same SPR estimate through
    either, and only the saturation flags added to info."""
    from observers import EstimatorObservation, SPREstimator

    spr = _make(substeps=4)
    assert isinstance(spr, EstimatorObservation) and isinstance(spr.estimator, SPREstimator)
    assert spr.observer is spr.estimator.observer and spr.design is spr.estimator.design
    plain = EstimatorObservation(
        gym.make("RotorFriction-v0", dt=0.01), SPREstimator(spr.nominal_params, 0.01, substeps=4)
    )
    (o1, i1), (o2, i2) = spr.reset(seed=5), plain.reset(seed=5)
    for _ in range(50):
        np.testing.assert_array_equal(o1, o2)
        assert set(i1) - set(i2) == {"y_saturated", "y_saturated_steps"}
        assert all(np.array_equal(i1[k], i2[k]) for k in i2)
        o1, _, _, _, i1 = spr.step(PAPER_ACTION)
        o2, _, _, _, i2 = plain.step(PAPER_ACTION)


def test_one_estimator_factory() -> None:
    """The table of estimator types is observers.rotor.factory's; the ablation and the
    policy envs use it (agents.envs without importing agents.ablation)."""
    import subprocess
    import sys

    import agents.ablation.estimators as ablation
    import agents.envs
    from observers.rotor import factory

    assert ablation.OBSERVERS is factory.ESTIMATORS
    assert ablation.build_estimator is factory.build_estimator is agents.envs.build_estimator
    est = factory.build_estimator("numdiff", {"cutoff_hz": 10.0}, RotorParams(), 0.01)
    assert est.measurement == "encoders"
    with pytest.raises(ValueError, match="unknown estimator"):
        factory.build_estimator("kalmanish", None, RotorParams(), 0.01)
    with pytest.raises(ValueError, match="has no options"):
        factory.build_estimator("ekf", {"gain": 1.0}, RotorParams(), 0.01)
    code = (
        "import sys, gymnasium as gym, rotor_gym, agents.envs, agents.vector_envs\n"
        "assert 'observers' not in sys.modules  # imported on first use\n"
        # the torque ids need an estimator of the disc torques
        "for i, spec in agents.envs.POLICY_ENVS.items():\n"
        "    name = 'encoder' if spec.torques else 'luenberger'\n"
        "    gym.make(i, horizon=0.1, observer_kwargs=None if 'Obs' not in i else\n"
        "             {'estimator': name}).reset(seed=0)\n"
        "bad = [m for m in sys.modules if m.startswith(('agents.ablation', 'torch'))]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def _observed_pair(kind: str) -> tuple[gym.Env, gym.Env]:
    from observers import EstimatorObservation
    from observers.rotor.factory import build_estimator

    def make() -> gym.Env:
        if kind == "spr":
            return gym.make("RotorFrictionObserved-v0", noise_std=0.01)
        plant = gym.make("RotorFriction-v0", noise_std=0.01)
        base = plant.unwrapped
        return EstimatorObservation(plant, build_estimator(kind, None, base.params, base.dt))

    return make(), make()


@pytest.mark.parametrize("kind", ["spr", "luenberger"])
def test_unknown_reset_option_names_are_refused_changing_nothing(kind: str) -> None:
    env, twin = _observed_pair(kind)
    for e in (env, twin):
        e.reset(seed=3)
        e.step(PAPER_ACTION)
    allowed = "allowed: 'x0_hat', 'omega_ref', 'state'"
    for bad in ({"State": [0.0, 0.0, 0.0]}, {"x0_hat": [1.0, 1.0, 1.0], "x0hat": [0.0] * 3}):
        with pytest.raises(ValueError, match=r"options\['(State|x0hat)'\] is not a reset option"):
            env.reset(seed=9, options=bad)
        with pytest.raises(ValueError, match=allowed):
            env.reset(seed=9, options=bad)
    np.testing.assert_array_equal(env.step(PAPER_ACTION)[0], twin.step(PAPER_ACTION)[0])
    np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])
    # every key of the layers below is accepted
    _, info = env.reset(
        options={"x0_hat": [0.5, 0.5, 0.5], "state": [0.1, 0.0, 0.0], "omega_ref": 3.0}
    )
    np.testing.assert_array_equal(info["state"], [0.1, 0.0, 0.0])
    base = env.unwrapped
    assert getattr(base, "plant", base).omega_ref == 3.0


def test_an_env_without_declared_option_names_gets_its_options_unchecked() -> None:
    from observers import EstimatorObservation
    from observers.rotor.factory import build_estimator
    from rotor_gym.envs.rotor_friction import RotorFrictionEnv

    class Foreign(RotorFrictionEnv):
        reset_option_keys = None  # type: ignore[assignment]  # declares nothing

        def reset(self, *, seed=None, options=None):  # type: ignore[no-untyped-def]
            options = dict(options or {})
            self.seen = options.pop("mine", None)
            return super().reset(seed=seed, options=options)

    plant = Foreign()
    env = EstimatorObservation(plant, build_estimator("luenberger", None, plant.params, plant.dt))
    assert env.reset_option_keys is None
    env.reset(options={"mine": 1})
    assert plant.seen == 1
