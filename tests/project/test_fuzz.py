"""Fuzzing of everything a user passes in: hypothesis draws parameters over wide
log-ranges, actions and reset options of every kind. The rule under test: a value is
either accepted and gives finite results, or refused with a ``ValueError`` that names the
argument, and a refused call changes nothing."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from rotor_gym import RotorParams
from rotor_gym.envs.rotor_friction import RotorFrictionEnv
from rotor_gym.envs.vector import RotorFrictionVectorEnv
from rotor_gym.params import STIFFNESS_MAX
from rotor_gym.simulation import simulate

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ----------------------------------------------------------------------------- params
def _log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e)


@st.composite
def _params(draw: st.DrawFn) -> dict[str, float]:
    """Every field over many decades (and signs where allowed)."""
    sign = st.sampled_from((-1.0, 1.0))
    return {
        "Ju": draw(_log_uniform(1e-4, 1e2)),
        "km": draw(_log_uniform(1e-2, 1e2)),
        "bup": draw(st.one_of(st.just(0.0), _log_uniform(1e-3, 1e2))),
        "k_theta": draw(_log_uniform(1e-3, 1e2)),
        "Jl": draw(_log_uniform(1e-4, 1e2)),
        "Tsl": draw(st.one_of(st.just(0.0), _log_uniform(1e-3, 1e1))),
        "T1": draw(sign) * draw(_log_uniform(1e-4, 1.0)),
        "T2": draw(sign) * draw(_log_uniform(1e-4, 1.0)),
        "w1": draw(_log_uniform(1e-2, 1e3)),
        "w2": draw(_log_uniform(1e-2, 1e3)),
        "bl": draw(st.one_of(st.just(0.0), _log_uniform(1e-4, 1.0))),
    }


@FAST
@given(_params(), st.lists(st.floats(-5.0, 5.0), min_size=1, max_size=4))
def test_params_either_refused_by_name_or_finite(fields: dict[str, float], us: list) -> None:
    try:
        p = RotorParams(**fields)
    except ValueError as e:
        assert "RotorParams" in str(e)
        return
    assert p.stiffness <= STIFFNESS_MAX
    assume(p.stiffness <= 2e3)  # keep the default run fast (<= ~20 sub-steps per step)
    u = np.repeat(np.asarray(us), 10)
    X = simulate(np.array([0.5, 0.0, 0.0]), u, 0.01, p)
    assert np.all(np.isfinite(X))
    stuck = X[1:, 2] == 0.0
    assert np.all(np.abs(p.k_theta * X[1:][stuck, 0]) <= p.Tsl * (1 + 1e-12) + 1e-300)


@FAST
@given(
    st.sampled_from(["Ju", "km", "bup", "Jl", "Tsl", "T1", "w2", "u_max"]),
    st.one_of(
        st.booleans(),
        st.text(max_size=4),
        st.complex_numbers(allow_nan=False),
        st.none(),
        st.just(math.nan),
        st.just(-math.inf),
        st.dictionaries(st.text(max_size=2), st.floats(), max_size=2),
    ),
)
def test_params_of_the_wrong_kind_name_the_field(field: str, value: Any) -> None:
    with pytest.raises(ValueError, match=field):
        RotorParams(**{field: value})


# ---------------------------------------------------------------------------- actions
_ODD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-10, 10),
    st.booleans(),
    st.text(max_size=3),
    st.complex_numbers(),
    st.none(),
    st.dictionaries(st.text(max_size=2), st.floats(), max_size=2),
)
_ACTIONS = st.one_of(
    _ODD,
    st.lists(_ODD, max_size=3),
    st.lists(st.lists(st.floats(-2, 2), min_size=1, max_size=2), max_size=2),
    st.builds(lambda v: np.array([v], dtype=np.float32), st.floats(width=32)),
    st.builds(lambda v: np.array([v]), st.complex_numbers()),
    st.builds(lambda v: np.array([v]), st.booleans()),
)


@FAST
@given(_ACTIONS)
def test_single_env_action_accepted_finite_or_refused_unchanged(action: Any) -> None:
    env = RotorFrictionEnv()
    env.reset(seed=0, options={"state": [1.0, 1.0, 0.5]})
    before = (env.state, env.angles, env.time)
    try:
        obs, r, _, _, info = env.step(action)
    except ValueError as e:
        assert "action" in str(e)
        assert np.array_equal(env.state, before[0]) and env.angles == before[1]
        assert env.time == before[2]
        return
    assert np.all(np.isfinite(obs)) and math.isfinite(r) and abs(info["u"]) <= 5.0


@FAST
@given(_ACTIONS)
def test_vector_env_action_accepted_finite_or_refused_unchanged(action: Any) -> None:
    env = RotorFrictionVectorEnv(num_envs=1)
    env.reset(seed=0, options={"state": [1.0, 1.0, 0.5]})
    before = (env.states, env.time)
    try:
        obs, r, _, _, _ = env.step(action)
    except ValueError as e:
        assert "actions" in str(e)
        assert np.array_equal(env.states, before[0]) and np.array_equal(env.time, before[1])
        return
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(r))


# ---------------------------------------------------------------------------- options
_OPTION_VALUES = st.one_of(
    _ODD,
    st.lists(st.one_of(st.floats(-60, 60), st.just(math.nan)), min_size=2, max_size=4),
    st.lists(_ODD, min_size=3, max_size=3),
)


@FAST
@given(
    st.dictionaries(st.sampled_from(["state", "omega_ref", "other"]), _OPTION_VALUES, max_size=3)
)
def test_reset_options_accepted_or_refused_atomically(options: dict[str, Any]) -> None:
    env = RotorFrictionEnv()
    env.reset(seed=1)
    env.step(np.array([0.4], np.float32))
    before = (env.state, env.omega_ref, env.time, env.np_random.bit_generator.state)
    try:
        obs, _ = env.reset(seed=5, options=options)
    except ValueError as e:
        assert any(f"options[{k!r}]" in str(e) for k in ("state", "omega_ref", "other"))
        assert ("other" in options) == ("options['other'] is not a reset option" in str(e))
        assert np.array_equal(env.state, before[0]) and env.omega_ref == before[1]
        assert env.time == before[2]
        assert env.np_random.bit_generator.state == before[3]
        return
    assert np.all(np.isfinite(env.state)) and math.isfinite(env.omega_ref)
    assert np.all(np.isfinite(obs)) and env.time == 0.0


# ------------------------------------------------------------------------------ files
# (artifact and checkpoint fuzzing: appended by the agents' loading work)


# ------------------------------------------------- randomised physics and disturbances
_FIELDS = ("Ju", "km", "bup", "k_theta", "Jl", "Tsl", "T1", "T2", "w1", "w2", "bl")


@FAST
@given(
    st.dictionaries(
        st.sampled_from((*_FIELDS, "u_max", "tsl")),
        st.one_of(
            st.tuples(_log_uniform(1e-3, 1e3), _log_uniform(1e-3, 1e3)),
            st.tuples(st.floats(allow_nan=True), st.floats(allow_nan=True)),
            st.floats(),
            st.text(max_size=3),
        ),
        min_size=1,
        max_size=4,
    ),
    st.integers(0, 2**31),
)
def test_param_ranges_refused_by_name_or_every_draw_finite(ranges: dict, seed: int) -> None:
    try:
        env = RotorFrictionEnv(param_ranges=ranges, horizon=0.1)
    except ValueError as e:
        assert "param_ranges" in str(e)
        return
    for _ in range(3):
        _, info = env.reset(seed=seed)
        seed += 1
        p = env.plant_params
        assume(p.stiffness <= 2e3)  # keep the default run fast
        assert RotorParams(**info["params"]) == p
        for _ in range(5):
            obs, *_ = env.step(np.array([0.7], dtype=np.float32))
            assert np.all(np.isfinite(obs)) and np.all(np.isfinite(env.state))


_NUM = st.one_of(st.floats(-30.0, 30.0), st.just(math.nan), st.booleans(), st.text(max_size=2))


@FAST
@given(
    st.dictionaries(
        st.sampled_from(("upper", "lower", "middle")),
        st.one_of(
            st.none(),
            st.fixed_dictionaries(
                {"kind": st.sampled_from(("constant", "noise", "sine"))},
                optional={
                    "value": _NUM,
                    "range": st.lists(_NUM, max_size=3),
                    "std": _NUM,
                    "tau": _NUM,
                    "mean": _NUM,
                },
            ),
            st.floats(),
        ),
        max_size=3,
    )
)
def test_disturbance_refused_by_name_or_finite(dist: dict) -> None:
    try:
        env = RotorFrictionEnv(disturbance=dist, horizon=0.1)
    except ValueError as e:
        assert "disturbance" in str(e)
        return
    env.reset(seed=0)
    for _ in range(10):
        obs, _, _, _, info = env.step(np.array([0.4], dtype=np.float32))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(info["disturbance"]))
