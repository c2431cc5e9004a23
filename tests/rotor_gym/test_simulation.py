"""The exact event-driven simulator against the independent reference (tests/reference.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from reference import reference_run

from rotor_gym import RotorParams
from rotor_gym.simulation import get_stepper, simulate, simulate_reference, transition

P = RotorParams()
PAPER_U = np.full(2000, 2.0)  # 20 s at dt = 0.01 s, u = 2 V, x(0) = 0


@pytest.fixture(scope="module")
def paper_reference() -> np.ndarray:
    return reference_run(np.zeros(3), PAPER_U, 0.01)


def test_paper_run_matches_reference_to_1e6(paper_reference: np.ndarray) -> None:
    X = simulate(np.zeros(3), PAPER_U, 0.01, P)
    err = np.abs(X - paper_reference).max()
    assert err <= 1e-6, err  # the goal; required: 1e-3
    # identical stick pattern at every control instant
    np.testing.assert_array_equal(X[:, 2] == 0.0, paper_reference[:, 2] == 0.0)


def test_packaged_accurate_mode_matches_reference(paper_reference: np.ndarray) -> None:
    X = simulate(np.zeros(3), PAPER_U[:600], 0.01, P, method="accurate")
    np.testing.assert_allclose(X, paper_reference[:601], atol=1e-9)


@pytest.mark.parametrize("dt", [0.002, 0.05, 0.1])
def test_accuracy_does_not_depend_on_dt(dt: float) -> None:
    n = round(8.0 / dt)
    u = np.full(n, 2.0)
    X = simulate(np.zeros(3), u, dt, P)
    R = reference_run(np.zeros(3), u, dt)
    assert np.abs(X - R).max() <= 2e-6


def test_paper_run_stick_slips_with_exact_zero(paper_reference: np.ndarray) -> None:
    X = simulate(np.zeros(3), PAPER_U, 0.01, P)
    x3 = X[1000:, 2]  # after the transient
    stuck = x3 == 0.0
    assert 0.05 < stuck.mean() < 0.5  # stick phases exist and alternate with slip
    assert np.all(x3[~stuck] > 0.0)  # slip in the positive direction only
    switches = np.count_nonzero(np.diff(stuck.astype(int)) != 0)
    assert switches >= 4  # several stick-slip cycles in 10 s
    # while stuck, x3 is exactly zero and the string torque is within the static level
    assert np.all(np.abs(P.k_theta * X[1:, 0][X[1:, 2] == 0.0]) <= P.Tsl)


def test_stick_is_exact_over_a_long_hold() -> None:
    st_ = get_stepper(P)
    x = (0.5, 0.0, 0.0)
    u = 0.02  # equilibrium twist km u / k_theta = 1.10 rad < Tsl / k_theta = 2.26 rad
    for _ in range(500):
        x = st_.step(*x[:3], u, 0.01)
        assert x[2] == 0.0 and x[3] == 0.0  # x3 and theta_l stay exactly still
    # the twist creeps (time constant ~30 s) towards the stuck equilibrium km u / k_theta
    assert 0.5 < x[0] < P.km * u / P.k_theta


def test_breakaway_happens_at_the_static_level() -> None:
    # stuck, upper disc driven: breakaway exactly when |k x1| reaches Tsl
    X = simulate(np.array([2.0, 1.0, 0.0]), np.full(100, 2.0), 0.01, P)
    first_slip = int(np.argmax(X[:, 2] != 0.0))
    assert first_slip > 1
    assert P.k_theta * X[first_slip - 1, 0] <= P.Tsl < P.k_theta * X[first_slip, 0]


def test_reversal_and_negative_direction() -> None:
    rng = np.random.default_rng(3)
    u = np.repeat(rng.uniform(-5, 5, 40), 25)  # 10 s of piecewise-constant voltage
    X = simulate(np.zeros(3), u, 0.01, P)
    R = reference_run(np.zeros(3), u, 0.01)
    assert (X[:, 2] < 0).any() and (X[:, 2] > 0).any()
    assert np.abs(X - R).max() <= 1e-5


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.floats(-3, 3),
    st.floats(-5, 5),
    st.floats(-6, 6),
    st.floats(-5, 5),
    st.booleans(),
)
def test_random_short_runs_match_reference(
    x1: float, x2: float, x3: float, u: float, start_stuck: bool
) -> None:
    x0 = np.array([x1, x2, 0.0 if start_stuck else x3])
    uu = np.full(50, u)
    X = simulate(x0, uu, 0.01, P)
    R = reference_run(x0, uu, 0.01)
    assert np.abs(X - R).max() <= 1e-6 * max(1.0, np.abs(R).max())
    stuck = X[1:, 2] == 0.0  # X[0] may be a breakaway state given by hypothesis
    assert np.all(np.abs(P.k_theta * X[1:][stuck, 0]) <= P.Tsl * (1 + 1e-12))


def test_transition_and_simulate_validate_input() -> None:
    assert transition([0, 0, 0], 2.0, 0.01).shape == (3,)
    with pytest.raises(ValueError, match="x0"):
        simulate(np.array([0.0, np.nan, 0.0]), [1.0], 0.01)
    with pytest.raises(ValueError, match="x0"):
        simulate(np.zeros(2), [1.0], 0.01)
    with pytest.raises(ValueError, match="dt"):
        simulate(np.zeros(3), [1.0], 0.0)
    with pytest.raises(ValueError, match="finite"):
        simulate(np.zeros(3), [np.inf], 0.01)
    with pytest.raises(ValueError, match="method"):
        simulate(np.zeros(3), [1.0], 0.01, method="euler")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="max_step"):
        get_stepper(P, -1.0)
    assert simulate_reference(np.zeros(3), [2.0], 0.01).shape == (2, 3)


def test_perturbed_params_match_reference() -> None:
    q = P.replace(Jl=0.05, Tsl=0.2, bup=0.0)  # no upper damping: complex stick modes
    u = np.full(600, 2.5)
    X = simulate(np.zeros(3), u, 0.01, q)
    from reference import TABLE_I

    pq = dict(TABLE_I, Jl=0.05, Tsl=0.2, bup=0.0)
    R = reference_run(np.zeros(3), u, 0.01, pq)
    assert np.abs(X - R).max() <= 1e-5


# ------------------------------------------------------------------- exact everywhere
_X1, _V = 50.0, 30.0  # |x1| <= 50 rad, |x2|, |x3| <= 30 rad/s


@st.composite
def _start_and_inputs(draw: st.DrawFn, max_segments: int, max_len: int) -> tuple:
    """A start in the guaranteed box (sometimes stuck) and piecewise-constant inputs."""
    x1 = draw(st.floats(-_X1, _X1))
    x2 = draw(st.floats(-_V, _V))
    x3 = draw(st.one_of(st.just(0.0), st.floats(-_V, _V)))
    segs = draw(
        st.lists(
            st.tuples(st.floats(-5.0, 5.0), st.integers(1, max_len)),
            min_size=1,
            max_size=max_segments,
        )
    )
    u = np.concatenate([np.full(n, v) for v, n in segs])
    return np.array([x1, x2, x3]), u


def _max_error(x0: np.ndarray, u: np.ndarray) -> float:
    return float(np.abs(simulate(x0, u, 0.01, P) - reference_run(x0, u, 0.01)).max())


def test_steep_stribeck_crossing_is_exact() -> None:
    """x0 = (40, 0, -30) crosses the Stribeck region fast: a plain 10 ms RK4 step has a
    local error of ~8e-5 there (total 1.5e-4); the steepness rule splits those steps."""
    assert _max_error(np.array([40.0, 0.0, -30.0]), np.zeros(300)) <= 1e-6


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_start_and_inputs(max_segments=3, max_len=40))
def test_any_start_and_input_matches_reference_fast(case: tuple) -> None:
    x0, u = case
    assert _max_error(x0, u) <= 1e-6


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_start_and_inputs(max_segments=8, max_len=150))
def test_any_start_and_input_matches_reference_heavy(case: tuple) -> None:
    x0, u = case
    assert _max_error(x0, u) <= 1e-6


def test_stiff_parameters_step_rule_finite_and_accurate() -> None:
    """A fixed 10 ms RK4 step is unstable for bup/Ju > ~278 (Ju = 0.007 gives non-finite
    states); the step rule h <= 0.1/stiffness keeps it finite and accurate."""
    from reference import TABLE_I

    from rotor_gym.simulation import STIFFNESS_STEP, RotorStepper

    q = P.replace(Ju=0.007)
    assert RotorStepper(q).h_max == pytest.approx(STIFFNESS_STEP / q.stiffness)
    assert RotorStepper(P).h_max == 0.01  # Table I: the rule is inactive at 10 ms
    rng = np.random.default_rng(3)
    u = np.repeat(rng.uniform(-5.0, 5.0, 20), 10)
    X = simulate(np.array([1.0, 0.0, 0.0]), u, 0.01, q)
    R = reference_run(np.array([1.0, 0.0, 0.0]), u, 0.01, dict(TABLE_I, Ju=0.007))
    assert np.all(np.isfinite(X)) and np.abs(X - R).max() <= 1e-5


@settings(max_examples=300, deadline=None)
@given(
    p0=st.floats(0.01, 1.0),
    p1=st.floats(0.01, 1.0),
    m0=st.floats(-4.0, 4.0),
    m1=st.floats(-4.0, 4.0),
    flip=st.booleans(),
)
def test_hermite_root_is_a_root_of_the_cubic(
    p0: float, p1: float, m0: float, m1: float, flip: bool
) -> None:
    """The start of the stop-time Newton iteration: a root in [0, 1] of the cubic Hermite
    interpolant (values of opposite sign at the ends), to round-off of the cubic."""
    from rotor_gym.stepper import hermite_root

    if flip:
        p0, p1, m0, m1 = -p0, -p1, -m0, -m1
    p1 = -p1 if p0 * p1 > 0.0 else p1
    t = hermite_root(p0, m0, p1, m1)
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
    value = h00 * p0 + h10 * m0 + (1 - h00) * p1 + (t**3 - t**2) * m1
    assert 0.0 <= t <= 1.0
    assert abs(value) <= 1e-9 * (abs(p0) + abs(p1) + abs(m0) + abs(m1))


def test_soft_strings_beyond_the_twist_bound_are_refused() -> None:
    with pytest.raises(ValueError, match=r"k_theta too small.*= 1\.998e\+10 rad"):
        RotorParams(k_theta=1e-9)
    with pytest.raises(ValueError, match=r"exceeds the bound 1e\+06 rad"):
        RotorParams(km=1e5, k_theta=0.1)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    twist=st.floats(1e3, 1e6),  # km u_max / k_theta: from Table I's 275 rad to the bound
    km=st.floats(0.1, 40.0),
    ju=st.floats(0.05, 5.0),
    bup=st.floats(0.0, 10.0),
    u=st.floats(-5.0, 5.0),
)
@example(twist=1000.0, km=26.0, ju=0.5, bup=0.0, u=5.0)  # fast slip: e^(w1 x3) beyond floats
def test_soft_strings_within_the_bound_match_the_reference(
    twist: float, km: float, ju: float, bup: float, u: float
) -> None:
    """Across the accepted range of the static twist (and of the upper disc's inertia and
    damping, which set the stick eigenvalues), 1 s of stick and slip at a constant voltage
    matches the DOP853 reference to 1e-6."""
    from reference import TABLE_I

    p = P.replace(km=km, k_theta=km * P.u_max / twist, Ju=ju, bup=bup)
    us = np.full(100, u)
    X = simulate(np.zeros(3), us, 0.01, p)
    ref = dict(TABLE_I, km=km, k_theta=p.k_theta, Ju=ju, bup=bup)
    R = reference_run(np.zeros(3), us, 0.01, ref)
    assert np.abs(X - R).max() <= 1e-6
