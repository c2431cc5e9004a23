"""Tests of the implicit (chattering-free) observer discretisation and its accuracy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from observers import (
    DryFriction,
    ImplicitLureStep,
    LinearMap,
    LureSystem,
    SPRObserver,
    error_bound,
    lagrange_weights,
    rotor_design,
    rotor_lure_system,
)
from rotor_gym import RotorParams
from rotor_gym.simulation import simulate

TABLE_I = RotorParams()


@pytest.fixture(scope="module")
def design():
    return rotor_design(TABLE_I)


@pytest.fixture(scope="module")
def system():
    return rotor_lure_system(TABLE_I)


def _V(e, P):
    return float(e @ P @ e)


# ----------------------------------------------------------------- the implicit step
@pytest.mark.parametrize("method", ["midpoint", "euler"])
def test_step_solves_the_implicit_inclusion(system, method):
    step = ImplicitLureStep.for_plant(system, 0.01, method)
    rng = np.random.default_rng(1)
    x = rng.normal(size=(200, 3)) * [1.0, 3.0, 3.0]
    x[:50, 2] = 0.0
    v = system.B.ravel() * rng.uniform(-5, 5, size=(200, 1))
    x1, z, w = step(x, v, 0.0)
    th = 0.5 if method == "midpoint" else 1.0
    xe = x1 if method == "euler" else 0.5 * (x + x1)  # evaluation point
    res = xe - x - th * 0.01 * (xe @ system.A.T + v - w[:, None] * system.G.ravel())
    assert np.max(np.abs(res)) < 1e-13
    np.testing.assert_allclose(z, xe[:, 2], rtol=0, atol=1e-14)  # z = H x there
    lo, hi = system.rho.interval(z)
    assert np.all((w >= lo - 1e-12) & (w <= hi + 1e-12))  # w in rho(z)
    assert np.any(z == 0.0)  # some stick exactly


def test_linear_midpoint_is_cayley_transform():
    A = np.array([[0.0, 1.0], [-2.0, -0.3]])
    s = LureSystem(A, [0.0, 1.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0], LinearMap(0.0))
    h = 0.05
    step = ImplicitLureStep.for_plant(s, h)
    x = np.array([1.0, -0.5])
    x1, _, _ = step(x, np.zeros(2), 0.0)
    cay = np.linalg.solve(np.eye(2) - 0.5 * h * A, (np.eye(2) + 0.5 * h * A) @ x)
    np.testing.assert_allclose(x1, cay, rtol=0, atol=1e-15)


def test_stick_is_exact_no_chattering():
    # a mass on a spring-free dry-friction contact, pushed by less than the static level:
    # the velocity must stay exactly 0.0 at every step (explicit schemes chatter here)
    s = LureSystem([[0.0]], [1.0], [1.0], [1.0], [1.0], DryFriction(level=1.0))
    step = ImplicitLureStep.for_plant(s, 0.01)
    x = np.array([0.0])
    for _ in range(1000):
        x, z, w = step(x, np.array([0.7]), 0.0)
        assert x[0] == 0.0 and z == 0.0 and w == pytest.approx(0.7)
    x, z, _ = step(x, np.array([1.3]), 0.0)
    assert x[0] > 0.0  # slip starts as soon as the push exceeds the level


def test_step_rejects_nonresolvent_step():
    # b = theta h M S G <= 0: the implicit step would not be a resolvent of rho
    s = LureSystem([[0.0]], [1.0], [1.0], [1.0], [-1.0], DryFriction())
    with pytest.raises(ValueError, match="not > 0"):
        ImplicitLureStep.for_plant(s, 0.01)
    with pytest.raises(ValueError, match="step size"):
        ImplicitLureStep.for_plant(s, 0.0)
    with pytest.raises(ValueError, match="method"):
        ImplicitLureStep.for_plant(rotor_lure_system(), 0.01, "rk4")  # type: ignore[arg-type]


# ----------------------------------------------------------------- exact dissipation
@settings(max_examples=40, deadline=None)
@given(
    x0=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    xh0=st.lists(st.floats(-5, 5), min_size=3, max_size=3),
    u=st.lists(st.floats(-5, 5), min_size=1, max_size=8),
    h=st.sampled_from([1e-3, 1e-2, 0.05, 0.2]),
    method=st.sampled_from(["midpoint", "euler"]),
    stuck=st.booleans(),
)
def test_lyapunov_function_nonincreasing_exactly(design, system, x0, xh0, u, h, method, stuck):
    """Plant and observer by the same implicit rule: V = e^T P e never increases."""
    x = np.array(x0)
    if stuck:
        x[2] = 0.0
    P, Q = design.P, design.Q
    plant = ImplicitLureStep.for_plant(system, h, method)
    obs = SPRObserver(
        system,
        design.L,
        design.K,
        xh0,
        h,
        substeps=1,
        method=method,
        y_interp="linear",
        y0=system.C @ x,
        transition_damping=False,
        stiff_output=False,
    )  # fmt: skip  (the plain rule (10), as the plant)
    V = _V(x - obs.x_hat, P)
    for k in range(40):
        uk = u[k % len(u)]
        x_new, _, _ = plant(x, system.B.ravel() * uk, 0.0)
        xh_old = obs.x_hat
        xh = obs.update([uk], system.C @ x_new)
        e_old, e_new = x - xh_old, x_new - xh
        V_new = _V(e_new, P)
        em = e_new if method == "euler" else 0.5 * (e_old + e_new)
        dissipation = h * float(em @ Q @ em)
        tol = 1e-12 * (V + 1.0)
        assert V_new <= V + tol
        assert V_new - V <= -dissipation + tol
        x, V = x_new, V_new


# ----------------------------------------------------------------- the observer
def test_lagrange_weights_exact_for_cubics():
    nodes = np.array([-2.0, -1.0, 0.0, 1.0])
    pts = np.linspace(0, 1, 7)
    W = lagrange_weights(nodes, pts)
    poly = np.polynomial.Polynomial([0.3, -1.0, 2.0, 0.7])
    np.testing.assert_allclose(W @ poly(nodes), poly(pts), atol=1e-14)
    with pytest.raises(ValueError, match="distinct"):
        lagrange_weights([0.0, 0.0], [0.5])


def test_batch_equals_independent_observers(design, system):
    rng = np.random.default_rng(3)
    x0s = rng.normal(size=(4, 3)) * 3
    batch = SPRObserver(system, design.L, design.K, x0s, 0.01, substeps=4, y0=np.zeros(4))
    singles = [
        SPRObserver(system, design.L, design.K, x0, 0.01, substeps=4, y0=[0.0]) for x0 in x0s
    ]
    assert batch.batch_shape == (4,)
    for _ in range(30):
        u = rng.uniform(-5, 5, size=(4, 1))
        y = rng.normal(size=(4, 1))
        xb = batch.update(u, y)
        for i, o in enumerate(singles):
            np.testing.assert_allclose(o.update(u[i], y[i]), xb[i], rtol=0, atol=1e-13)


def test_observer_bad_inputs_leave_state_unchanged(design, system):
    obs = SPRObserver(system, design.L, design.K, [3.0, 3.0, 3.0], 0.01, y0=[0.0])
    obs.update([2.0], [0.001])
    before = obs.x_hat
    for u, y in (([np.nan], [0.0]), ([2.0], [np.inf]), ([2.0, 1.0], [0.0]), ([2.0], "y")):
        with pytest.raises(ValueError):
            obs.update(u, y)
        np.testing.assert_array_equal(obs.x_hat, before)
    assert obs.t == pytest.approx(0.01)
    with pytest.raises(ValueError, match="substeps"):
        SPRObserver(system, design.L, design.K, [0, 0, 0], 0.01, substeps=0)
    with pytest.raises(ValueError, match="dt"):
        SPRObserver(system, design.L, design.K, [0, 0, 0], -0.01)
    with pytest.raises(ValueError, match="y_interp"):
        SPRObserver(system, design.L, design.K, [0, 0, 0], 0.01, y_interp="spline")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="x0_hat"):
        SPRObserver(system, design.L, design.K, [0, 0], 0.01)
    with pytest.raises(ValueError, match="L must have shape"):
        SPRObserver(system, design.L[:2], design.K, [0, 0, 0], 0.01)
    with pytest.raises(ValueError, match="x0_hat must be finite"):
        obs.reset([np.nan, 0.0, 0.0])
    np.testing.assert_array_equal(obs.x_hat, before)
    two = LureSystem(
        -np.eye(2), np.eye(2), np.eye(2), np.eye(2), np.eye(2), _TwoDim()
    )  # l = 2: no scalar resolvent reduction
    with pytest.raises(ValueError, match="scalar rho"):
        SPRObserver(two, np.eye(2), np.eye(2), [0, 0], 0.01)


class _TwoDim:
    dim = 2

    def __call__(self, z):
        return np.asarray(z)

    def interval(self, z):
        return np.asarray(z), np.asarray(z)

    def resolvent(self, a, b):
        return np.asarray(a) / (1 + np.asarray(b))


def test_reset(design, system):
    obs = SPRObserver(system, design.L, design.K, [3.0, 3.0, 3.0], 0.01, y0=[0.0])
    obs.update([2.0], [0.01])
    np.testing.assert_array_equal(obs.reset(), [3.0, 3.0, 3.0])
    assert obs.t == 0.0
    np.testing.assert_array_equal(obs.reset(np.zeros((2, 3))), np.zeros((2, 3)))
    assert obs.batch_shape == (2,)


@pytest.fixture(scope="module")
def paper_run(design, system):
    """The paper's simulation: u = 2 V, x(0) = 0, x^(0) = (3, 3, 3), dt = 0.01 s, 20 s."""
    dt, n = 0.01, 2000
    X = simulate([0.0, 0.0, 0.0], np.full(n, 2.0), dt, TABLE_I)
    obs = SPRObserver(system, design.L, design.K, [3.0, 3.0, 3.0], dt, substeps=10, y0=X[0, :1])
    Xh = np.vstack([obs.x_hat] + [obs.update([2.0], X[k + 1, :1]) for k in range(n)])
    return np.arange(n + 1) * dt, X, Xh


def test_paper_run_accuracy(paper_run):
    t, X, Xh = paper_run
    assert 0.05 < np.mean(X[:, 2] == 0.0) < 0.5  # stick-slip: exact stick phases
    err = np.linalg.norm(X - Xh, axis=1)
    late = t >= 10.0
    assert np.median(err[late]) <= 1e-6  # measured 7.5e-7
    assert np.max(err[late]) <= 5e-5  # measured 1.0e-5 (plain midpoint rule: 1.8e-3)
    assert err[0] == pytest.approx(np.sqrt(27.0))


def test_paper_run_bound_holds(paper_run, design):
    t, X, Xh = paper_run
    err = np.linalg.norm(X - Xh, axis=1)
    bound = error_bound(t, X[0] - Xh[0], design.P, design.Q, rate="eigenvalue")
    assert np.all(err <= bound)
    # the tighter generalized-rate bound holds until the error reaches the numerical floor
    tight = error_bound(t, X[0] - Xh[0], design.P, design.Q, rate="generalized")
    first_violation = t[np.argmax(err > tight)] if np.any(err > tight) else np.inf
    assert first_violation > 2.0
    assert np.all(err[t < first_violation] <= tight[t < first_violation])


def test_observer_estimates_stick_exactly(paper_run, design):
    # once converged, the observer's friction argument (H - KC)x^ + K y is exactly zero
    # whenever the plant sticks, up to the phases' start/end samples
    t, X, Xh = paper_run
    late = t >= 10.0
    z_hat = Xh[:, 2] + design.K[0, 0] * (X[:, 0] - Xh[:, 0])
    stuck = X[:, 2] == 0.0
    assert np.mean(np.abs(z_hat[late & stuck]) < 1e-12) > 0.9


def test_midpoint_second_order_on_linear_part():
    # linear system with rho = 0 and smooth y: error vs the exact solution scales as h^2
    A = np.array([[0.0, 1.0], [-1.0, -0.2]])
    s = LureSystem(A, [0.0, 1.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0], LinearMap(0.0))
    L = np.array([[1.0], [0.5]])
    F = A - L @ s.C
    x0 = np.array([1.0, 0.0])
    dt, n = 0.05, 40
    t = np.arange(n + 1) * dt
    X = np.array([sla.expm(A * tk) @ x0 for tk in t])
    errs = []
    for sub in (2, 4):
        obs = SPRObserver(s, L, [[0.0]], x0, dt, substeps=sub, y0=X[0, :1])
        Xh = np.vstack([obs.x_hat] + [obs.update([0.0], X[k + 1, :1]) for k in range(n)])
        errs.append(np.max(np.abs(Xh - X)))
    assert F.shape == (2, 2)
    assert 3.0 < errs[0] / errs[1] < 5.0


@pytest.mark.parametrize("damped", [False, True])
def test_midpoint_ringing_at_stick_entry(damped):
    # x' = u - Sign(x) with u = 0.5 < 1: x slides down at rate 0.5 and sticks at 0.
    # The plain midpoint rule catches the stick at a midpoint, so its endpoints overshoot
    # and alternate +-delta for ever; the damped rule lands exactly on 0.
    s = LureSystem([[0.0]], [1.0], [1.0], [1.0], [1.0], DryFriction(level=1.0))
    obs = SPRObserver(
        s, [[0.0]], [[0.0]], [0.1234], 0.1, substeps=1, y0=[0.0],
        transition_damping=damped, stiff_output=damped,
    )  # fmt: skip
    xs = np.array([obs.update([0.5], [0.0])[0] for _ in range(40)])
    tail = xs[-10:]
    if damped:
        assert np.all(tail == 0.0)
    else:
        assert np.all(np.abs(tail) > 1e-3) and np.all(tail[1:] * tail[:-1] < 0)


def test_block_bounds_follow_the_threads_policy(monkeypatch):
    """Column blocks of a threaded batch: ``threads`` of them (at most N), or one per
    MIN_BLOCK observers, at most one per CPU; bounds cover [0, N) in order."""
    from observers import discrete, threads

    assert discrete.MIN_BLOCK is threads.MIN_BLOCK
    assert threads.block_bounds(3, 10) == [0, 3, 6, 10]
    assert threads.block_bounds(20, 5) == [0, 1, 2, 3, 4, 5]
    assert threads.block_bounds(1, 0) == [0, 0]
    monkeypatch.setattr(threads, "cpus", lambda: 4)
    monkeypatch.setattr(threads, "MIN_BLOCK", 8)
    assert threads.block_bounds(None, 7) == [0, 7]
    assert threads.block_bounds(None, 20) == [0, 10, 20]
    assert threads.block_bounds(None, 100) == [0, 25, 50, 75, 100]
