"""Randomised physics (``param_ranges``) and per-sub-env parameters (``plant_params``):
draws from the env's RNG, reproducible and equal between the single and the vector env,
the drawn parameters simulated, the observers kept on the nominal model, bad ranges
refused before anything changes."""

from __future__ import annotations

import json
import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import rotor_gym  # noqa: F401  (registers the ids)
from rotor_gym import DEFAULT_PARAMS, RotorParams
from rotor_gym.envs.rotor_friction import RotorFrictionEnv
from rotor_gym.envs.vector import RotorFrictionVectorEnv
from rotor_gym.randomization import RANDOMIZABLE, ParamRanges, check_box

RANGES = {"Tsl": (0.8, 1.2), "T2": (0.8, 1.2), "Jl": (0.9, 1.1), "km": (0.9, 1.1)}
DIST = {
    "upper": {"kind": "constant", "range": [-0.2, 0.2]},
    "lower": {"kind": "noise", "std": 0.05, "tau": 0.3},
}
ALL = {f: (0.9, 1.1) for f in RANDOMIZABLE}


def _vector(n: int, **kw: Any) -> RotorFrictionVectorEnv:
    env = gym.make_vec(
        "RotorFriction-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw
    )
    assert isinstance(env, RotorFrictionVectorEnv)
    return env


# ------------------------------------------------------------------ the single env
def test_draws_per_reset_from_the_env_rng_reproducibly() -> None:
    env = gym.make("RotorFriction-v0", param_ranges=RANGES)
    _, info = env.reset(seed=3)
    p = info["params"]
    assert json.loads(json.dumps(p)) == p and all(type(v) is float for v in p.values())
    assert RotorParams(**p) == env.unwrapped.plant_params
    for f in RotorParams().as_dict():
        lo, hi = RANGES.get(f, (1.0, 1.0))
        ratio = p[f] / getattr(DEFAULT_PARAMS, f)
        assert lo <= ratio <= hi, f
    assert env.unwrapped.params == DEFAULT_PARAMS  # the nominal model stays
    seen = {env.reset()[1]["params"]["Tsl"] for _ in range(5)} | {p["Tsl"]}
    assert len(seen) == 6  # a new draw at every reset
    assert env.reset(seed=3)[1]["params"] == p  # the seed reproduces it
    assert gym.make("RotorFriction-v0", param_ranges=RANGES).reset(seed=3)[1]["params"] == p
    _, _, _, _, step_info = env.step(np.zeros(1, dtype=np.float32))
    assert "params" not in step_info  # steps stay cheap: env.unwrapped.plant_params


def test_the_drawn_parameters_are_simulated() -> None:
    """An episode with drawn parameters is bit for bit the env made with them; the start
    state is drawn before the factors, so it is the nominal env's for the same seed."""
    rnd = RotorFrictionEnv(param_ranges=RANGES)
    nominal = RotorFrictionEnv()
    o1, info = rnd.reset(seed=8)
    o0, _ = nominal.reset(seed=8)
    np.testing.assert_array_equal(o1, o0)
    fixed = RotorFrictionEnv(params=RotorParams(**info["params"]))
    fixed.reset(options={"state": info["state"]})
    rng = np.random.default_rng(1)
    differs = False
    for _ in range(300):
        a = rng.uniform(-1, 1, 1).astype(np.float32)
        s1, s2, s0 = (
            rnd.step(a)[4]["state"],
            fixed.step(a)[4]["state"],
            nominal.step(a)[4]["state"],
        )
        np.testing.assert_array_equal(s1, s2)
        differs |= not np.array_equal(s1, s0)
    assert differs


def test_accurate_integrator_uses_the_drawn_parameters() -> None:
    kw = {"param_ranges": {"Tsl": (1.3, 1.3)}, "horizon": 0.5}
    fast, slow = RotorFrictionEnv(**kw), RotorFrictionEnv(integrator="accurate", **kw)
    for e in (fast, slow):
        e.reset(seed=2, options={"state": [2.0, 0.0, 0.0]})  # stuck only with Tsl x 1.3
    for _ in range(20):
        a = np.array([0.4], dtype=np.float32)
        s1, s2 = fast.step(a)[4]["state"], slow.step(a)[4]["state"]
        assert np.abs(s1 - s2).max() <= 1e-6
    assert s1[2] == 0.0 and s2[2] == 0.0


def test_stiff_draws_shorten_the_sub_steps() -> None:
    """The sub-step rule follows the drawn parameters: the box's stiffest corner sets the
    task's bound, and each episode's stepper its own h_max."""
    env = RotorFrictionEnv(params=DEFAULT_PARAMS.replace(Jl=2e-4), param_ranges={"Jl": (0.5, 1.0)})
    env.reset(seed=0)
    p = env.plant_params
    assert env._stepper.h_max == pytest.approx(min(0.01, 0.1 / p.stiffness))
    assert env._stepper.h_max < 0.01


# ------------------------------------------------------------------ bad ranges
@pytest.mark.parametrize(
    ("ranges", "match"),
    [
        ([("Tsl", 0.9, 1.1)], "mapping"),
        ({}, "at least one"),
        ({"Tsl": (1.1, 0.9)}, "low = 1.1 must be <= high"),
        ({"Tsl": (0.0, 1.1)}, "factors must be > 0"),
        ({"Tsl": (-0.5, 1.1)}, "factors must be > 0"),
        ({"Tsl": (0.9, math.inf)}, "finite"),
        ({"Tsl": (math.nan, 1.1)}, "finite"),
        ({"Tsl": (True, 1.1)}, "bool"),
        ({"Tsl": 1.1}, "pair"),
        ({"Tsl": (0.9, 1.0, 1.1)}, "pair"),
        ({"Tsl": "0.9,1.1"}, "pair"),
        ({"tsl": (0.9, 1.1)}, "unknown field"),
        ({"u_max": (0.9, 1.1)}, "cannot be randomised"),
        ({"Ju": (1e-7, 1.0)}, r"corner \(Ju x 1e-07\).*too stiff"),
        ({"k_theta": (1e-6, 1.0)}, "corner.*static twist"),
        ({"bl": (1.0, 1e300)}, "corner.*magnitude"),
    ],
)
def test_bad_ranges_are_refused_when_the_env_is_made(ranges: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make("RotorFriction-v0", param_ranges=ranges)
    with pytest.raises(ValueError, match=match):
        _vector(2, param_ranges=ranges)


def test_box_checked_with_the_task_sub_step_bound() -> None:
    """The stiffest corner must still fit MAX_SUBSTEPS per period (named: dt, max_step)."""
    soft = DEFAULT_PARAMS.replace(Jl=1e-3)  # 14500 sub-steps per 5 s period
    RotorFrictionEnv(params=soft, dt=5.0)
    with pytest.raises(ValueError, match="sub-steps"):  # Jl x 0.05: 290000
        RotorFrictionEnv(params=soft, dt=5.0, param_ranges={"Jl": (0.05, 1.0)})


def test_all_fields_at_once_and_the_box_is_checked_once() -> None:
    box = ParamRanges.from_mapping(ALL)
    assert box.fields == RANDOMIZABLE and len(list(box.corners())) == 2 ** len(RANDOMIZABLE)
    stiffest = check_box(DEFAULT_PARAMS, box)
    assert stiffest.stiffness >= DEFAULT_PARAMS.stiffness
    env = RotorFrictionEnv(param_ranges=ALL)
    for _ in range(3):  # a reset with a new set-point reuses the cached check
        env.reset(options={"omega_ref": 2.0})
    assert ParamRanges(box.fields, box.low, box.high) == box
    with pytest.raises(ValueError, match="ParamRanges"):
        ParamRanges(("Tsl", "Jl"), (1.0, 1.0), (1.0, 1.0))  # not in field order


def test_a_refused_draw_at_reset_changes_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    """Unreachable for a checked box; if a draw were invalid, reset raises and leaves the
    state, the generator and the episode's parameters as they were."""
    env = RotorFrictionEnv(param_ranges=RANGES)
    env.reset(seed=1)
    env.step(np.array([0.5], dtype=np.float32))
    state, plant = env.state, env.plant_params
    rng_state = env.np_random.bit_generator.state

    def bad(self: ParamRanges, nominal: RotorParams, factors: Any) -> RotorParams:
        raise ValueError("RotorParams.Tsl must be >= 0")

    monkeypatch.setattr(ParamRanges, "apply", bad)
    for seed in (None, 5):
        with pytest.raises(ValueError, match="draw of this reset is invalid"):
            env.reset(seed=seed)
        np.testing.assert_array_equal(env.state, state)
        assert env.plant_params == plant
        assert env.np_random.bit_generator.state == rng_state


# ------------------------------------------------------------------ the vector env
def _sync(n: int, plant: list[RotorParams] | None = None, **kw: Any) -> SyncVectorEnv:
    mode = AutoresetMode(kw.pop("autoreset_mode", "NextStep"))
    return SyncVectorEnv(
        [
            (lambda i=i: RotorFrictionEnv(**({} if plant is None else {"params": plant[i]}), **kw))
            for i in range(n)
        ],
        autoreset_mode=mode,
    )


def _compare(n: int, steps: int, plant: list[RotorParams] | None = None, **kw: Any) -> int:
    """Sub-env i against RotorFrictionEnv seeded seed + i: observations, states, torques,
    drawn parameters (with their masks) bit for bit, across autoresets. Returns the
    number of steps that (auto)reset sub-envs."""
    mode = kw.pop("autoreset_mode", "NextStep")
    ve = _vector(
        n, plant_params=plant, autoreset_mode=mode, stepper=kw.pop("stepper", "auto"), **kw
    )
    se = _sync(n, plant, autoreset_mode=mode, **kw)
    o1, i1 = ve.reset(seed=5)
    o2, i2 = se.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    assert ("params" in i1) == ("params" in i2) == ("param_ranges" in kw)
    for f in i2.get("params", ()):
        np.testing.assert_array_equal(i1["params"][f], i2["params"][f], err_msg=f)
    rng = np.random.default_rng(0)
    resets = 0
    a = np.zeros((n, 1), dtype=np.float32)
    for k in range(steps):
        if k % 10 == 0:
            a = rng.uniform(-1.2, 1.2, (n, 1)).astype(np.float32)
        r1, r2 = ve.step(a), se.step(a)
        np.testing.assert_array_equal(r1[0], r2[0])
        np.testing.assert_array_equal(r1[4]["state"], r2[4]["state"])
        np.testing.assert_allclose(r1[1], r2[1], rtol=0, atol=1e-15)
        if "disturbance" in r2[4]:
            np.testing.assert_array_equal(r1[4]["disturbance"], r2[4]["disturbance"])
        assert ("params" in r1[4]) == ("params" in r2[4])
        if "params" in r2[4]:
            resets += 1
            m = r2[4]["_params"]
            np.testing.assert_array_equal(r1[4]["_params"], m)
            for f in RotorParams().as_dict():
                np.testing.assert_array_equal(r1[4]["params"][f][m], r2[4]["params"][f][m])
                np.testing.assert_array_equal(r1[4]["params"][f"_{f}"], r2[4]["params"][f"_{f}"])
    assert ve.plant_params == tuple(e.plant_params for e in se.envs)
    ve.close()
    se.close()
    return resets


@pytest.mark.parametrize("stepper", ["auto", "python"])
def test_vector_equals_single_envs_with_randomised_physics(stepper: str) -> None:
    assert _compare(10, 250, param_ranges=RANGES, horizon=0.7, stepper=stepper) >= 3


def test_vector_equals_single_envs_with_ranges_disturbance_noise_same_step() -> None:
    kw = {"param_ranges": RANGES, "disturbance": DIST, "horizon": 0.7, "noise_std": 0.01}
    assert _compare(10, 250, autoreset_mode="SameStep", **kw) >= 3
    assert _compare(6, 160, quantization=2 * math.pi / 2000, observe_encoders=True, **kw) >= 2


def test_vector_equals_single_envs_with_plant_params() -> None:
    plant = [
        DEFAULT_PARAMS.replace(Tsl=0.1 + 0.02 * i, bup=0.1 if i == 2 else 2.2247) for i in range(6)
    ]
    assert _compare(6, 200, plant=plant, horizon=0.5) == 0  # no draws: no info["params"]
    assert _compare(6, 120, plant=plant, param_ranges={"Jl": (0.9, 1.1)}, horizon=0.5) >= 2
    env = _vector(6, plant_params=plant)
    assert env.params == DEFAULT_PARAMS and env.plant_params == tuple(plant)


def test_vector_randomised_reproducible_and_masked_reset() -> None:
    a, b = _vector(4, param_ranges=RANGES), _vector(4, param_ranges=RANGES)
    ia, ib = a.reset(seed=2)[1], b.reset(seed=2)[1]
    np.testing.assert_array_equal(ia["params"]["Tsl"], ib["params"]["Tsl"])
    assert np.unique(ia["params"]["Tsl"]).size == 4
    before = a.plant_params
    mask = np.array([False, True, False, True])
    _, info = a.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(info["_params"], mask)
    after = a.plant_params
    assert [before[i] == after[i] for i in range(4)] == [True, False, True, False]


def test_nominal_vector_env_keeps_the_fast_pass_and_no_new_keys() -> None:
    env = _vector(3)
    _, info = env.reset(seed=0)
    assert env._C is None and env._dist is None
    assert "params" not in info and "disturbance" not in info
    info = env.step(np.zeros((3, 1), dtype=np.float32))[4]
    assert "params" not in info and "disturbance" not in info


@pytest.mark.parametrize(
    ("plant", "match"),
    [
        (DEFAULT_PARAMS, "sequence"),
        ([DEFAULT_PARAMS], "one RotorParams per sub-env"),
        ([DEFAULT_PARAMS, {"Tsl": 0.1}], r"plant_params\[1\] must be a RotorParams"),
        ([DEFAULT_PARAMS, DEFAULT_PARAMS.replace(Jl=1e-5)], r"plant_params\[1\]: .*sub-steps"),
    ],
)
def test_bad_plant_params(plant: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _vector(2, plant_params=plant, dt=2.0)
    with pytest.raises(TypeError):
        gym.make("RotorFriction-v0", plant_params=[DEFAULT_PARAMS])  # the vector env's only
