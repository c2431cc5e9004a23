"""Disturbance torques on the discs: the stepper against the independent reference with the
torques written into (12), the torque processes, and the envs' ``disturbance`` argument."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import reference_run

import rotor_gym  # noqa: F401  (registers the ids)
from rotor_gym import RotorParams
from rotor_gym.batched import batched_transition
from rotor_gym.disturbance import Disturbance, DisturbanceProcess, check_disturbance
from rotor_gym.envs.rotor_friction import RotorFrictionEnv
from rotor_gym.plant_kernel import kernel
from rotor_gym.simulation import RotorStepper, simulate, transition
from rotor_gym.stepper import stepper_coefficients

P = RotorParams()
DIST = {
    "upper": {"kind": "constant", "value": 0.1},
    "lower": {"kind": "noise", "std": 0.05, "tau": 0.5},
}


def _segments(rng: np.random.Generator, n_seg: int, length: int, scale: float) -> tuple:
    """Piecewise-constant inputs and torques on both discs."""
    u = np.repeat(rng.uniform(-5.0, 5.0, n_seg), length)
    d = np.repeat(rng.normal(0.0, scale, (n_seg, 2)), length, axis=0)
    return u, d


# ------------------------------------------------------------------ the stepper
@pytest.mark.parametrize("seed", [2, 3, 7])  # stick and slip, both directions (2, 7)
def test_torques_match_the_independent_reference(seed: int) -> None:
    """Torques on both discs of the order of the static level, changing every 0.15 s:
    within 1e-6 of the reference that writes them into (12), the same stick pattern."""
    rng = np.random.default_rng(seed)
    u, d = _segments(rng, 8, 15, 0.15)
    x0 = np.array([rng.uniform(-2.0, 2.0), rng.uniform(-1.0, 1.0), 0.0])
    X = simulate(x0, u, 0.01, P, torques=d)
    R = reference_run(x0, u, 0.01, torques=d)
    assert np.abs(X - R).max() <= 1e-6
    np.testing.assert_array_equal(X[:, 2] == 0.0, R[:, 2] == 0.0)
    assert (X[:, 2] == 0.0).sum() > 10 and (X[:, 2] != 0.0).sum() > 10  # both modes
    A = simulate(x0, u, 0.01, P, method="accurate", torques=d)  # the packaged reference
    assert np.abs(A - R).max() <= 1e-9


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.floats(-3, 3),
    st.floats(-5, 5),
    st.floats(-6, 6),
    st.floats(-5, 5),
    st.floats(-0.4, 0.4),
    st.floats(-0.4, 0.4),
    st.booleans(),
)
def test_any_start_and_torque_matches_reference(
    x1: float, x2: float, x3: float, u: float, tu: float, tl: float, start_stuck: bool
) -> None:
    x0 = np.array([x1, x2, 0.0 if start_stuck else x3])
    uu = np.full(40, u)
    d = np.tile((tu, tl), (40, 1))
    X = simulate(x0, uu, 0.01, P, torques=d)
    R = reference_run(x0, uu, 0.01, torques=d)
    assert np.abs(X - R).max() <= 1e-6 * max(1.0, np.abs(R).max())
    stuck = X[1:, 2] == 0.0  # the stick test includes the lower-disc torque
    assert np.all(np.abs(P.k_theta * X[1:][stuck, 0] + tl) <= P.Tsl * (1 + 1e-12))


def test_lower_torque_sets_the_breakaway_level_exactly() -> None:
    """At rest with no twist, the disc sticks exactly (x3 == 0.0) under a lower-disc torque
    below the static level and breaks away beyond it."""
    st_ = RotorStepper(P)
    x = (0.0, 0.0, 0.0)
    for _ in range(300):
        x = st_.step_torques(*x[:3], 0.0, 0.0, 0.99 * P.Tsl, 0.01)
        assert x[2] == 0.0 and x[3] == 0.0
    y = st_.step_torques(0.0, 0.0, 0.0, 0.0, 0.0, 1.01 * P.Tsl, 0.01)
    assert y[2] > 0.0
    z = st_.step_torques(0.0, 0.0, 0.0, 0.0, 0.0, -1.01 * P.Tsl, 0.01)
    assert z[2] < 0.0


def test_zero_torques_are_the_plain_step_and_upper_torque_is_an_input() -> None:
    st_ = RotorStepper(P)
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.choice([0.0, rng.uniform(-4, 4)]))
        u = rng.uniform(-5, 5)
        assert st_.step_torques(*x, u, 0.0, 0.0, 0.01) == st_.step(*x, u, 0.01)
        a = np.array(st_.step_torques(*x, u, 0.3, 0.0, 0.01))
        b = np.array(st_.step(*x, u + 0.3 / P.km, 0.01))
        assert np.abs(a - b).max() <= 1e-12


@pytest.mark.parametrize("jit", [None, False])
def test_batched_torques_equal_the_one_rotor_stepper(jit: bool | None) -> None:
    """advance over coefficient columns and torques gives the one-rotor numbers bit
    for bit, on both executors, with and without its fast pass: slipping and stuck rotors,
    zero and non-zero torques, real, complex and repeated stick eigenvalues, rotors of one
    and of several sub-steps per period."""
    rng = np.random.default_rng(5)
    n = 60
    X = np.column_stack(
        [
            rng.uniform(-3, 3, n),
            rng.uniform(-2, 2, n),
            np.where(rng.uniform(size=n) < 0.5, 0.0, rng.uniform(-3, 3, n)),
        ]
    )
    u = rng.uniform(-5, 5, n)
    d = np.where(rng.uniform(size=(n, 1)) < 0.3, 0.0, rng.normal(0.0, 0.1, (n, 2)))
    kinds = [
        {},
        {"bup": 0.1},  # complex stick eigenvalues
        {"bup": math.sqrt(4.0 * P.k_theta * P.Ju)},  # repeated
        {"Jl": 3e-3},  # stiff: several sub-steps per 10 ms
    ]
    ps = [
        P.replace(Tsl=P.Tsl * f, **kinds[i % len(kinds)])
        for i, f in enumerate(rng.uniform(0.8, 1.2, n))
    ]
    got, dth = batched_transition(X, u, 0.01, ps, torques=d)
    k = kernel(jit)
    for i in range(n):
        c = k.coefficients(stepper_coefficients(ps[i]))
        r = k.step_torques(c, *map(float, X[i]), float(u[i]), float(d[i, 0]), float(d[i, 1]), 0.01)
        assert r[4] and r[:3] == tuple(got[i]) and r[3] == dth[i], i
    from rotor_gym.batched import BatchedRotorStepper

    st_ = BatchedRotorStepper(P, jit=jit)
    C = st_.coefficient_columns(ps)
    for fast in (True, False):
        st_.fast_pass = fast
        Y = np.zeros((4, n))
        Y[:3] = X.T
        st_.advance(Y, u.copy(), 0.01, C, np.ascontiguousarray(d.T))
        np.testing.assert_array_equal(Y[:3].T, got)
        np.testing.assert_array_equal(Y[3], dth)
    # zero torques and the nominal parameters for all: advance's numbers
    a0, b0 = batched_transition(X, u, 0.01)
    a1, b1 = batched_transition(X, u, 0.01, [P] * n, torques=(0.0, 0.0))
    np.testing.assert_array_equal(a0, a1)
    np.testing.assert_array_equal(b0, b1)


def test_torque_arguments_are_checked() -> None:
    with pytest.raises(ValueError, match="torques"):
        simulate(np.zeros(3), [1.0, 1.0], 0.01, torques=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="torques"):
        transition(np.zeros(3), 1.0, 0.01, torques=(0.0, np.nan))
    with pytest.raises(ValueError, match="torques"):
        batched_transition(np.zeros((2, 3)), 1.0, 0.01, torques=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="per rotor"):
        batched_transition(np.zeros((2, 3)), 1.0, 0.01, [P])
    with pytest.raises(ValueError, match="RotorParams"):
        batched_transition(np.zeros((2, 3)), 1.0, 0.01, [P, "P"])  # type: ignore[list-item]


# ------------------------------------------------------------------ the processes
def test_filtered_noise_has_its_stationary_statistics() -> None:
    """The lower-disc noise of std 0.05 N m, tau 0.5 s, mean 0.02: sample mean, std and
    lag-one correlation exp(-dt/tau) of a long run (many independent episodes)."""
    dist = check_disturbance({"lower": {"kind": "noise", "std": 0.05, "tau": 0.5, "mean": 0.02}})
    assert dist is not None
    n, steps, dt = 400, 500, 0.01
    proc = DisturbanceProcess(dist, dt, n)
    proc.reset(range(n), [np.random.default_rng(s) for s in range(n)])
    series = np.empty((steps, n))
    for k in range(steps):
        series[k] = proc.torques[1]
        proc.advance()
    assert np.all(proc.torques[0] == 0.0)  # no torque on the upper disc
    assert abs(series.mean() - 0.02) < 0.004
    assert abs(series.std() - 0.05) < 0.003
    x = series - series.mean()
    rho = float((x[1:] * x[:-1]).mean() / x.var())
    assert abs(rho - math.exp(-dt / 0.5)) < 0.005
    # tau = 0: independent values per period
    white = DisturbanceProcess(
        check_disturbance({"upper": {"kind": "noise", "std": 1.0, "tau": 0.0}}), dt, n
    )  # type: ignore[arg-type]
    white.reset(range(n), [np.random.default_rng(s) for s in range(n)])
    w = np.empty((200, n))
    for k in range(200):
        w[k] = white.torques[0]
        white.advance()
    assert abs(float((w[1:] * w[:-1]).mean())) < 0.02


def test_constants_fixed_or_drawn_per_episode() -> None:
    dist = check_disturbance(
        {
            "upper": {"kind": "constant", "value": -0.2},
            "lower": {"kind": "constant", "range": [0.05, 0.1]},
        }
    )
    assert dist is not None and dist.random
    proc = DisturbanceProcess(dist, 0.01, 3)
    proc.reset([0, 1, 2], [np.random.default_rng(s) for s in range(3)])
    first = proc.torques.copy()
    for _ in range(10):
        proc.advance()
    np.testing.assert_array_equal(proc.torques, first)
    assert np.all(first[0] == -0.2) and np.all((0.05 <= first[1]) & (first[1] <= 0.1))
    assert len(set(first[1].tolist())) == 3
    # a fixed constant draws nothing: the env's generator is not advanced
    fixed = check_disturbance({"lower": {"kind": "constant", "value": 0.1}})
    assert fixed is not None and not fixed.random
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    DisturbanceProcess(fixed, 0.01, 1).reset([0], [rng])
    assert rng.bit_generator.state == before


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ([1, 2], "mapping"),
        ({}, "'upper' or 'lower'"),
        ({"middle": {"kind": "constant", "value": 1.0}}, "unknown key"),
        ({"upper": 0.1}, "mapping"),
        ({"upper": {"kind": "sine", "value": 0.1}}, "kind"),
        ({"upper": {"kind": "constant"}}, "either 'value' or 'range'"),
        ({"upper": {"kind": "constant", "value": 0.1, "range": [0, 1]}}, "either"),
        ({"upper": {"kind": "constant", "value": 0.1, "std": 1.0}}, "unknown key"),
        ({"upper": {"kind": "constant", "value": np.nan}}, "finite"),
        ({"upper": {"kind": "constant", "value": True}}, "bool"),
        ({"upper": {"kind": "constant", "range": [0.2, 0.1]}}, "low"),
        ({"upper": {"kind": "constant", "range": [0.2]}}, "pair"),
        ({"lower": {"kind": "noise", "std": 0.1}}, "'tau'"),
        ({"lower": {"kind": "noise", "std": -0.1, "tau": 1.0}}, "std"),
        ({"lower": {"kind": "noise", "std": 0.1, "tau": -1.0}}, "tau"),
        ({"lower": {"kind": "noise", "std": 0.1, "tau": 1.0, "mean": "0"}}, "mean"),
        ({"lower": {"kind": "constant", "value": 25.0}}, "km u_max"),
        ({"upper": {"kind": "noise", "std": 30.0, "tau": 1.0}}, "km u_max"),
    ],
)
def test_bad_disturbance_is_refused_by_the_envs(value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make("RotorFriction-v0", disturbance=value)
    with pytest.raises(ValueError, match=match):
        gym.make_vec(
            "RotorFriction-v0",
            num_envs=2,
            vectorization_mode="vector_entry_point",
            disturbance=value,
        )


def test_disturbance_round_trips_as_json() -> None:
    dist = check_disturbance(DIST)
    assert isinstance(dist, Disturbance)
    again = check_disturbance(json.loads(json.dumps(dist.as_dict())))
    assert again == dist and hash(again) == hash(dist)


# ------------------------------------------------------------------ the envs
def test_env_applies_the_torques_it_reports() -> None:
    """The env's trajectory is the stepper's with the torques of info["disturbance"], bit
    for bit; the seed reproduces them, another seed does not."""
    env = RotorFrictionEnv(disturbance=DIST, horizon=1.0)
    _, info = env.reset(seed=4, options={"state": [0.5, 0.0, 0.0]})
    np.testing.assert_array_equal(info["disturbance"], [0.0, 0.0])
    xs, ds, us = [info["state"]], [], []
    for k in range(100):
        a = np.array([0.45 if k < 60 else -0.2], dtype=np.float32)
        _, _, _, _, info = env.step(a)
        xs.append(info["state"])
        ds.append(info["disturbance"])
        us.append(info["u"])
    d = np.array(ds)
    assert np.all(d[:, 0] == 0.1) and np.unique(d[:, 1]).size == 100
    X = simulate(xs[0], us, 0.01, P, torques=d)
    np.testing.assert_array_equal(X, np.array(xs))
    env.reset(seed=4)
    again = [env.step(np.array([0.2], dtype=np.float32))[4]["disturbance"][1] for _ in range(5)]
    env.reset(seed=5)
    other = [env.step(np.array([0.2], dtype=np.float32))[4]["disturbance"][1] for _ in range(5)]
    env.reset(seed=4)
    same = [env.step(np.array([0.2], dtype=np.float32))[4]["disturbance"][1] for _ in range(5)]
    assert again == same and again != other


def test_accurate_integrator_takes_the_torques() -> None:
    kw = {"disturbance": {"lower": {"kind": "constant", "value": 0.08}}, "horizon": 0.5}
    fast, slow = RotorFrictionEnv(**kw), RotorFrictionEnv(integrator="accurate", **kw)
    for e in (fast, slow):
        e.reset(seed=1, options={"state": [1.0, 0.0, 0.0]})
    for _ in range(30):
        a = np.array([0.4], dtype=np.float32)
        s1, s2 = fast.step(a)[4]["state"], slow.step(a)[4]["state"]
        assert np.abs(s1 - s2).max() <= 1e-6


def test_without_disturbance_no_key_and_a_constant_draws_nothing() -> None:
    plain = RotorFrictionEnv()
    const = RotorFrictionEnv(disturbance={"lower": {"kind": "constant", "value": 0.0}})
    o1, i1 = plain.reset(seed=9)
    o2, i2 = const.reset(seed=9)
    assert "disturbance" not in i1 and "disturbance" in i2
    np.testing.assert_array_equal(o1, o2)  # the same start state: nothing drawn
    for _ in range(50):
        a = np.array([0.4], dtype=np.float32)
        assert np.array_equal(plain.step(a)[4]["state"], const.step(a)[4]["state"])
