"""Tests of the rotor estimators compared in the ablation (observers.rotor).

The Estimator protocol, SPREstimator and the comparison estimators.

The paper case throughout: u = 2 V, x(0) = 0, x_hat(0) = (3, 3, 3), dt = 0.01 s, 20 s,
noise-free, simulated by ``RotorFriction-v0`` with ``observe_encoders=True``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.signal import cont2discrete

import rotor_gym  # noqa: F401
from observers.rotor import (
    MEASUREMENTS,
    Estimator,
    LuenbergerObserver,
    NumDiffEstimator,
    OracleEstimator,
    SmoothedFrictionEKF,
    SPREstimator,
)
from observers.rotor.kalman import smoothed_friction, smoothed_friction_slope
from observers.rotor.luenberger import frictionless_model, zoh
from rotor_gym import DEFAULT_PARAMS, RotorParams, friction_torque

DT = 0.01
X0_HAT = np.array([3.0, 3.0, 3.0])


def _simulate(params: RotorParams = DEFAULT_PARAMS, n: int = 2000, a: float = 0.4):
    env = gym.make("RotorFriction-v0", params=params, observe_encoders=True, horizon=n * DT)
    obs, info = env.reset(options={"state": [0.0, 0.0, 0.0]})
    O, X, U = [obs], [info["state"]], []
    for _ in range(n):
        obs, _, _, _, info = env.step(np.array([a], dtype=np.float32))
        O.append(obs)
        X.append(info["state"])
        U.append(info["u"])
    env.close()
    return np.arange(n + 1) * DT, np.array(O), np.array(X), np.array(U)


@pytest.fixture(scope="module")
def paper():
    return _simulate()


def _measurements(kind, O, X):
    return {"y": O[:, :1], "encoders": O, "state": X}[kind]


def _run(est, O, X, U, x0_hat=X0_HAT):
    M = _measurements(est.measurement, O, X)
    out = [est.reset(x0_hat, M[0])]
    for k in range(len(U)):
        out.append(est.update(U[k], M[k + 1]))
    return np.array(out)


def _errors(t, X, Xh):
    late = t >= 10.0
    E = X - Xh
    return E, np.linalg.norm(E, axis=1), late


def test_all_estimators_follow_the_protocol():
    ests = [
        SPREstimator(),
        LuenbergerObserver(),
        NumDiffEstimator(),
        SmoothedFrictionEKF(),
        OracleEstimator(),
    ]
    for est in ests:
        assert isinstance(est, Estimator)
        assert est.measurement in MEASUREMENTS
        assert est.dt == DT
    assert [e.measurement for e in ests] == ["y", "y", "encoders", "y", "state"]


def test_spr_converges_to_numerical_accuracy(paper):
    # Theorem III.4: e -> 0 globally exponentially; what remains is the scheme's error
    t, O, X, U = paper
    assert 0.05 < np.mean(X[:, 2] == 0.0) < 0.5  # the plant really stick-slips
    _, err, late = _errors(t, X, _run(SPREstimator(), O, X, U))
    assert err[0] == pytest.approx(np.sqrt(27.0))
    assert np.median(err[late]) <= 1e-5
    assert np.max(err[late]) <= 1e-4


def test_luenberger_ignoring_friction_has_bounded_nonzero_residual(paper):
    # The frictionless model lacks the torque Tfl(x3(t)), which never vanishes for long
    # (|Tfl| ~ Tsl in stick and slip), so it drives the error dynamics forever:
    # e_{k+1} = (I - LC) Ad e_k - (I - LC) d_k. The error stays below max|Tfl| times the
    # observer's friction gain (Schur error matrix) but does not go to zero.
    t, O, X, U = paper
    obs = LuenbergerObserver()
    _, err, late = _errors(t, X, _run(obs, O, X, U))
    residual = float(np.median(err[late]))
    t_max = max(DEFAULT_PARAMS.Tsl, float(np.max(np.abs(friction_torque(X[:, 2])))))
    bound = obs.residual_bound(t_max)
    assert residual > 0.1  # clearly not converging (SPR: < 1e-5)
    assert np.max(err[late]) <= bound
    assert np.max(err[late]) > 0.2 * bound  # the bound is not vacuous either


def test_luenberger_converges_without_friction():
    # the same observer on a frictionless plant: the residual is entirely the friction's
    frictionless = DEFAULT_PARAMS.replace(Tsl=0.0, T1=0.0, T2=0.0, bl=0.0)
    t, O, X, U = _simulate(frictionless, n=1500)
    _, err, late = _errors(t, X, _run(LuenbergerObserver(), O, X, U))
    assert np.max(err[late]) < 1e-7  # the plant simulator's own RK4 error level


def test_luenberger_design_is_computed():
    # pole placement: the error matrix has exactly the requested poles exp(p dt)
    poles = [-3.0, complex(-4.0, 2.0), complex(-4.0, -2.0)]
    obs = LuenbergerObserver(poles=poles)
    got = np.sort_complex(np.linalg.eigvals(obs.error_matrix))
    np.testing.assert_allclose(got, np.sort_complex(np.exp(np.array(poles) * DT)), atol=1e-10)
    # default: the spectrum of the SPR design's linear error dynamics
    from observers import rotor_design, rotor_lure_system

    s, d = rotor_lure_system(), rotor_design()
    spr = np.sort_complex(np.exp(np.linalg.eigvals(s.A - d.L @ s.C) * DT))
    default = LuenbergerObserver()
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(default.error_matrix)), spr, atol=1e-10
    )
    # Kalman: L is the steady-state gain of the DARE solution
    k = LuenbergerObserver(design="kalman", meas_std=1e-3)
    assert k.spectral_radius < 1.0
    assert np.all(np.abs(k.L) > 0.0)


def test_zoh_is_exact():
    A0, B, C = frictionless_model()
    Ad, Bd = zoh(A0, B, DT)
    ref = cont2discrete((A0, B, C, np.zeros((1, 1))), DT, method="zoh")
    np.testing.assert_allclose(Ad, ref[0], atol=1e-14)
    np.testing.assert_allclose(Bd, ref[1], atol=1e-14)
    np.testing.assert_allclose(Ad, sla.expm(A0 * DT), atol=1e-14)


def test_numdiff_ramp_error_is_exactly_the_lag():
    # theta = a t^2 / 2 (speed ramp a t): after the transient the estimate is a (t - lag)
    est = NumDiffEstimator(cutoff_hz=10.0, order=2)
    a_u, a_l = 2.0, 0.5
    n = 400
    t = np.arange(n + 1) * DT
    enc = np.stack([0.5 * (a_u - a_l) * t**2, 0.5 * a_u * t**2, 0.5 * a_l * t**2], axis=1)
    Xh = _run(est, enc, None, np.zeros(n), x0_hat=np.zeros(3))
    tail = t >= 2.0
    np.testing.assert_allclose(Xh[tail, 1], a_u * (t[tail] - est.lag), atol=1e-9)
    np.testing.assert_allclose(Xh[tail, 2], a_l * (t[tail] - est.lag), atol=1e-9)
    np.testing.assert_array_equal(Xh[:, 0], enc[:, 0])


def test_numdiff_paper_error_is_filter_lag(paper):
    t, O, X, U = paper
    for fc in (5.0, 20.0):
        est = NumDiffEstimator(cutoff_hz=fc)
        E, _, late = _errors(t, X, _run(est, O, X, U))
        assert np.max(np.abs(E[:, 0])) < 1e-12  # y is measured
        for i in (1, 2):
            acc = np.gradient(X[:, i], t)
            predicted = est.lag * np.sqrt(np.mean(acc[late] ** 2))
            measured = np.sqrt(np.mean(E[late, i] ** 2))
            assert 0.9 < measured / predicted < 1.1
    # a faster filter lags less
    assert NumDiffEstimator(cutoff_hz=20.0).lag < NumDiffEstimator(cutoff_hz=5.0).lag


def test_numdiff_initial_speeds_and_validation():
    est = NumDiffEstimator()
    x = est.reset([1.0, 2.0, 3.0], [0.5, 0.7, 0.2])
    np.testing.assert_array_equal(x, [0.5, 2.0, 3.0])  # x1 = y, filter starts at x0_hat
    with pytest.raises(ValueError, match="Nyquist"):
        NumDiffEstimator(cutoff_hz=60.0)
    with pytest.raises(ValueError, match="order"):
        NumDiffEstimator(order=0)
    with pytest.raises(ValueError, match="shape"):
        est.update(0.0, [0.1, 0.2])


def test_ekf_converges_to_smoothing_residual(paper):
    # the EKF's model replaces sign(x3) by tanh(x3/eps): it has no exact stick, so it
    # converges to a residual that the smoothing induces and that shrinks with eps
    t, O, X, U = paper
    peaks, rms3 = [], []
    for eps in (0.05, 0.01):
        E, err, late = _errors(t, X, _run(SmoothedFrictionEKF(epsilon=eps), O, X, U))
        assert np.median(err[late]) < 1e-3
        assert np.max(err[:100]) > 1.0  # it starts from the wrong estimate
        peaks.append(np.max(err[late]))
        rms3.append(np.sqrt(np.mean(E[late, 2] ** 2)))
    assert 1e-4 < peaks[1] < peaks[0] < 0.1  # nonzero, shrinking with eps
    assert rms3[1] < rms3[0]


def test_smoothed_friction_slope_matches_finite_difference():
    v = np.linspace(-3.0, 3.0, 601)
    h = 1e-6
    fd = (smoothed_friction(v + h) - smoothed_friction(v - h)) / (2 * h)
    np.testing.assert_allclose(smoothed_friction_slope(v), fd, rtol=1e-5, atol=1e-6)
    # far from zero it is the law (13) itself
    np.testing.assert_allclose(smoothed_friction(2.0, epsilon=1e-3), friction_torque(2.0))


def test_ekf_validation():
    with pytest.raises(ValueError, match="substeps"):
        SmoothedFrictionEKF(epsilon=1e-3, substeps=1)
    with pytest.raises(ValueError, match="epsilon"):
        SmoothedFrictionEKF(epsilon=0.0)
    with pytest.raises(ValueError, match="process_std"):
        SmoothedFrictionEKF(process_std=[1.0, -1.0, 1.0])


def test_oracle_is_exact(paper):
    _t, O, X, U = paper
    np.testing.assert_array_equal(_run(OracleEstimator(), O, X, U), X)


@pytest.mark.parametrize(
    "make",
    [
        lambda: SPREstimator(substeps=4),
        LuenbergerObserver,
        NumDiffEstimator,
        SmoothedFrictionEKF,
        OracleEstimator,
    ],
)
def test_batch_equals_independent_estimators(paper, make):
    _t, O, X, U = paper
    n = 150
    x0s = np.array([[3.0, 3.0, 3.0], [-1.0, 0.5, 2.0]])
    singles = []
    for x0 in x0s:
        est = make()
        M = _measurements(est.measurement, O, X)
        xs = [est.reset(x0, M[0])] + [est.update(U[k], M[k + 1]) for k in range(n)]
        singles.append(np.array(xs))
    est = make()
    M = _measurements(est.measurement, O, X)
    batch = [est.reset(x0s, np.stack([M[0]] * 2))]
    for k in range(n):
        batch.append(est.update(np.full((2, 1), U[k]), np.stack([M[k + 1]] * 2)))
    B = np.array(batch)  # (n+1, 2, 3)
    for i in range(2):
        np.testing.assert_allclose(B[:, i], singles[i], rtol=0, atol=1e-11)


@pytest.mark.parametrize(
    "make", [SPREstimator, LuenbergerObserver, NumDiffEstimator, SmoothedFrictionEKF]
)
def test_bad_inputs_raise(make):
    est = make()
    width = MEASUREMENTS[est.measurement]
    with pytest.raises(ValueError):
        est.reset([1.0, 2.0], np.zeros(width))
    with pytest.raises(ValueError):
        est.reset([1.0, 2.0, np.nan], np.zeros(width))
    est.reset(np.zeros((2, 3)), np.zeros((2, width)))
    with pytest.raises(ValueError):
        est.update(np.zeros(3), np.zeros((2, width)))  # wrong batch
    with pytest.raises(ValueError):
        est.update(np.zeros(2), np.full((2, width), np.inf))


def test_bad_options_raise():
    with pytest.raises(ValueError, match="unknown SPRObserver option"):
        SPREstimator(bogus=1)
    with pytest.raises(ValueError, match="negative real parts"):
        LuenbergerObserver(poles=[-1.0, -2.0, 0.5])
    with pytest.raises(ValueError, match="conjugate"):
        LuenbergerObserver(poles=[-1.0, complex(-2.0, 1.0), complex(-2.0, 2.0)])
    with pytest.raises(ValueError, match="design"):
        LuenbergerObserver(design="magic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dt"):
        OracleEstimator(dt=0.0)
    with pytest.raises(ValueError, match="params"):
        LuenbergerObserver(params="Table I")  # type: ignore[arg-type]


def test_ekf_batch_restart_equals_single_filters() -> None:
    """A batch of EKFs whose rows restart at different times (one filter per episode of a
    vector env) gives each row what a single filter started then gives; bad restarts
    change nothing."""
    rng = np.random.default_rng(3)
    n, steps = 5, 120
    U = rng.uniform(-5.0, 5.0, (steps, n))
    Y = np.cumsum(rng.normal(scale=0.02, size=(steps + 1, n)), axis=0)
    x0 = np.array([3.0, 3.0, 3.0])
    batch = SmoothedFrictionEKF()
    batch.reset(np.tile(x0, (n, 1)), Y[0][:, None])
    singles = [SmoothedFrictionEKF() for _ in range(n)]
    for i, f in enumerate(singles):
        f.reset(x0, [Y[0, i]])
    for k in range(steps):
        xb = batch.update(U[k][:, None], Y[k + 1][:, None])
        for i, f in enumerate(singles):
            np.testing.assert_allclose(
                f.update([U[k, i]], [Y[k + 1, i]]), xb[i], rtol=0, atol=1e-12
            )
        if k % 30 == 7:  # restart some rows at the new sample
            idx = rng.choice(n, size=2, replace=False)
            starts = rng.normal(size=(2, 3))
            batch.restart(idx, starts, Y[k + 1, idx])
            for j, i in enumerate(idx):
                singles[i].reset(starts[j], [Y[k + 1, i]])
            xb = batch.x_hat
            for i, f in enumerate(singles):
                np.testing.assert_allclose(f.x_hat, xb[i], rtol=0, atol=1e-12)
                np.testing.assert_allclose(f.covariance, batch.covariance[i], rtol=0, atol=1e-12)
    before, P = batch.x_hat, batch.covariance
    for args, match in (
        (([5], np.zeros((1, 3)), [0.0]), "index"),
        ((["a"], np.zeros((1, 3)), [0.0]), "index"),
        (([0, 1], np.zeros((1, 3)), [0.0, 0.0]), "x0_hat"),
        (([0], np.zeros((1, 3)), [np.nan]), "first_measurement"),
    ):
        with pytest.raises(ValueError, match=match):
            batch.restart(*args)
    np.testing.assert_array_equal(batch.x_hat, before)
    np.testing.assert_array_equal(batch.covariance, P)
    with pytest.raises(ValueError, match="batch"):
        SmoothedFrictionEKF().restart([0], np.zeros((1, 3)), [0.0])
