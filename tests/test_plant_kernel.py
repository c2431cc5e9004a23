"""The compiled plant kernel (rotor_gym.plant_kernel) against the scalar stepper.

The reference is :class:`rotor_gym.simulation.RotorStepper` (plain Python floats, libm
``tanh``), itself checked against a tolerance-1e-12 DOP853 integrator in
``tests/test_simulation.py``. The kernel runs the same algorithm per rotor; its ``tanh`` is
the pure-arithmetic :func:`~rotor_gym.plant_kernel.fast_tanh`, so states agree to
round-off, and every stick decision is the same.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rotor_gym import plant_kernel as pk
from rotor_gym.batched import BatchedRotorStepper
from rotor_gym.params import RotorParams
from rotor_gym.simulation import RotorStepper

pytestmark = pytest.mark.skipif(not pk.jit_enabled(), reason="numba not available")

ATOL = 1e-10  # as tests/test_vector_env.py (measured here: below 1e-12)
COMPLEX = RotorParams(bup=0.1)  # complex stick eigenvalues
REPEATED = RotorParams(bup=math.sqrt(4.0 * 0.0727 * 0.4765))  # repeated stick eigenvalue


def _ulps(a: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.abs(a - ref) / np.spacing(np.maximum(np.abs(ref), np.finfo(float).tiny))


def _tanh_all(x: np.ndarray) -> np.ndarray:
    return np.array([pk.fast_tanh(float(v)) for v in x])


def test_fast_tanh_within_3_ulp_of_libm() -> None:
    rng = np.random.default_rng(0)
    x = np.concatenate(
        (
            np.linspace(-21.0, 21.0, 40001),
            rng.uniform(-2.0, 2.0, 20000),
            10.0 ** rng.uniform(-310.0, 0.0, 5000),
            [0.2, 0.5 * math.log(2.0), 19.06, 19.07, 20.0, 1e300],
        )
    )
    x = np.concatenate((x, -x))
    got = _tanh_all(x)
    ref = np.array([math.tanh(v) for v in x])
    assert float(np.max(_ulps(got, ref))) <= 3.0
    assert np.all(np.abs(got) <= 1.0)
    assert np.array_equal(np.signbit(got), np.signbit(ref))  # odd, -0.0 included


def test_fast_tanh_special_values() -> None:
    assert pk.fast_tanh(0.0) == 0.0 and math.copysign(1.0, pk.fast_tanh(-0.0)) == -1.0
    assert pk.fast_tanh(math.inf) == 1.0 and pk.fast_tanh(-math.inf) == -1.0
    assert math.isnan(pk.fast_tanh(math.nan))


@settings(max_examples=300, deadline=None)
@given(st.floats(-30.0, 30.0, allow_nan=False))
def test_fast_tanh_property(x: float) -> None:
    assert abs(pk.fast_tanh(x) - math.tanh(x)) <= 3.0 * math.ulp(math.tanh(x)) + 5e-324


def _states(rng: np.random.Generator, n: int) -> np.ndarray:
    X = np.zeros((4, n))
    X[0] = rng.uniform(-3.0, 3.0, n)
    X[1] = rng.uniform(-2.0, 2.0, n)
    X[2] = np.where(rng.random(n) < 0.5, 0.0, rng.uniform(-3.0, 3.0, n))
    return X


@pytest.mark.parametrize("params", [RotorParams(), COMPLEX, REPEATED], ids=["real", "cx", "rep"])
def test_compiled_stepper_equals_rotor_stepper(params: RotorParams) -> None:
    """Trajectories through stick, breakaway, stops and reversals, with one- and
    several-sub-step periods: the scalar stepper's states and the same stick decisions."""
    rng = np.random.default_rng(3)
    n = 60
    X = _states(rng, n)
    ref = [(float(X[0, i]), float(X[1, i]), float(X[2, i])) for i in range(n)]
    th_ref = np.zeros(n)
    th = np.zeros(n)
    scalar = RotorStepper(params)
    compiled = pk.CompiledRotorStepper(params)
    u = np.zeros(n)
    err = 0.0
    events = 0
    for k in range(120):
        if k % 10 == 0:
            u = np.where(np.arange(n) % 3 == 0, 2.0, rng.uniform(-5.0, 5.0, n))
        dt = 0.01 if k < 80 else 0.025
        compiled.advance(X, u, dt)
        events += int(compiled._flag[:n].sum())
        th += X[3]
        for i in range(n):
            a, b, c, d = scalar.step(*ref[i], float(u[i]), dt)
            ref[i] = (a, b, c)
            th_ref[i] += d
        R = np.array(ref).T
        np.testing.assert_array_equal(R[2] == 0.0, X[2] == 0.0)  # identical stick decisions
        err = max(err, float(np.max(np.abs(R - X[:3]))), float(np.max(np.abs(th - th_ref))))
    assert err <= ATOL
    assert events > 100  # the event pass ran (breakaways, stops, several sub-steps)


@pytest.mark.parametrize("dt", [0.01, 0.004, 0.03])
def test_fast_pass_changes_no_result(dt: float) -> None:
    """The vectorised fast pass gives the event pass's numbers, bit for bit."""
    rng = np.random.default_rng(11)
    n = 500
    X0 = _states(rng, n)
    u = rng.uniform(-5.0, 5.0, n)
    a, b = pk.CompiledRotorStepper(), pk.CompiledRotorStepper()
    b.fast_pass = False
    Xa, Xb = X0.copy(), X0.copy()
    for _ in range(40):
        a.advance(Xa, u, dt)
        b.advance(Xb, u, dt)
        np.testing.assert_array_equal(Xa, Xb)


def test_matches_numpy_stepper_large_batch() -> None:
    rng = np.random.default_rng(5)
    n = 3000
    X = _states(rng, n)
    Y = X.copy()
    c, b = pk.CompiledRotorStepper(), BatchedRotorStepper()
    for k in range(60):
        u = np.full(n, 2.0) if k >= 30 else rng.uniform(-5.0, 5.0, n)
        c.advance(X, u, 0.01)
        b.advance(Y, u, 0.01)
    np.testing.assert_array_equal(X[2] == 0.0, Y[2] == 0.0)
    np.testing.assert_allclose(X, Y, rtol=0, atol=ATOL)


def test_stuck_rotors_stay_exactly_at_rest() -> None:
    p = RotorParams()
    n = 200
    X = np.zeros((4, n))
    X[0] = np.linspace(-0.9, 0.9, n) * p.Tsl / p.k_theta  # within the static level
    u = np.zeros(n)
    st_ = pk.CompiledRotorStepper(p)
    for _ in range(50):
        st_.advance(X, u, 0.01)
        assert np.all(X[2] == 0.0) and np.all(X[3] == 0.0)
        assert np.all(np.abs(p.k_theta * X[0]) <= p.Tsl)


def test_non_finite_rotor_stays_apart() -> None:
    """A NaN state gives NaN for that rotor only (no hang, no effect on the others)."""
    rng = np.random.default_rng(2)
    X = _states(rng, 8)
    X[1, 3] = math.nan
    ref = X.copy()
    ref[1, 3] = 0.0
    u = np.full(8, 1.0)
    a = pk.CompiledRotorStepper()
    a.advance(X, u, 0.01)
    a.advance(ref, u, 0.01)
    assert not np.isfinite(X[:3, 3]).all()
    keep = np.arange(8) != 3
    np.testing.assert_array_equal(X[:, keep], ref[:, keep])


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="max_step"):
        pk.CompiledRotorStepper(max_step=0.0)
    with pytest.raises(ValueError, match="RotorParams"):
        pk.CompiledRotorStepper(params={"Ju": 1.0})  # type: ignore[arg-type]


def test_without_the_kernel_the_numpy_stepper_is_used(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pk, "_JIT", False)
    monkeypatch.setattr(pk, "_KERNEL", None)
    assert isinstance(pk.make_batched_stepper(), BatchedRotorStepper)
    with pytest.raises(RuntimeError, match="not available"):
        pk.CompiledRotorStepper()


def test_rotor_gym_jit_0_switches_the_kernel_off() -> None:
    code = (
        "import gymnasium as gym, numpy as np, rotor_gym\n"
        "from rotor_gym import plant_kernel as pk\n"
        "e = gym.make_vec('RotorFriction-v0', num_envs=3,\n"
        "                 vectorization_mode='vector_entry_point')\n"
        "e.reset(seed=0); e.step(np.zeros((3, 1), dtype=np.float32))\n"
        "print(pk.jit_enabled(), type(e._stepper).__name__)\n"
    )
    env = {**os.environ, "ROTOR_GYM_JIT": "0"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.split() == ["False", "BatchedRotorStepper"]


def test_vector_env_stepper_argument(monkeypatch: pytest.MonkeyPatch) -> None:
    import gymnasium as gym

    def make(**kw: object) -> object:
        return gym.make_vec(
            "RotorFriction-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw
        )

    assert isinstance(make()._stepper, pk.CompiledRotorStepper)  # type: ignore[attr-defined]
    assert isinstance(make(stepper="numpy")._stepper, BatchedRotorStepper)  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="stepper must be"):
        make(stepper="fortran")
    monkeypatch.setattr(pk, "_JIT", False)
    monkeypatch.setattr(pk, "_KERNEL", None)
    assert isinstance(make()._stepper, BatchedRotorStepper)  # type: ignore[attr-defined]
    with pytest.raises(RuntimeError, match="not available"):
        make(stepper="compiled")


_ONE = pk.CompiledRotorStepper() if pk.jit_enabled() else None
_SCALAR = RotorStepper()


@settings(max_examples=300, deadline=None)
@given(
    x1=st.floats(-50.0, 50.0),
    x2=st.floats(-30.0, 30.0),
    x3=st.one_of(st.just(0.0), st.floats(-30.0, 30.0)),
    u=st.floats(-5.0, 5.0),
    dt=st.sampled_from([0.001, 0.01, 0.02, 0.05]),
)
def test_one_period_equals_rotor_stepper(
    x1: float, x2: float, x3: float, u: float, dt: float
) -> None:
    """Any state, input and period: the scalar stepper's period to round-off, the same
    stick decision and, at rest, exactly zero speed."""
    assert _ONE is not None
    X = np.array([[x1], [x2], [x3], [0.0]])
    _ONE.advance(X, np.array([u]), dt)
    ref = _SCALAR.step(x1, x2, x3, u, dt)
    assert (X[2, 0] == 0.0) == (ref[2] == 0.0)
    scale = 1.0 + abs(x1) + abs(x2) + abs(x3) + abs(u)
    np.testing.assert_allclose(X[:, 0], ref, rtol=0, atol=1e-12 * scale)
