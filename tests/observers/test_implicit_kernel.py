"""The compiled SPR observer kernel (observers.implicit_kernel) against an independent
reference.

``_ReferenceObserver`` below is a plain numpy implementation of ``SPRObserver.update``,
written here as the reference: per sub-step ``x_theta = S (x + theta h v) - theta h S G w`` with
the resolvent of ``rho`` (``rotor_gym.friction.friction_resolvent`` for the rotor), the
transition damping and the stiff output.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from observers import (
    DryFriction,
    LinearMap,
    LureSystem,
    SPRObserver,
    lagrange_weights,
    rotor_design,
    rotor_lure_system,
)
from observers import implicit_kernel as ik
from observers.spr import observer_matrices
from rotor_gym import RotorParams
from rotor_gym.friction import friction_resolvent
from rotor_gym.simulation import simulate

pytestmark = pytest.mark.skipif(not ik.jit_enabled(), reason="numba not available")

TABLE_I = RotorParams()


# ----------------------------------------------------------------- the reference
class _ReferenceStep:
    """The implicit step of ``ImplicitLureStep`` written out in numpy (any batch)."""

    def __init__(self, F, G, M, rho, h, theta):
        n = F.shape[0]
        S = np.linalg.inv(np.eye(n) - theta * h * F)
        self.S_T, self.SG, self.MS = S.T.copy(), (S @ G).ravel(), (M @ S).ravel()
        self.b = float(theta * h * (M @ S @ G)[0, 0])
        self.th, self.theta, self.rho = theta * h, theta, rho

    def __call__(self, x, v, d):
        r = x + self.th * v
        a = r @ self.MS + d
        z = np.asarray(self.rho.resolvent(a, self.b), dtype=np.float64)
        w = (a - z) / self.b
        x_th = r @ self.S_T - (self.th * w)[..., None] * self.SG
        return (x_th if self.theta == 1.0 else 2.0 * x_th - x), z


class _ReferenceObserver:
    """``SPRObserver`` (numpy) as before the compiled kernel."""

    def __init__(self, system, L, K, x0, dt, substeps, method, y_interp, y0, damping, stiff):
        self.L, self.K, F, M = observer_matrices(system.A, L, system.C, system.H, K)
        h = dt / substeps
        theta = 0.5 if method == "midpoint" else 1.0
        self.step = _ReferenceStep(F, system.G, M, system.rho, h, theta)
        self.half = _ReferenceStep(F, system.G, M, system.rho, 0.5 * h, 1.0)
        self.damping, self.stiff = damping and theta == 0.5, stiff and theta == 0.5
        self.n = substeps
        self.tau = (np.arange(substeps) + (0.5 if theta == 0.5 else 1.0)) / substeps
        self.tau_end = (np.arange(substeps) + 1.0) / substeps
        self.B_T, self.L_T, self.K_row = system.B.T, self.L.T, self.K[0]
        self.x = np.array(x0, dtype=np.float64)
        self.hist: deque = deque(maxlen={"linear": 1, "quadratic": 2, "cubic": 3}[y_interp])
        if y0 is not None:
            self.hist.append(np.asarray(y0, dtype=np.float64).reshape(*self.x.shape[:-1], 1))
        self.z_prev = None

    def update(self, u, y):
        y_ = np.asarray(y, dtype=np.float64).reshape(*self.x.shape[:-1], 1)
        u_ = np.asarray(u, dtype=np.float64).reshape(*self.x.shape[:-1], 1)
        samples = [*self.hist, y_]
        nodes = np.arange(-len(samples) + 2, 2, dtype=np.float64)
        W, W_end = lagrange_weights(nodes, self.tau), lagrange_weights(nodes, self.tau_end)
        Y = np.stack(np.broadcast_arrays(*samples), axis=0)
        Bu = u_ @ self.B_T
        x, z_prev, x_bar = self.x, self.z_prev, self.x
        for i in range(self.n):
            yi = np.tensordot(W[i], Y, axes=(0, 0))
            v, d = Bu + yi @ self.L_T, yi @ self.K_row
            x_new, z = self.step(x, v, d)
            if self.damping and z_prev is not None:
                switched = (z == 0.0) != (z_prev == 0.0)
                if np.any(switched):
                    ye = np.tensordot(W_end[i], Y, axes=(0, 0))
                    x_half, _ = self.half(x, v, d)
                    x_eul, z_eul = self.half(x_half, Bu + ye @ self.L_T, ye @ self.K_row)
                    x_new = np.where(switched[..., None], x_eul, x_new)
                    z = np.where(switched, z_eul, z)
            x_bar = 0.5 * (x + x_new)
            x, z_prev = x_new, z
        out = self.half(x_bar, Bu + y_ @ self.L_T, y_ @ self.K_row)[0] if self.stiff else x
        self.x, self.z_prev = x, z_prev
        self.hist.append(y_.copy())
        return out


# ----------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def design():
    return rotor_design(TABLE_I)


@pytest.fixture(scope="module")
def system():
    return rotor_lure_system(TABLE_I)


def _inputs(kind: str, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "paper":
        return np.full(n, 2.0)  # the paper's stick-slip run
    if kind == "iid":
        return rng.uniform(-5.0, 5.0, n)  # breakaways and stops every few steps
    return np.clip(np.cumsum(rng.normal(0.0, 0.3, n)), -5.0, 5.0)  # slow drifts


def _noisy_y(X: np.ndarray, noise: float, quant: float, seed: int = 1) -> np.ndarray:
    y = X[:, 0].copy()
    if quant:
        y = quant * np.floor(y / quant)
    if noise:
        y = y + noise * np.random.default_rng(seed).standard_normal(y.size)
    return y


def _compare(system, design, u, y, dt=0.01, x0=(3.0, 3.0, 3.0), **kw):
    """Max |x^_kernel - x^_reference| over the run, and the kernel's estimates."""
    opts = {"substeps": 10, "method": "midpoint", "y_interp": "cubic"}
    opts.update({k: v for k, v in kw.items() if k in opts})
    damping = kw.get("transition_damping", True)
    stiff = kw.get("stiff_output", True)
    obs = SPRObserver(system, design.L, design.K, x0, dt, y0=y[:1], **kw)
    assert obs.uses_kernel
    ref = _ReferenceObserver(
        system, design.L, design.K, x0, dt, opts["substeps"], opts["method"],
        opts["y_interp"], y[:1], damping, stiff,
    )  # fmt: skip
    err = 0.0
    est = []
    for k in range(u.size):
        a = obs.update([float(u[k])], [float(y[k + 1])])
        b = ref.update([u[k]], [y[k + 1]])
        err = max(err, float(np.abs(a - b).max()))
        est.append(a)
    return err, np.array(est)


# ----------------------------------------------------------------- equality
def test_paper_run_equals_the_reference(system, design):
    """Default observer (10 sub-steps, cubic, midpoint + damping + stiff output), the
    paper's 20 s run: the estimates agree to 1e-12 at every sample."""
    u = _inputs("paper", 2000)
    X = simulate(np.zeros(3), u, 0.01, TABLE_I)
    err, est = _compare(system, design, u, X[:, 0])
    assert err <= 1e-12
    assert np.abs(est[-500:] - X[-500:]).max() < 1e-3  # and it converged (sanity)


@pytest.mark.parametrize(
    "kw",
    [
        {"method": "euler"},
        {"transition_damping": False, "stiff_output": False},
        {"y_interp": "linear"},
        {"y_interp": "quadratic", "substeps": 3},
        {"substeps": 1},
    ],
    ids=["euler", "plain-midpoint", "linear", "quadratic-3", "one-substep"],
)
@pytest.mark.parametrize("kind", ["iid", "walk"])
def test_variants_equal_the_reference(system, design, kw, kind):
    u = _inputs(kind, 400, seed=len(kind))
    X = simulate(np.zeros(3), u, 0.01, TABLE_I)
    err, _ = _compare(system, design, u, X[:, 0], **kw)
    assert err <= 1e-12


@pytest.mark.parametrize(
    ("noise", "quant"), [(1e-3, 0.0), (0.0, 2 * math.pi / 2000), (1e-3, 1e-3)]
)
def test_noisy_and_quantized_output_equal_the_reference(system, design, noise, quant):
    u = _inputs("iid", 400, seed=3)
    X = simulate(np.zeros(3), u, 0.01, TABLE_I)
    err, _ = _compare(system, design, u, _noisy_y(X, noise, quant))
    assert err <= 1e-12


@pytest.mark.slow
@pytest.mark.parametrize("method", ["midpoint", "euler"])
@pytest.mark.parametrize("kind", ["paper", "iid", "walk"])
def test_long_runs_equal_the_reference(system, design, method, kind):
    u = _inputs(kind, 2000, seed=7)
    X = simulate(np.zeros(3), u, 0.01, TABLE_I)
    err, _ = _compare(system, design, u, _noisy_y(X, 1e-4, 0.0), method=method)
    assert err <= 1e-12


@pytest.mark.parametrize(
    "rho", [DryFriction(level=1.0, viscous=0.3), LinearMap(0.7)], ids=["dry", "linear"]
)
def test_generic_stribeck_maps_equal_the_numpy_path(rho):
    """DryFriction and LinearMap are of the Stribeck form: kernel == numpy path."""
    A = np.array([[0.0, 1.0], [-2.0, -0.5]])
    s = LureSystem(A, [0.0, 1.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0], rho)
    L, K = np.array([[1.0], [0.5]]), np.array([[0.2]])
    rng = np.random.default_rng(5)
    fast = SPRObserver(s, L, K, [1.0, -1.0], 0.05, substeps=5, y0=[0.0])
    slow = SPRObserver(s, L, K, [1.0, -1.0], 0.05, substeps=5, y0=[0.0])
    slow._coef = None  # the numpy path of the same object
    slow.reset([1.0, -1.0], [0.0])
    assert fast.uses_kernel and not slow.uses_kernel
    for _ in range(300):
        u, y = [float(rng.uniform(-3, 3))], [float(rng.normal())]
        np.testing.assert_allclose(fast.update(u, y), slow.update(u, y), rtol=0, atol=1e-13)
    np.testing.assert_allclose(fast.friction_argument, slow.friction_argument, rtol=0, atol=1e-13)


# ----------------------------------------------------------------- batches
def test_batch_equals_single_observers_bitwise(system, design):
    """One kernel call for N observers gives each exactly what it gets alone."""
    rng = np.random.default_rng(11)
    N = 7
    x0 = rng.normal(size=(N, 3)) * 3
    batch = SPRObserver(system, design.L, design.K, x0, 0.01, y0=np.zeros(N))
    singles = [SPRObserver(system, design.L, design.K, x, 0.01, y0=[0.0]) for x in x0]
    for _ in range(200):
        u = rng.uniform(-5, 5, N)
        y = rng.normal(size=N) * 0.5
        xb = batch.update(u[:, None], y)
        for i, o in enumerate(singles):
            np.testing.assert_array_equal(o.update([float(u[i])], [float(y[i])]), xb[i])
    assert batch.x_hat.shape == (N, 3) and batch.batch_shape == (N,)


def test_large_batch_in_stick_slip_equals_single_observers_bitwise(system, design):
    """Above ``_SMALL_N`` the kernel gathers the slipping observers and solves the common
    resolvent case in vectorised loops, the rest by the scalar resolvent: each observer
    still gets exactly what it gets alone (paper input, i.i.d. and drifting inputs: long
    slip phases, breakaways, stops, anchors refreshed by their error bound)."""
    kinds = ("paper", "iid", "drift")
    runs = [(kind, seed) for kind in kinds for seed in range(6)]
    T = 300
    U = np.stack([_inputs(kind, T, seed) for kind, seed in runs], axis=1)  # (T, N)
    Y = np.stack(
        [
            _noisy_y(simulate(np.zeros(3), U[:, j], 0.01, TABLE_I), 1e-3, 0.0, seed=j)
            for j in range(len(runs))
        ],
        axis=1,
    )[1:]
    N = len(runs)
    assert N > ik._SMALL_N
    batch = SPRObserver(system, design.L, design.K, np.full((N, 3), 3.0), 0.01, y0=Y[0])
    singles = [
        SPRObserver(system, design.L, design.K, [3.0, 3.0, 3.0], 0.01, y0=[float(Y[0, j])])
        for j in range(N)
    ]
    slipping = 0
    for k in range(1, T):
        xb = batch.update(U[k - 1][:, None], Y[k])
        slipping += int(np.count_nonzero(batch.friction_argument))
        for j, o in enumerate(singles):
            np.testing.assert_array_equal(o.update([float(U[k - 1, j])], [float(Y[k, j])]), xb[j])
    assert slipping > 0.3 * N * (T - 1)  # the slip path was exercised


@pytest.mark.parametrize("threads", [2, 3, None])
def test_threaded_blocks_equal_one_block_bitwise(system, design, threads, monkeypatch):
    """A batch split into column blocks stepped by worker threads gives bit for bit what
    one block gives (stick-slip runs, restarts inside every block, friction argument)."""
    monkeypatch.setattr("observers.threads.MIN_BLOCK", 8)  # threads=None: several blocks
    rng = np.random.default_rng(5)
    N, T = 37, 150
    U = rng.uniform(-1.0, 5.0, (T, N))
    Y = np.cumsum(rng.normal(scale=0.02, size=(T, N)), axis=0)
    one = SPRObserver(system, design.L, design.K, np.full((N, 3), 3.0), 0.01, y0=Y[0])
    split = SPRObserver(
        system, design.L, design.K, np.full((N, 3), 3.0), 0.01, y0=Y[0], threads=threads
    )
    assert len(split._bufs) > 1
    for k in range(1, T):
        if k % 40 == 0:
            idx = rng.choice(N, size=9, replace=False)
            x0 = rng.normal(size=(9, 3))
            one.restart(idx, x0, Y[k - 1, idx])
            split.restart(idx, x0, Y[k - 1, idx])
        np.testing.assert_array_equal(split.update(U[k - 1], Y[k]), one.update(U[k - 1], Y[k]))
        np.testing.assert_array_equal(split.friction_argument, one.friction_argument)


def test_threaded_failure_changes_no_block(system, design):
    """A non-finite estimate in one block raises with the observer's batch index and
    leaves every block (also those that advanced) unchanged."""
    N = 12
    obs = SPRObserver(system, design.L, design.K, np.zeros((N, 3)), 0.01, threads=3)
    obs.update(np.ones(N), np.full(N, 0.1))
    before, z = obs.x_hat, obs.friction_argument
    y = np.full(N, 0.1)
    y[9] = 1e308
    with pytest.raises(ValueError, match="observer 9"):
        obs.update(np.ones(N), y)
    np.testing.assert_array_equal(obs.x_hat, before)
    np.testing.assert_array_equal(obs.friction_argument, z)
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="threads"):
            SPRObserver(system, design.L, design.K, np.zeros((N, 3)), 0.01, threads=bad)


def test_batch_inputs_are_validated(system, design):
    """The batch's fast input path (float64 arrays) and the general one refuse the same
    bad inputs, and change nothing."""
    N = 6
    obs = SPRObserver(system, design.L, design.K, np.zeros((N, 3)), 0.01, threads=2)
    obs.update(np.ones(N), np.full(N, 0.1))
    before = obs.x_hat
    nan = np.ones(N)
    nan[4] = np.nan
    for u, y in (
        (nan, np.zeros(N)),
        (np.ones(N), nan),
        (np.ones(N), np.full(N, np.inf)),
        (np.ones(N - 1), np.zeros(N)),
        (np.ones((N, 2)), np.zeros(N)),
        (nan.tolist(), np.zeros(N)),
        (np.ones(N, dtype=np.float32) * np.float32(np.nan), np.zeros(N)),
    ):
        with pytest.raises(ValueError):
            obs.update(u, y)
        np.testing.assert_array_equal(obs.x_hat, before)
    a = obs.update(np.ones((N, 1)), np.zeros((N, 1)))  # (N, 1) and lists are accepted
    obs.reset(np.zeros((N, 3)))
    obs.update(np.ones(N), np.full(N, 0.1))
    np.testing.assert_array_equal(obs.update([1.0] * N, [0.0] * N), a)


def test_batch_shape_two_axes(system, design):
    x0 = np.arange(12.0).reshape(2, 2, 3) / 4
    batch = SPRObserver(system, design.L, design.K, x0, 0.01)
    single = SPRObserver(system, design.L, design.K, x0[1, 0], 0.01)
    for k in range(20):
        xb = batch.update(np.full((2, 2, 1), 1.5), np.full((2, 2), 0.01 * k))
        np.testing.assert_array_equal(single.update([1.5], [0.01 * k]), xb[1, 0])
    assert batch.friction_argument.shape == (2, 2)


def test_restart_equals_a_fresh_observer(system, design):
    """restart(index, ...) restarts those observers as a new one would start; the others
    continue unchanged (different sample-history lengths in one batch)."""
    rng = np.random.default_rng(2)
    N = 5
    batch = SPRObserver(system, design.L, design.K, np.full((N, 3), 3.0), 0.01, y0=np.zeros(N))
    singles = [
        SPRObserver(system, design.L, design.K, [3.0, 3.0, 3.0], 0.01, y0=[0.0]) for _ in range(N)
    ]
    for k in range(60):
        if k in (10, 11, 30):
            idx = np.array([1, 3]) if k != 11 else np.array([3])
            x0 = rng.normal(size=(idx.size, 3))
            y0 = rng.normal(size=idx.size)
            batch.restart(idx, x0, y0)
            for j, i in enumerate(idx):
                singles[i].reset(x0[j], [y0[j]])
        u, y = rng.uniform(-5, 5, N), rng.normal(size=N)
        xb = batch.update(u, y)
        for i, o in enumerate(singles):
            np.testing.assert_array_equal(o.update([float(u[i])], [float(y[i])]), xb[i])
    batch.restart([0], [0.0, 0.0, 0.0])  # without y0: first period uses the new sample only
    singles[0].reset([0.0, 0.0, 0.0])
    np.testing.assert_array_equal(
        batch.update(np.ones(N), np.ones(N))[0], singles[0].update([1.0], [1.0])
    )


def test_restart_bad_arguments_change_nothing(system, design):
    batch = SPRObserver(system, design.L, design.K, np.zeros((3, 3)), 0.01, y0=np.zeros(3))
    batch.update(np.ones(3), np.full(3, 0.1))
    before = batch.x_hat
    for args, match in (
        (([3], [0.0, 0.0, 0.0]), "index"),
        (([-1], [0.0, 0.0, 0.0]), "index"),
        ((["a"], [0.0, 0.0, 0.0]), "index"),
        (([0, 1], np.zeros((3, 3))), "x0_hat"),
        (([0], [np.nan, 0.0, 0.0]), "x0_hat"),
        (([0, 1], np.zeros((2, 3)), [0.0]), "y0"),
        (([0], np.zeros(3), [np.inf]), "y0"),
    ):
        with pytest.raises(ValueError, match=match):
            batch.restart(*args)
        np.testing.assert_array_equal(batch.x_hat, before)


# ----------------------------------------------------------------- the resolvent
def _rotor_coef(system, design):
    obs = SPRObserver(system, design.L, design.K, [0.0, 0.0, 0.0], 0.01)
    assert obs._coef is not None
    return obs._coef, obs._step.b, obs._half.b


@settings(max_examples=300, deadline=None)
@given(
    a=st.floats(-50.0, 50.0),
    k=st.sampled_from([0, 1]),
    anchor=st.floats(0.0, 60.0),
    age=st.sampled_from([0.0, 1e-16, 1.0]),
)
def test_anchored_resolvent_is_the_exact_resolvent(system, design, a, k, anchor, age):
    """From any anchor (none, near, far, with a stale error bound) the kernel's resolvent
    returns the root of friction_resolvent's equation to round-off, with stick decided
    identically."""
    c, b0, b1 = _rotor_coef(system, design)
    b = (b0, b1)[k]
    rho = system.rho
    e1 = math.tanh(c[ik._C1] * anchor)
    e2 = math.tanh(c[ik._C2] * anchor)
    z, sa, f1, f2, _ = ik._resolvent(c, k, a, anchor, e1, e2, age)
    ref = float(friction_resolvent(a, b, rho.params, rho.m))
    assert (z == 0.0) == (ref == 0.0)
    assert abs(z - ref) <= 4e-15 * max(1.0, abs(ref))
    if z != 0.0:  # the returned anchor carries its tanh values
        assert sa > 0.0
        assert abs(f1 - math.tanh(c[ik._C1] * sa)) < 1e-14
        assert abs(f2 - math.tanh(c[ik._C2] * sa)) < 1e-14


@pytest.mark.parametrize("direction", [-1.0, 1.0])
def test_resolvent_chain_from_saturation_stays_exact(system, design, direction):
    """A long slip phase carried on one anchor: the root moves by up to ~0.06 per call,
    down from (or up to) tanh saturation, where the addition theorem amplifies the
    anchor's error; the carried error bound triggers exact tanh in time.

    The invariant: the anchor's true tanh error stays within the bound the kernel carries
    (plus the rounding of the exact tanh it is compared with), and that bound below the
    tolerance ``etol`` whose effect on the root is below the Newton acceptance."""
    c, b0, _ = _rotor_coef(system, design)
    rho = system.rho
    etol = c[ik._ETOL]
    sa, e1, e2, err = 0.0, 0.0, 0.0, 0.0
    worst = 0.0
    for i in range(400):
        s_target = 4.0 + direction * (3.9 * math.sin(i / 40.0))  # c1 s from 0.3 to 22
        a = s_target + b0 * (rho.params.Tsl + 0.1)
        z, sa, e1, e2, err = ik._resolvent(c, 0, a, sa, e1, e2, err)
        ref = float(friction_resolvent(a, b0, rho.params, rho.m))
        worst = max(worst, abs(z - ref) / max(1.0, abs(ref)))
        assert err < etol
        assert abs(e1 - math.tanh(c[ik._C1] * sa)) <= err + 2.3e-16
        assert abs(e2 - math.tanh(c[ik._C2] * sa)) <= err + 2.3e-16
    assert worst <= 1e-15


def test_tanh_shift_matches_tanh():
    rng = np.random.default_rng(0)
    t = rng.uniform(-5, 5, 2000)
    x = rng.uniform(-ik._SERIES_MAX, ik._SERIES_MAX, 2000)
    got = np.array([ik._tanh_shift(math.tanh(ti), xi) for ti, xi in zip(t, x, strict=True)])
    np.testing.assert_allclose(got, np.tanh(t + x), rtol=0, atol=1e-15)


# ----------------------------------------------------------------- errors, fallback
def test_non_finite_estimate_raises_and_keeps_state(system, design):
    obs = SPRObserver(system, design.L, design.K, [3.0, 3.0, 3.0], 0.01, y0=[0.0])
    obs.update([2.0], [0.01])
    before, z = obs.x_hat, obs.friction_argument
    with pytest.raises(ValueError, match="non-finite"):
        obs.update([2.0], [1e308])  # overflows inside the step
    np.testing.assert_array_equal(obs.x_hat, before)
    np.testing.assert_array_equal(obs.friction_argument, z)
    batch = SPRObserver(system, design.L, design.K, np.zeros((3, 3)), 0.01)
    with pytest.raises(ValueError, match="observer 1"):
        batch.update(np.zeros(3), np.array([0.0, 1e308, 0.0]))
    np.testing.assert_array_equal(batch.x_hat, np.zeros((3, 3)))


def test_scalar_inputs_are_validated(system, design):
    obs = SPRObserver(system, design.L, design.K, [3.0, 3.0, 3.0], 0.01, y0=[0.0])
    before = obs.x_hat
    for u, y in (
        (math.nan, 0.0),
        ([2.0], [math.inf]),
        (np.array([np.nan]), [0.0]),
        ([2.0, 1.0], [0.0]),
        ([2.0], "y"),
        (np.array(["a"]), [0.0]),
    ):
        with pytest.raises(ValueError):
            obs.update(u, y)
        np.testing.assert_array_equal(obs.x_hat, before)
    a = obs.update(2.0, 0.01)  # floats, (1,) arrays and numpy scalars are all accepted
    obs.reset(before, [0.0])
    b = obs.update(np.array([2.0]), np.float64(0.01))
    np.testing.assert_array_equal(a, b)


def test_stribeck_form_hook_is_checked():
    class Bad:
        dim = 1

        def __call__(self, z):
            return np.asarray(z)

        def interval(self, z):
            return np.asarray(z), np.asarray(z)

        def resolvent(self, a, b):
            return np.asarray(a)

        def stribeck_form(self):
            return (1.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    with pytest.raises(ValueError, match="must return a StribeckForm"):
        ik.stribeck_form(Bad())
    Bad.stribeck_form = lambda self: ik.StribeckForm(-1.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # type: ignore[method-assign]
    with pytest.raises(ValueError, match="level >= 0"):
        ik.stribeck_form(Bad())
    assert ik.stribeck_form(LinearMap(0.5)) == ik.StribeckForm(0, 0, 0, 0, 0, 0.5)


def test_without_numba_the_numpy_path_gives_the_same_estimates():
    """OBSERVERS_JIT=0: no kernel, same estimates (to round-off), restart refused."""
    code = (
        "import json\n"
        "from observers import SPRObserver, rotor_design, rotor_lure_system\n"
        "s, d = rotor_lure_system(), rotor_design()\n"
        "o = SPRObserver(s, d.L, d.K, [3.0, 3.0, 3.0], 0.01, y0=[0.0])\n"
        "assert not o.uses_kernel\n"
        "print(json.dumps([o.update([2.0], [0.001 * k]).tolist() for k in range(50)][-1]))\n"
        "try:\n"
        "    o.restart([0], [0.0, 0.0, 0.0])\n"
        "except NotImplementedError:\n"
        "    print('refused')\n"
    )
    env = dict(os.environ, OBSERVERS_JIT="0")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    last, refused = out.stdout.strip().splitlines()
    assert refused == "refused"
    s, d = rotor_lure_system(), rotor_design()
    o = SPRObserver(s, d.L, d.K, [3.0, 3.0, 3.0], 0.01, y0=[0.0])
    xs = [o.update([2.0], [0.001 * k]) for k in range(50)]
    np.testing.assert_allclose(xs[-1], json.loads(last), rtol=0, atol=1e-12)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_threaded_observer_works_in_a_forked_child(system, design):
    """A child forked after the worker threads started gets its own (no deadlock)."""
    N = 8
    obs = SPRObserver(system, design.L, design.K, np.zeros((N, 3)), 0.01, threads=2)
    expect = obs.update(np.ones(N), np.full(N, 0.1))
    obs.reset(np.zeros((N, 3)))
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: step, report, leave without running pytest's teardown
        try:
            ok = np.array_equal(obs.update(np.ones(N), np.full(N, 0.1)), expect)
            os.write(write, b"1" if ok else b"0")
        finally:
            os._exit(0)
    os.close(write)
    _, status = os.waitpid(pid, 0)
    assert os.read(read, 1) == b"1" and status == 0


def test_no_cache_locator_compiles_without_the_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    """A read-only install without a writable ``NUMBA_CACHE_DIR`` (no cache locator): the
    kernel is decorated uncached with one warning instead of raising."""
    pytest.importorskip("numba")
    from numba.core import caching

    from observers import implicit_kernel as ik

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # type: ignore[attr-defined]
    monkeypatch.setattr(impl, "_locator_classes", [])
    monkeypatch.setattr(ik, "_JIT", None)
    monkeypatch.setattr(ik, "_KERNEL", None)
    monkeypatch.delenv("OBSERVERS_JIT", raising=False)
    with pytest.warns(RuntimeWarning, match="no writable cache directory") as rec:
        kernel = ik.kernels()
    assert kernel is not None and type(kernel._cache).__name__ == "NullCache"  # type: ignore[attr-defined]
    assert sum("no writable cache" in str(w.message) for w in rec) == 1
