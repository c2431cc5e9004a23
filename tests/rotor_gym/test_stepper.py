"""The one stepper (rotor_gym.stepper) on its two executors (rotor_gym.plant_kernel).

Its physics is checked against an independent DOP853 reference in
``tests/rotor_gym/test_simulation.py``; here: the parts of the algorithm that have a closed-form
answer (``fast_tanh``, the extremum test), that the compiled and the plain-Python executor
give the same numbers bit for bit, that the vectorised fast pass changes no result, and
the failure paths.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rotor_gym import plant_kernel as pk
from rotor_gym import stepper
from rotor_gym.batched import BatchedRotorStepper
from rotor_gym.params import RotorParams
from rotor_gym.simulation import RotorStepper

jit_only = pytest.mark.skipif(not pk.jit_enabled(), reason="numba not available")
COMPLEX = RotorParams(bup=0.1)  # complex stick eigenvalues
REPEATED = RotorParams(bup=math.sqrt(4.0 * 0.0727 * 0.4765))  # repeated stick eigenvalue
PARAMS = [RotorParams(), COMPLEX, REPEATED]
IDS = ["real", "cx", "rep"]


def _ulps(a: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.abs(a - ref) / np.spacing(np.maximum(np.abs(ref), np.finfo(float).tiny))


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
    got = np.array([stepper.fast_tanh(float(v)) for v in x])
    ref = np.array([math.tanh(v) for v in x])
    assert float(np.max(_ulps(got, ref))) <= 3.0
    assert np.all(np.abs(got) <= 1.0)
    assert np.array_equal(np.signbit(got), np.signbit(ref))  # odd, -0.0 included


def test_fast_tanh_special_values() -> None:
    f = stepper.fast_tanh
    assert f(0.0) == 0.0 and math.copysign(1.0, f(-0.0)) == -1.0
    assert f(math.inf) == 1.0 and f(-math.inf) == -1.0
    assert math.isnan(f(math.nan))


@settings(max_examples=300, deadline=None)
@given(st.floats(-30.0, 30.0, allow_nan=False))
def test_fast_tanh_property(x: float) -> None:
    assert abs(stepper.fast_tanh(x) - math.tanh(x)) <= 3.0 * math.ulp(math.tanh(x)) + 5e-324


@settings(max_examples=200, deadline=None)
@given(
    x1=st.floats(-2.3, 2.3),
    x2=st.floats(-6.0, 6.0),
    u=st.floats(-5.0, 5.0),
    h=st.sampled_from([0.004, 0.01, 0.05]),
)
def test_extremum_test_is_rigorous(x1: float, x2: float, u: float, h: float) -> None:
    """Where the closed-form extremum test lets a stuck rotor skip the breakaway search,
    ``|k_theta x1(t)|`` stays below ``Tsl`` on all of ``[0, h]`` (fine grid of the modal
    solution)."""
    c = stepper.stepper_coefficients(RotorParams()).tolist()
    lam1, lam2 = complex(c[stepper._L1R]), complex(c[stepper._L2R])
    x1eq = -c[stepper._B2] * u / c[stepper._A21]
    mc1 = (x2 - lam2 * (x1 - x1eq)) / (lam1 - lam2)
    mc2 = (x1 - x1eq) - mc1
    ev = stepper._stick_eval
    inside = x2 * ev(c, lam1, lam2, x1eq, mc1, mc2, h)[1] < 0.0  # when _stick asks
    if inside and stepper._extremum_clear(c, lam1, lam2, x1eq, mc1, mc2, h):
        grid = [ev(c, lam1, lam2, x1eq, mc1, mc2, t)[0] for t in np.linspace(0, h, 401)]
        assert max(abs(c[stepper._K] * v) for v in grid) < c[stepper._TSL]


def _states(rng: np.random.Generator, n: int) -> np.ndarray:
    X = np.zeros((4, n))
    X[0] = rng.uniform(-3.0, 3.0, n)
    X[1] = rng.uniform(-2.0, 2.0, n)
    X[2] = np.where(rng.random(n) < 0.5, 0.0, rng.uniform(-3.0, 3.0, n))
    return X


@jit_only
@pytest.mark.parametrize("params", PARAMS, ids=IDS)
def test_executors_and_entry_points_agree_bit_for_bit(params: RotorParams) -> None:
    """Trajectories through stick, breakaway, stops and reversals, with one- and
    several-sub-step periods: the compiled batch (fast pass + event pass), the plain-Python
    batch and the scalar compiled ``step`` give the same numbers."""
    rng = np.random.default_rng(3)
    n = 40
    X = _states(rng, n)
    Y = X.copy()
    ref = [tuple(X[:3, i].tolist()) for i in range(n)]
    compiled, python = BatchedRotorStepper(params), BatchedRotorStepper(params, jit=False)
    scalar = RotorStepper(params)
    u = np.zeros(n)
    events = 0
    for k in range(120):
        if k % 10 == 0:
            u = np.where(np.arange(n) % 3 == 0, 2.0, rng.uniform(-5.0, 5.0, n))
        dt = 0.01 if k < 80 else 0.025
        compiled.advance(X, u, dt)
        python.advance(Y, u, dt)
        events += int(compiled._work[2, :n].sum())
        np.testing.assert_array_equal(X, Y)
        for i in range(n):
            a, b, c, d = scalar.step(*ref[i], float(u[i]), dt)
            ref[i] = (a, b, c)
            assert (a, b, c, d) == tuple(X[:, i].tolist())
    assert events > 100  # the event pass ran (breakaways, stops, several sub-steps)


@jit_only
@pytest.mark.parametrize("dt", [0.01, 0.004, 0.03])
def test_fast_pass_changes_no_result(dt: float) -> None:
    """The vectorised fast pass gives the event pass's numbers, bit for bit."""
    rng = np.random.default_rng(11)
    n = 500
    X0 = _states(rng, n)
    u = rng.uniform(-5.0, 5.0, n)
    a, b = BatchedRotorStepper(), BatchedRotorStepper()
    b.fast_pass = False
    Xa, Xb = X0.copy(), X0.copy()
    for _ in range(40):
        a.advance(Xa, u, dt)
        b.advance(Xb, u, dt)
        np.testing.assert_array_equal(Xa, Xb)


@jit_only
@pytest.mark.parametrize("dt", [0.01, 0.03])
def test_one_advance_for_both_layouts_and_both_executors(dt: float) -> None:
    """``stepper.advance`` is one source: compiled with one shared coefficient vector,
    compiled with one column per rotor (here all equal to that vector), and run as plain
    Python on either layout, with the fast pass on and off, it gives the same numbers
    bit for bit, also with torques."""
    rng = np.random.default_rng(7)
    n = 64
    X0 = _states(rng, n)
    u = rng.uniform(-5.0, 5.0, n)
    D = np.vstack([rng.uniform(-0.05, 0.05, n), np.where(rng.random(n) < 0.5, 0.0, 0.02)])
    c = stepper.stepper_coefficients(RotorParams())
    C = np.ascontiguousarray(np.tile(c[:, None], (1, n)))
    compiled = pk.kernel(True)
    results = []
    for run, layout, fast in [(k, lay, f) for k in (compiled, stepper) for lay in ("one", "cols")
                              for f in (True, False)]:  # fmt: skip
        for torques in (None, D):
            X = X0.copy()
            W = np.zeros((3, n))
            Cx = c if layout == "one" else C
            P = np.zeros(3) if layout == "one" else np.zeros((3, n))
            (compiled.period_columns if run is compiled else stepper.period_columns)(Cx, dt, P)
            for _ in range(30):
                assert run.advance(Cx, P, X, u, torques, dt, fast, W) == -1
            results.append((torques is None, X))
    for none, X in results:
        ref = next(Y for n_, Y in results if n_ == none)
        np.testing.assert_array_equal(X, ref)
    assert not np.array_equal(results[0][1], results[1][1])  # the torques act


_PY = RotorStepper(jit=False)
_JIT = RotorStepper() if pk.jit_enabled() else None


@jit_only
@settings(max_examples=300, deadline=None)
@given(
    x1=st.floats(-50.0, 50.0),
    x2=st.floats(-30.0, 30.0),
    x3=st.one_of(st.just(0.0), st.floats(-30.0, 30.0)),
    u=st.floats(-5.0, 5.0),
    dt=st.sampled_from([0.001, 0.01, 0.02, 0.05]),
)
def test_one_period_same_on_both_executors(
    x1: float, x2: float, x3: float, u: float, dt: float
) -> None:
    """Any state, input and period: the same numbers compiled and in Python, and a rotor
    at rest at the end has exactly zero speed within the static level."""
    assert _JIT is not None
    got = _JIT.step(x1, x2, x3, u, dt)
    assert got == _PY.step(x1, x2, x3, u, dt)
    p = RotorParams()
    assert got[2] != 0.0 or abs(p.k_theta * got[0]) <= p.Tsl * (1 + 1e-12) or x3 != 0.0


@pytest.mark.parametrize("jit", [None, False])
def test_stuck_rotors_stay_exactly_at_rest(jit: bool | None) -> None:
    p = RotorParams()
    n = 200
    X = np.zeros((4, n))
    X[0] = np.linspace(-0.9, 0.9, n) * p.Tsl / p.k_theta  # within the static level
    u = np.zeros(n)
    st_ = BatchedRotorStepper(p, jit=jit)
    for _ in range(50):
        st_.advance(X, u, 0.01)
        assert np.all(X[2] == 0.0) and np.all(X[3] == 0.0)
        assert np.all(np.abs(p.k_theta * X[0]) <= p.Tsl)


@pytest.mark.parametrize("jit", [None, False])
def test_a_failed_rotor_changes_nothing_and_is_named(jit: bool | None) -> None:
    """A non-finite slipping rotor: ``RuntimeError`` naming its column and the cause; the
    whole batch is left as it was (all or nothing)."""
    rng = np.random.default_rng(2)
    X = _states(rng, 8)
    X[2, 3] = 1.0
    X[1, 3] = math.nan
    before = X.copy()
    with pytest.raises(RuntimeError, match="rotor 3: a non-finite state"):
        BatchedRotorStepper(jit=jit).advance(X, np.full(8, 1.0), 0.01)
    np.testing.assert_array_equal(X, before)
    with pytest.raises(RuntimeError, match="non-finite"):
        RotorStepper(jit=jit).step(0.0, math.nan, 1.0, 1.0, 0.01)


def test_bad_arguments_raise() -> None:
    for make in (RotorStepper, BatchedRotorStepper):
        with pytest.raises(ValueError, match="max_step"):
            make(max_step=0.0)
        with pytest.raises(ValueError, match="RotorParams"):
            make(params={"Ju": 1.0})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"dt = 1000\.0 s needs 1e\+06 sub-steps.*max_step"):
        stepper.check_substeps(1000.0, 0.001)
    assert stepper.check_substeps(0.01, 0.01) == 1 and stepper.check_substeps(0.025, 0.01) == 3


def test_without_numba_the_python_executor_is_used(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pk, "_JIT", False)
    monkeypatch.setattr(pk, "_COMPILED", None)
    assert not pk.jit_enabled() and not BatchedRotorStepper().kernel.compiled
    with pytest.raises(RuntimeError, match="not available"):
        RotorStepper(jit=True)


def _run(code: str, env: dict[str, str], cwd: Path | None = None) -> str:
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    return out.stdout + out.stderr


_STEP_BOTH = (
    "import gymnasium as gym, numpy as np, rotor_gym\n"
    "from rotor_gym import plant_kernel as pk\n"
    "e = gym.make_vec('RotorFriction-v0', num_envs=3, vectorization_mode='vector_entry_point')\n"
    "s = gym.make('RotorFriction-v0')\n"
    "e.reset(seed=0); s.reset(seed=0)\n"
    "for _ in range(50):\n"
    "    o, *_ = e.step(np.full((3, 1), 0.6, dtype=np.float32))\n"
    "    q, *_ = s.step(np.full(1, 0.6, dtype=np.float32))\n"
    "print(pk.jit_enabled(), repr(float(o[0, 0])), repr(float(q[0])))\n"
)


def test_rotor_gym_jit_0_runs_the_same_numbers_in_python() -> None:
    on = _run(_STEP_BOTH, dict(os.environ)).split()
    off = _run(_STEP_BOTH, {**os.environ, "ROTOR_GYM_JIT": "0"}).split()
    assert off[0] == "False" and off[1:] == on[-2:] and off[1] == off[2]


def _no_cache_locator(monkeypatch: pytest.MonkeyPatch) -> None:
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # type: ignore[attr-defined]
    monkeypatch.setattr(impl, "_locator_classes", [])


@jit_only
def test_no_cache_locator_decorates_without_the_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without a cache locator every function is decorated uncached, with one warning
    (compiling them is what the other tests do; the slow test below runs it end to end)."""
    _no_cache_locator(monkeypatch)
    with pytest.warns(RuntimeWarning, match="no writable cache directory") as rec:
        k = pk._compile()
    assert k is not None and k.compiled
    assert sum("no writable cache" in str(w.message) for w in rec) == 1
    assert type(k.step._cache).__name__ == "NullCache"  # type: ignore[attr-defined]


@jit_only
@pytest.mark.slow
def test_no_writable_cache_compiles_without_it(tmp_path: Path) -> None:
    """No cache locator (a read-only install without a writable ``NUMBA_CACHE_DIR``): the
    envs, observed ones included, still build and step, compiled, with one warning per
    compiled module."""
    pkg = tmp_path / "site"
    ignore = shutil.ignore_patterns("__pycache__")
    root = Path(pk.__file__).parent.parent
    for name in ("rotor_gym", "observers"):
        shutil.copytree(root / name, pkg / name, ignore=ignore)
    code = (
        "import warnings\n"
        "warnings.simplefilter('always')\n"
        "from numba.core import caching\n"
        "impl = getattr(caching, 'CacheImpl', None) or caching._CacheImpl\n"
        "impl._locator_classes = []  # what a read-only install without a cache dir leaves\n"
        + _STEP_BOTH
        + "o = gym.make('RotorFrictionObserved-v0'); o.reset(seed=0)\n"
        "print('observed', o.step(np.full(1, 0.4, dtype=np.float32))[0].shape)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("HOME", "NUMBA_CACHE_DIR")}
    env["PYTHONPATH"] = str(pkg)
    out = _run(code, env, cwd=tmp_path)
    assert "True" in out.split() and "observed (3,)" in out
    assert out.count("no writable cache directory for the compiled rotor stepper") == 1
    assert out.count("no writable cache directory for the compiled SPR observer") == 1
