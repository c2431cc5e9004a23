"""Tests of observers: monotone maps, Lur'e systems, SPR check, LMI design, error bounds."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from observers import (
    PAPER_K,
    PAPER_L,
    PAPER_P,
    DryFriction,
    InfeasibleDesignError,
    LinearMap,
    LureSystem,
    RotorFriction,
    SolverAccuracyError,
    certify_spr_gains,
    default_rate_cap,
    design_spr_observer,
    error_bound,
    paper_consistency,
    printed_bound_8,
    rotor_design,
    rotor_lure_system,
    verify_spr,
)
from rotor_gym import RotorParams, loop_transform, lure_matrices

TABLE_I = RotorParams()
JL = 0.0326

finite = st.floats(-50.0, 50.0, allow_nan=False)
steps = st.floats(1e-4, 10.0)


@pytest.fixture(scope="module")
def design():
    return rotor_design(TABLE_I)


@pytest.fixture(scope="module")
def paper():
    return paper_consistency(TABLE_I)


# ----------------------------------------------------------------- monotone maps
@given(a=finite, b=steps, level=st.floats(0.0, 5.0), visc=st.floats(0.0, 5.0))
def test_dry_friction_resolvent_solves_inclusion(a, b, level, visc):
    rho = DryFriction(level, visc)
    z = float(rho.resolvent(a, b))
    lo, hi = rho.interval(z)
    w = (a - z) / b
    assert lo - 1e-9 * (1 + abs(w)) <= w <= hi + 1e-9 * (1 + abs(w))
    if abs(a) <= b * level:
        assert z == 0.0


@given(a=finite, b=st.floats(1e-4, 1.0))
def test_rotor_friction_resolvent_exact(a, b):
    rho = RotorFriction(TABLE_I)
    z = float(rho.resolvent(a, b))
    if abs(a) <= b * TABLE_I.Tsl:
        assert z == 0.0  # stick decided exactly, not approximately
    else:
        assert np.sign(z) == np.sign(a)
        assert abs(a - z - b * float(rho(z))) <= 1e-12 * (1 + abs(a))


def test_rotor_friction_stick_boundary_and_values():
    rho = RotorFriction(TABLE_I)
    b = 0.01
    edge = b * TABLE_I.Tsl
    assert rho.resolvent(edge, b) == 0.0
    assert rho.resolvent(-edge, b) == 0.0
    assert rho.resolvent(np.nextafter(edge, 1.0) * 1.001, b) > 0.0
    lo, hi = rho.interval(np.array([0.0, 1.0]))
    assert lo[0] == -TABLE_I.Tsl and hi[0] == TABLE_I.Tsl
    assert lo[1] == hi[1] == pytest.approx(float(rho(1.0)))
    assert rho.m == pytest.approx(-0.0208614, abs=1e-7)


def test_rotor_friction_is_monotone_with_computed_m_only():
    rho = RotorFriction(TABLE_I)
    w = np.linspace(1e-6, 30.0, 200001)
    assert np.all(np.diff(rho(w)) >= -1e-15)
    with pytest.raises(ValueError, match="monotone"):
        RotorFriction(TABLE_I, m=-0.02)  # the paper's value is not monotone


def test_monotone_map_bad_inputs():
    with pytest.raises(ValueError):
        DryFriction(-1.0)
    with pytest.raises(ValueError):
        LinearMap(float("nan"))
    with pytest.raises(ValueError, match="b must be"):
        DryFriction().resolvent(1.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        RotorFriction().resolvent(np.nan, 0.1)


# ----------------------------------------------------------------- Lur'e system
def test_rotor_lure_system_matches_model():
    s = rotor_lure_system(TABLE_I)
    mats = lure_matrices(TABLE_I, loop_transform(TABLE_I))
    for name in "ABCGH":
        np.testing.assert_array_equal(getattr(s, name), getattr(mats, name))
    assert (s.n, s.n_inputs, s.n_outputs, s.n_nonlinear) == (3, 1, 1, 1)
    assert s.A[2, 2] == pytest.approx(-loop_transform(TABLE_I) / JL)


def test_lure_system_validation():
    A = -np.eye(2)
    ok = {"A": A, "B": [1.0, 0.0], "C": [1.0, 0.0], "G": [0.0, 1.0], "H": [0.0, 1.0]}
    s = LureSystem(**ok, rho=DryFriction())
    assert s.B.shape == (2, 1) and s.C.shape == (1, 2) and s.G.shape == (2, 1)
    with pytest.raises(ValueError, match="square"):
        LureSystem(**{**ok, "A": np.ones((2, 3))}, rho=DryFriction())
    with pytest.raises(ValueError, match="C must have shape"):
        LureSystem(**{**ok, "C": [1.0, 0.0, 0.0]}, rho=DryFriction())
    with pytest.raises(ValueError, match="full column rank"):
        LureSystem(**{**ok, "G": [0.0, 0.0]}, rho=DryFriction())
    with pytest.raises(ValueError, match="MonotoneMap"):
        LureSystem(**ok, rho=np.sign)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        LureSystem(**{**ok, "H": [0.0, np.inf]}, rho=DryFriction())


# ----------------------------------------------------------------- paper consistency
def test_paper_equality_residual_is_rounding_of_P33(paper):
    np.testing.assert_allclose(paper.GtP, [0.066 / JL, 0.0, 0.032 / JL])
    np.testing.assert_allclose(paper.H_minus_KC, [2.025, 0.0, 1.0])
    assert paper.GtP[0] == pytest.approx(2.025, abs=1e-3)  # P31 = -K Jl holds
    expected = np.hypot(0.066 / JL - 2.025, 0.032 / JL - 1.0)  # (P31, P33) components
    assert paper.rounded.equality_residual == pytest.approx(expected, rel=1e-12)
    assert paper.rounded.equality_residual == pytest.approx(0.01841, abs=1e-5)
    assert 1.0 - 0.032 / JL == pytest.approx(0.01840, abs=1e-5)  # almost all from P33
    # with P33 replaced by the value (6b) forces, the residual drops to the 3rd digit
    P = PAPER_P.copy()
    P[2, 2] = paper.P33_implied
    mats = lure_matrices(TABLE_I, -0.02)
    r = verify_spr(mats.A, PAPER_L, mats.C, mats.G, mats.H, PAPER_K, P)
    assert r.equality_residual < 6e-4
    # eigenvalues of P and of the recomputed Q are positive: only the equality fails
    assert not paper.rounded.is_spr
    assert paper.rounded.margin_P > 0.026 and paper.rounded.margin_Q > 0.09
    # printed Q vs Q recomputed from the printed P, L (3-digit rounding amplified by L)
    assert 0.02 < paper.rounded.lyapunov_residual < 0.04


def test_paper_used_m_minus_0_02(paper):
    # P from the Lyapunov equation with the printed Q satisfies G^T P = H - KC to the
    # printed digits only with m = -0.02 (the Table I slope gives a 40x larger residual)
    assert paper.lyapunov_equality_residual < 1e-3
    assert paper.lyapunov_equality_residual_computed_m > 0.03
    np.testing.assert_allclose(paper.P_lyapunov, PAPER_P, atol=1.1e-3)


def test_paper_gains_with_resolved_P_are_spr(paper):
    for res in (paper.resolved, paper.resolved_paper_m):
        assert res is not None
        assert res.report.is_spr and res.report.relative_residual < 1e-12
        np.testing.assert_array_equal(res.L, PAPER_L)
        assert res.decay_rate > 1.2  # far better than the printed certificate
    assert paper.paper_rate_rounded == pytest.approx(0.5 * 0.6474, rel=1e-3)
    # lambda_min(Q_printed) = 0.0905 (its 2x2 block), lambda_max(P_printed) = 0.8108
    assert paper.paper_eigenvalue_rate_rounded == pytest.approx(0.0905 / 0.8108, rel=1e-3)


# ----------------------------------------------------------------- LMI design
def test_design_is_verified_spr(design):
    s = rotor_lure_system(TABLE_I)
    r = verify_spr(s.A, design.L, s.C, s.G, s.H, design.K, design.P, tol=1e-12)
    assert r.is_spr
    assert r.equality_residual < 1e-14
    np.testing.assert_allclose(r.Q, design.Q, atol=1e-14)
    # (6b) fixes the last row of P: P33 = Jl, P32 = 0, P31 = -K Jl
    assert design.P[2, 2] == pytest.approx(JL, rel=1e-14)
    assert abs(design.P[2, 1]) < 1e-15
    assert design.P[2, 0] == pytest.approx(-design.K[0, 0] * JL, rel=1e-13)
    (L, K), P, E = design  # python-control style: gains, certificate, eigenvalues
    assert L is design.L and K is design.K and P is design.P
    assert L.shape == (3, 1) and K.shape == (1, 1) and P.shape == (3, 3)
    assert not L.flags.writeable and not E.flags.writeable
    np.testing.assert_allclose(
        np.sort_complex(E), np.sort_complex(np.linalg.eigvals(s.A - L @ s.C))
    )


def test_design_rate_beats_paper(design, paper):
    assert design.max_rate is not None
    assert design.decay_rate >= design.target_rate
    assert design.target_rate == pytest.approx(0.9 * design.max_rate, rel=2e-3)
    gen = sla.eigh(design.Q, design.P, eigvals_only=True)[0]
    assert design.decay_rate == pytest.approx(0.5 * gen)
    assert design.decay_rate > 10 * paper.paper_rate_rounded
    assert paper.resolved is not None and design.decay_rate > 3 * paper.resolved.decay_rate
    assert design.condition_number < 1.2 * 99  # condition-minimised certificate
    with pytest.raises(InfeasibleDesignError, match="not achievable"):
        design_spr_observer(rotor_lure_system(TABLE_I), decay_rate=1.1 * design.max_rate)


def test_certify_designed_gains(design):
    c = certify_spr_gains(rotor_lure_system(TABLE_I), design.L, design.K)
    assert c.report.is_spr and c.decay_rate >= design.decay_rate * (1 - 1e-6)


@pytest.mark.parametrize(
    "params",
    [RotorParams(Jl=0.05), RotorParams(Tsl=0.3, T2=-0.3), RotorParams(k_theta=0.1, bup=1.0)],
)
def test_design_perturbed_params(params):
    d = design_spr_observer(rotor_lure_system(params), decay_rate=1.0)
    assert d.report.is_spr and d.decay_rate >= 1.0
    assert d.P[2, 2] == pytest.approx(params.Jl, rel=1e-14)


def test_infeasible_speed_output():
    # y = x2: Re 1/T(jw) -> m < 0 as w -> infinity for EVERY L, K, so no SPR gains exist
    s = rotor_lure_system(TABLE_I, C=[[0.0, 1.0, 0.0]])
    rng = np.random.default_rng(0)
    for _ in range(5):
        L = rng.normal(scale=20.0, size=(3, 1))
        K = rng.normal(scale=5.0, size=(1, 1))
        F = s.A - L @ s.C
        T = ((s.H - K @ s.C) @ np.linalg.solve(1e5j * np.eye(3) - F, s.G))[0, 0]
        assert (1 / T).real == pytest.approx(loop_transform(TABLE_I), rel=1e-3)
    with pytest.raises(InfeasibleDesignError, match="no SPR observer gains"):
        design_spr_observer(s)


def test_infeasible_undetectable():
    s = LureSystem(
        np.diag([1.0, -1.0]), [0.0, 1.0], [0.0, 1.0], [0.0, 1.0], [0.0, 1.0], DryFriction()
    )
    with pytest.raises(InfeasibleDesignError):
        design_spr_observer(s)


def test_inaccurate_solver_raises():
    s = rotor_lure_system(TABLE_I)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SolverAccuracyError, match="verification failed"):
            design_spr_observer(s, solver="SCS", solver_options={"max_iters": 5})
        # SCS claims "optimal" for a point that is not a certificate at this rate
        with pytest.raises(SolverAccuracyError, match="'optimal \\(verification failed\\)'"):
            design_spr_observer(
                s,
                decay_rate=4.0,
                solver="SCS",
                solver_options={"eps_abs": 1e-1, "eps_rel": 1e-1},
                minimize_condition=False,
            )


def test_design_bad_inputs():
    s = rotor_lure_system(TABLE_I)
    with pytest.raises(ValueError, match="decay_rate"):
        design_spr_observer(s, decay_rate=-1.0)
    with pytest.raises(ValueError, match="backoff"):
        design_spr_observer(s, backoff=1.0)
    with pytest.raises(ValueError, match="not installed"):
        design_spr_observer(s, solver="NOPE")
    with pytest.raises(ValueError, match="LureSystem"):
        design_spr_observer("rotor")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="L must have shape"):
        certify_spr_gains(s, np.ones((2, 1)), [[1.0]])
    with pytest.raises(ValueError, match="symmetric"):
        verify_spr(s.A, PAPER_L, s.C, s.G, s.H, PAPER_K, np.triu(np.ones((3, 3))))
    with pytest.raises(ValueError, match="tol"):
        verify_spr(s.A, PAPER_L, s.C, s.G, s.H, PAPER_K, PAPER_P, tol=-1.0)


# ----------------------------------------------------------------- error bound
@settings(max_examples=50, deadline=None)
@given(
    e0=st.lists(st.floats(-10, 10), min_size=3, max_size=3).filter(
        lambda v: np.linalg.norm(v) > 1e-3
    )
)
def test_error_bound_holds_on_linear_error_dynamics(design, e0):
    # rho = 0 (monotone): e' = (A - LC) e exactly, V' = -e^T Q e, the worst case of (7)
    s = rotor_lure_system(TABLE_I)
    F = s.A - design.L @ s.C
    t = np.linspace(0.0, 5.0, 51)
    e = np.array([sla.expm(F * tk) @ np.asarray(e0) for tk in t])
    norm = np.linalg.norm(e, axis=1)
    for rate in ("eigenvalue", "generalized"):
        bound = error_bound(t, e0, design.P, design.Q, rate=rate)
        assert np.all(norm <= bound * (1 + 1e-9))
    assert error_bound(0.0, e0, design.P, design.Q) >= np.linalg.norm(e0)


def test_error_bound_formula():
    P = np.diag([1.0, 4.0])
    Q = np.diag([1.0, 8.0])
    e0 = np.array([1.0, 1.0])
    V0 = 5.0  # e0^T P e0; lambda_min(P) = 1
    t = np.array([0.0, 2.0])
    # eigenvalue rate lambda_min(Q)/lambda_max(P) = 1/4
    np.testing.assert_allclose(
        error_bound(t, e0, P, Q, rate="eigenvalue", squared=True), V0 * np.exp(-t / 4)
    )
    # generalized rate lambda_min(Q, P) = min(1/1, 8/4) = 1 (the default)
    np.testing.assert_allclose(
        error_bound(t, e0, P, Q, rate="generalized"), np.sqrt(V0 * np.exp(-t))
    )
    np.testing.assert_array_equal(
        error_bound(t, e0, P, Q), error_bound(t, e0, P, Q, rate="generalized")
    )
    with pytest.raises(ValueError, match="t must"):
        error_bound(-1.0, e0, P, Q)
    with pytest.raises(ValueError, match="e0"):
        error_bound(1.0, [1.0], P, Q)
    with pytest.raises(ValueError, match="positive definite"):
        error_bound(1.0, e0, -P, Q)
    with pytest.raises(ValueError, match="rate"):
        error_bound(1.0, e0, P, Q, rate="paper")  # type: ignore[arg-type]


def test_printed_bound_8_is_not_implied():
    # SPR triple (F, G, M) with rho any single-valued monotone map: e = (e1, 0) keeps
    # M e = 0, so w = w^ and e1(t) = exp(-0.1 t): (8) as printed is violated.
    F = -np.diag([0.1, 1.0])
    P = np.diag([1.0, 0.01])
    G = np.array([[0.0], [1.0]])
    M = G.T @ P
    r = verify_spr(F, np.zeros((2, 1)), [[1.0, 0.0]], G, M, [[0.0]], P)
    assert r.is_spr
    np.testing.assert_allclose(r.Q, np.diag([0.2, 0.02]))
    e0 = np.array([1.0, 0.0])
    t = 10.0
    true = np.exp(-0.1 * t)
    assert true <= error_bound(t, e0, P, r.Q)
    assert true <= error_bound(t, e0, P, r.Q, rate="generalized")
    assert true > 5 * printed_bound_8(t, e0, P, r.Q)


_GENERIC = (
    "lure", "monotone", "spr", "lmi", "bound", "discrete", "implicit_kernel", "disturbance",
    "disturbance.system", "disturbance.certificate", "disturbance.design", "threads",
    "validation", "statespace",
)  # fmt: skip


def _run_python(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_generic_library_imports_no_plant_and_registers_nothing():
    # the generic library is usable without the rotor: no rotor_gym, no env registration
    mods = ", ".join(f"observers.{m}" for m in _GENERIC)
    code = (
        f"import sys, gymnasium as gym, observers, {mods}\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('rotor_gym', 'agents', 'cvxpy')]\n"
        "bad += [m for m in sys.modules if m.startswith('observers.rotor')]\n"
        "assert not bad, bad\n"
        "assert 'RotorFrictionObserved-v0' not in gym.registry\n"
        "print('ok')\n"
    )
    assert _run_python(code).strip() == "ok"


def test_rotor_names_are_reexported_lazily_and_ids_come_from_rotor_gym():
    import observers
    import observers.rotor
    import observers.wrapper

    for name in observers.__all__:  # every documented top-level name resolves
        assert getattr(observers, name) is not None
    assert observers.ObserverWrapper is observers.rotor.wrapper.ObserverWrapper
    assert observers.wrapper.ObserverWrapper is observers.ObserverWrapper
    assert observers.rotor_lure_system is observers.rotor.model.rotor_lure_system
    assert set(observers.rotor.__all__) <= set(observers.__all__)
    with pytest.raises(AttributeError, match="no_such_name"):
        _ = observers.no_such_name
    # `import rotor_gym` alone is enough to make the observed env (string entry point)
    code = (
        "import sys, gymnasium as gym, rotor_gym\n"
        "assert 'observers' not in sys.modules\n"
        "gains = ([[10.8], [0.59], [-58.6]], [[-4.85]])  # no SDP: imports only\n"
        "kw = {'gains': gains, 'certify': False, 'substeps': 2}\n"
        "env = gym.make('RotorFrictionObserved-v0', observer_kwargs=kw)\n"
        "assert 'cvxpy' not in sys.modules\n"
        "print(type(env.unwrapped).__module__)\n"
    )
    assert _run_python(code).strip() == "observers.rotor.wrapper"


# ---------------------------------------------------- balanced default design
def _two_state(A: list[list[float]]) -> LureSystem:
    """A benign 2-state Lur'e system: y = x1, Coulomb friction on x2."""
    return LureSystem(
        np.array(A), np.zeros((2, 1)), [[1.0, 0.0]], [[0.0], [1.0]], [[0.0, 1.0]], DryFriction()
    )


def test_error_bound_default_decays_at_the_design_rate(design):
    # |e(t)| bound / |e(0)| bound = exp(-decay_rate t) exactly, with the default rate
    e0 = np.array([3.0, 3.0, 3.0])
    t = np.array([0.0, 0.5, 2.0])
    b = np.asarray(error_bound(t, e0, design.P, design.Q))
    np.testing.assert_allclose(b / b[0], np.exp(-design.decay_rate * t), rtol=1e-12)
    b_e = np.asarray(error_bound(t, e0, design.P, design.Q, rate="eigenvalue"))
    np.testing.assert_allclose(b_e / b_e[0], np.exp(-0.5 * design.eigenvalue_rate * t))


def test_rotor_default_design_is_not_capped(design):
    # the rotor's supremum (4.67 1/s) is below the cap 2 ||A~|| (9.56 1/s): the paper
    # figures (rate 4.20, L = (10.83, 0.590, -58.56), K = -4.848) are unchanged
    s = rotor_lure_system(TABLE_I)
    assert default_rate_cap(s) == pytest.approx(2.0 * np.linalg.norm(s.A, 2), rel=1e-15)
    assert not design.rate_capped and design.max_rate < default_rate_cap(s)
    assert design.decay_rate == pytest.approx(4.199237, rel=1e-6)
    assert design.K[0, 0] == pytest.approx(-4.848162, rel=1e-6)
    assert design.condition_number == pytest.approx(98.9909, rel=1e-5)
    # L is determined only to ~1e-4 at the min-cond(P) optimum (a face of the LMI set):
    # a 1-ulp change of m moves it by 6e-5 relative while P, K and the rate stay to 1e-9
    np.testing.assert_allclose(design.L.ravel(), [10.834, 0.590, -58.56], rtol=5e-4)


def test_balanced_default_gives_sane_gains_on_a_benign_system():
    # x'' = -x - x' - Sign(x'): any rate is certifiable, with ||L|| ~ alpha^2; the
    # default caps the rate at 2 ||A||_2 = 1 + sqrt(5) (||A||_2 = golden ratio here)
    s = _two_state([[0.0, 1.0], [-1.0, -1.0]])
    assert default_rate_cap(s) == pytest.approx(1.0 + np.sqrt(5.0), rel=1e-14)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not one solver warning reaches the user
        d = design_spr_observer(s)
    assert d.rate_capped and d.target_rate == pytest.approx(1.0 + np.sqrt(5.0), rel=1e-14)
    assert d.decay_rate >= d.target_rate and d.report.is_spr
    assert np.linalg.norm(d.L) < 50.0 and d.condition_number < 100.0  # measured 16.0, 22
    assert np.all(d.poles.real < -d.decay_rate)  # linear part at least as fast
    # the fast design the cap guards against: gains grow with the rate
    fast = design_spr_observer(s, decay_rate=20.0)
    assert np.linalg.norm(fast.L) > 20 * np.linalg.norm(d.L)
    assert fast.condition_number > 20 * d.condition_number


def test_rate_cap_option_and_no_solver_warning_at_the_numerical_limit():
    s = _two_state([[0.0, 1.0], [-2.0, -3.0]])
    d = design_spr_observer(s, rate_cap=4.0)
    assert d.rate_capped and d.target_rate == 4.0
    # a cap far beyond what the solver resolves (accuracy is lost near 2.6e4 1/s):
    # the design either verifies or raises SolverAccuracyError, and never warns
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            fast = design_spr_observer(s, rate_cap=1e6, minimize_condition=False)
        except SolverAccuracyError:
            pass
        else:
            assert fast.report.is_spr and fast.decay_rate > 1e3
    for bad in (0.0, -1.0, np.inf, "fast"):
        with pytest.raises(ValueError, match="rate_cap"):
            design_spr_observer(s, rate_cap=bad)
    with pytest.raises(ValueError, match="backoff"):
        design_spr_observer(s, backoff="some")


_POLICY_VALUES = [
    1, 2.5, -3, np.float32(0.5), np.int64(7), np.array(4.0), True, np.bool_(False),
    1 + 0j, "0.5", None, [1.0], np.array([1.0]), np.nan, np.inf, 0.0, -1e-300,
]  # fmt: skip


@pytest.mark.parametrize("value", _POLICY_VALUES, ids=repr)
@pytest.mark.parametrize("kw", [{}, {"positive": True}, {"nonneg": True}], ids=str)
def test_library_number_check_follows_the_project_policy(value, kw):
    # the generic library keeps its own copy of rotor_gym.validation.real_number
    from observers.validation import real_number as lib
    from rotor_gym.validation import real_number as project

    def outcome(check):
        try:
            return check("arg", value, **kw)
        except ValueError as exc:
            assert "arg" in str(exc)  # names the argument
            return "refused"

    assert outcome(lib) == outcome(project)


@pytest.mark.parametrize("a", [-1.0, 0.5, 3.0])
def test_scalar_system_design_matches_the_analytic_certificate(a):
    # x' = a x - rho(x), y = x, G = H = 1: (6b) gives P = 1 - K, (6a) gives
    # Q = 2 (L - a) P, so the certified rate lambda_min(Q, P)/2 is exactly L - a, and any
    # rate is certifiable; the default design sits at the cap 2 |a|
    s = LureSystem([[a]], [[0.0]], [[1.0]], [[1.0]], [[1.0]], DryFriction())
    d = design_spr_observer(s)
    assert d.rate_capped and d.target_rate == pytest.approx(2.0 * abs(a), rel=1e-14)
    assert d.decay_rate == pytest.approx(d.L[0, 0] - a, rel=1e-9)
    assert d.P[0, 0] == pytest.approx(1.0 - d.K[0, 0], rel=1e-12)
    assert d.Q[0, 0] == pytest.approx(2.0 * (d.L[0, 0] - a) * d.P[0, 0], rel=1e-9)
    assert d.poles[0] == pytest.approx(a - d.L[0, 0])
