"""``param_ranges`` and ``disturbance`` through every observed and policy id, single and
vector: passed through, sub-env i equal to the single env seeded s + i, and the
observers, scales and controllers kept on the nominal model (never re-designed on a
draw)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rotor_gym  # noqa: F401  (registers the ids)
from agents.envs.features import ObservationScale
from rotor_gym import DEFAULT_PARAMS

RANGES = {"Tsl": (0.8, 1.2), "Jl": (0.9, 1.1), "km": (0.9, 1.1), "bup": (0.9, 1.1)}
DIST = {"lower": {"kind": "noise", "std": 0.03, "tau": 0.2}}
IDS = [
    "RotorFrictionObserved-v0",
    "RotorFrictionObservedEncoders-v0",
    "RotorFrictionObservedTracking-v0",
    "RotorFrictionObservedIntegral-v0",
    "RotorFrictionFrameStack-v0",
    "RotorFrictionState-v0",
]
KW: dict[str, Any] = {"param_ranges": RANGES, "disturbance": DIST, "horizon": 0.3}


def _plant(env: gym.Env[Any, Any]) -> Any:
    """The RotorFrictionEnv under an env of any id."""
    base = env.unwrapped
    return getattr(base, "plant", base)


@pytest.mark.parametrize("env_id", IDS)
def test_every_id_passes_the_ranges_and_equals_its_vector_env(env_id: str) -> None:
    n = 3
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **KW)
    singles = [gym.make(env_id, **KW) for _ in range(n)]
    obs, info = venv.reset(seed=4)
    for i, e in enumerate(singles):
        o, inf = e.reset(seed=4 + i)
        np.testing.assert_allclose(obs[i], o, rtol=0, atol=1e-9)
        assert inf["params"] == _plant(e).plant_params.as_dict()  # through every wrapper
        assert _plant(e).plant_params != DEFAULT_PARAMS and _plant(e).params == DEFAULT_PARAMS
        assert info["params"]["Tsl"][i] == inf["params"]["Tsl"]
    rng = np.random.default_rng(0)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(70):
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:
                o, inf = e.reset()
                r = 0.0
                resets += 1
                assert info["_params"][i] and info["params"]["Jl"][i] == inf["params"]["Jl"]
            else:
                o, r, _, _, inf = e.step(a[i])
                np.testing.assert_array_equal(info["disturbance"][i], inf["disturbance"])
            np.testing.assert_allclose(obs[i], o, rtol=0, atol=1e-9)
            assert abs(float(rew[i]) - float(r)) <= 1e-12
        done = term | trunc
    assert resets == 2 * n
    venv.close()


def test_observers_stay_on_the_nominal_model(monkeypatch: pytest.MonkeyPatch) -> None:
    """The SPR and encoder observers (single and vector) and the policy scales are the
    nominal env's; no reset designs anything again (the design functions are made to fail
    after construction)."""
    ref = gym.make("RotorFrictionObserved-v0").unwrapped.wrapper
    ref_enc = gym.make("RotorFrictionObservedEncoders-v0").unwrapped.wrapper
    envs = {
        "spr": gym.make("RotorFrictionObserved-v0", **KW),
        "encoders": gym.make("RotorFrictionObservedEncoders-v0", **KW),
        "policy": gym.make("RotorFrictionObservedIntegral-v0", **KW),
    }
    vec = gym.make_vec(
        "RotorFrictionObserved-v0", num_envs=2, vectorization_mode="vector_entry_point", **KW
    )
    vec_enc = gym.make_vec(
        "RotorFrictionObservedEncoders-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        **KW,
    )
    pol = gym.make_vec(
        "RotorFrictionObservedIntegral-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        **KW,
    )

    def no_design(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("an observer was designed again")

    import observers.rotor.encoders as enc_mod
    import observers.rotor.model as model_mod
    import observers.rotor.spr_estimator as spr_mod
    import observers.rotor.wrapper as wrapper_mod

    for mod, name in [
        (wrapper_mod, "rotor_design"),
        (spr_mod, "rotor_design"),
        (model_mod, "rotor_design"),
        (enc_mod, "encoder_design"),
    ]:
        monkeypatch.setattr(mod, name, no_design)
    spr, enc = envs["spr"].unwrapped.wrapper, envs["encoders"].unwrapped.wrapper
    observers = (spr.observer, enc.observer)
    for seed in range(3):
        infos = {k: e.reset(seed=seed)[1] for k, e in envs.items()}
        assert infos["spr"]["params"] != DEFAULT_PARAMS.as_dict()
        vec.reset(seed=seed)
        vec_enc.reset(seed=seed)
        pol.reset(seed=seed)
        for e in envs.values():
            e.step(np.array([0.4], dtype=np.float32))
    assert (spr.observer, enc.observer) == observers  # the same objects
    assert spr.nominal_params == DEFAULT_PARAMS and enc.nominal_params == DEFAULT_PARAMS
    for got, want in ((spr, ref), (enc, ref_enc)):
        np.testing.assert_array_equal(got.observer.L, want.observer.L)
        np.testing.assert_array_equal(got.observer.K, want.observer.K)
        np.testing.assert_array_equal(got.observer.system.A, want.observer.system.A)
    np.testing.assert_array_equal(vec.unwrapped.design.L, ref.design.L)
    np.testing.assert_array_equal(vec_enc.unwrapped.design.L, ref_enc.encoder_observer.design.L)
    nominal_scale = ObservationScale(DEFAULT_PARAMS)
    assert pol.unwrapped.scale.speed == nominal_scale.speed
    feat = envs["policy"]
    while not hasattr(feat, "scale"):
        feat = feat.env
    assert feat.scale.speed == nominal_scale.speed and feat.scale.twist == nominal_scale.twist


def test_policy_vector_env_takes_plant_params() -> None:
    plant = [DEFAULT_PARAMS.replace(Tsl=0.15), DEFAULT_PARAMS.replace(Tsl=0.18)]
    venv = gym.make_vec(
        "RotorFrictionObservedTracking-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        plant_params=plant,
        horizon=0.2,
    )
    obs, _ = venv.reset(seed=1)
    for i, p in enumerate(plant):
        single = gym.make(
            "RotorFrictionObservedTracking-v0",
            params=p,
            horizon=0.2,
            nominal_params=DEFAULT_PARAMS,
        )
        o, _ = single.reset(seed=1 + i)
        np.testing.assert_allclose(obs[i], o, rtol=0, atol=1e-9)
    assert venv.unwrapped.params == DEFAULT_PARAMS
