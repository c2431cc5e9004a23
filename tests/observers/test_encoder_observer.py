"""Tests of the disturbance-augmented Lur'e observer and the rotor's encoder observer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from observers import (
    DryFriction,
    ImplicitLureStep,
    InfeasibleDesignError,
    LinearMap,
    LureSystem,
    SolverAccuracyError,
    SPRObserver,
    design_spr_observer,
)
from observers.disturbance import (
    augment_disturbances,
    design_disturbance_observer,
    verify_disturbance_certificate,
)
from observers.rotor.encoders import EncoderObserver, encoder_design, rotor_encoder_system
from rotor_gym import RotorParams
from rotor_gym.envs.rotor_friction import RotorFrictionEnv

TABLE_I = RotorParams()
Q2000 = 2.0 * np.pi / 2000.0


@pytest.fixture(scope="module")
def aug():
    return rotor_encoder_system(TABLE_I)


@pytest.fixture(scope="module")
def design():
    return encoder_design(TABLE_I)


# ----------------------------------------------------------------- the certificate
def test_lower_disc_torque_is_matched_and_upper_is_not(aug):
    assert aug.matched == (1,)
    assert aug.system.n == 6 and aug.system.n_outputs == 2
    np.testing.assert_array_equal(aug.null_directions[:, 0], np.eye(6)[5])


def test_strict_spr_is_impossible(aug):
    """The strict LMI (6) of observers.lmi has no solution for the augmented rotor."""
    with pytest.raises((InfeasibleDesignError, SolverAccuracyError)):
        design_spr_observer(aug.system, decay_rate=0.0, minimize_condition=False)


@settings(max_examples=50, deadline=None)
@given(
    L=st.lists(st.floats(-50, 50), min_size=12, max_size=12),
    K=st.lists(st.floats(-20, 20), min_size=2, max_size=2),
    S=st.lists(st.floats(-1, 1), min_size=36, max_size=36),
)
def test_matched_direction_is_never_dissipated(aug, L, K, S):
    """For every L, K and every P with G^T P = H - KC: v^T Q v = 0 (docstring proof)."""
    s = aug.system
    Lm, Km = np.reshape(L, (6, 2)), np.reshape(K, (1, 2))
    P = np.reshape(S, (6, 6))
    P = P + P.T
    M = s.H - Km @ s.C
    g = s.G[:, 0]
    # impose G^T P = M exactly: P g = M^T (rank-one symmetric correction)
    r = M[0] - P @ g
    gg = g @ g
    P = P + (np.outer(r, g) + np.outer(g, r)) / gg - (r @ g) * np.outer(g, g) / gg**2
    np.testing.assert_allclose(g @ P, M[0], atol=1e-9)
    F = s.A - Lm @ s.C
    Q = -(F.T @ P + P @ F)
    v = aug.null_directions[:, 0]
    assert abs(v @ Q @ v) <= 1e-9 * (1.0 + np.abs(Q).max())


def test_design_certificate_holds(aug, design):
    c = verify_disturbance_certificate(aug, design.L, design.K, design.P)
    assert c.holds
    assert c.margin_P > 0.0 and c.margin_Q > 0.0
    assert c.equality_residual < 1e-12 and c.null_residual < 1e-12
    assert c.min_eig_Q >= -1e-12 * np.abs(c.Q).max()
    assert np.all(design.poles.real < 0.0)
    # the structure the equalities force: P e_dl = (0, 0, 0, -1, *, *) (docs/observers.md)
    np.testing.assert_allclose(design.P[5, :4], [0.0, 0.0, 0.0, -1.0], atol=1e-10)


def test_certificate_rejects_wrong_gains(aug, design):
    L = np.array(design.L) * 1.01
    assert not verify_disturbance_certificate(aug, L, design.K, design.P).holds


def _random_plant(aug, level, viscous):
    s = aug.system
    return LureSystem(s.A, s.B, s.C, s.G, s.H, DryFriction(level, viscous))


@settings(max_examples=30, deadline=None)
@given(
    level=st.floats(0.0, 0.5),
    viscous=st.floats(0.0, 0.1),
    x0=st.lists(st.floats(-3, 3), min_size=4, max_size=4),
    d=st.lists(st.floats(-0.3, 0.3), min_size=2, max_size=2),
    zh0=st.lists(st.floats(-5, 5), min_size=6, max_size=6),
    u=st.lists(st.floats(-5, 5), min_size=1, max_size=8),
    h=st.sampled_from([1e-3, 1e-2, 0.05]),
)
def test_lyapunov_nonincreasing_and_l2_bound(aug, design, level, viscous, x0, d, zh0, u, h):
    """Random monotone friction and constant torques: V = e^T P e never increases and
    the dissipated h e_m^T Q e_m add up to at most V(0) (implicit midpoint, exact)."""
    s = aug.system
    rho = DryFriction(level, viscous)
    plant_sys = _random_plant(aug, level, viscous)
    z = np.concatenate((x0, d))
    plant = ImplicitLureStep.for_plant(plant_sys, h)
    obs_sys = LureSystem(s.A, s.B, s.C, s.G, s.H, rho)
    obs = SPRObserver(
        obs_sys,
        design.L,
        design.K,
        zh0,
        h,
        substeps=1,
        y_interp="linear",
        y0=s.C @ z,
        transition_damping=False,
        stiff_output=False,
    )  # fmt: skip  (the plain rule (10), as the plant)
    P, Q = design.P, design.Q
    V0 = V = float((z - obs.x_hat) @ P @ (z - obs.x_hat))
    dissipated = 0.0
    for k in range(60):
        uk = u[k % len(u)]
        z_new, _, _ = plant(z, s.B.ravel() * uk, 0.0)
        e_old = z - obs.x_hat
        zh = obs.update([uk], s.C @ z_new)
        e_new = z_new - zh
        V_new = float(e_new @ P @ e_new)
        em = 0.5 * (e_old + e_new)
        dissipated += h * float(em @ Q @ em)
        tol = 1e-10 * (V0 + 1.0)
        assert V_new <= V + tol
        z, V = z_new, V_new
    assert dissipated <= V0 - V + 1e-9 * (V0 + 1.0)


def test_generic_augmentation_on_a_small_system():
    """A 2-state Lur'e system, matched and unmatched disturbance: certified design with
    both states measured; with only x1 measured the LMI is infeasible (and says so)."""
    A = np.array([[0.0, 1.0], [-1.0, -0.5]])
    base = LureSystem(A, [[0.0], [1.0]], np.eye(2), [[0.0], [1.0]], [[0.0, 1.0]], LinearMap())
    aug = augment_disturbances(base, [[1.0, 0.0], [0.0, 1.0]])
    assert aug.matched == (1,)
    d = design_disturbance_observer(aug)
    assert d.certificate.holds and np.all(d.poles.real < 0.0)
    one = augment_disturbances(base, [[1.0, 0.0], [0.0, 1.0]], C=[[1.0, 0.0]])
    with pytest.raises(InfeasibleDesignError, match="infeasible"):
        design_disturbance_observer(one)
    x, dd = aug.split(aug.join([1.0, 2.0], [3.0, 4.0]))
    np.testing.assert_array_equal(x, [1.0, 2.0])
    np.testing.assert_array_equal(dd, [3.0, 4.0])


def test_bad_arguments_name_the_argument(aug):
    with pytest.raises(ValueError, match="base"):
        augment_disturbances("not a system", [[1.0]])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="full column rank"):
        augment_disturbances(aug.base, np.zeros((4, 1)))
    with pytest.raises(ValueError, match="E must have shape"):
        augment_disturbances(aug.base, np.zeros((3, 1)))
    with pytest.raises(ValueError, match="performance"):
        design_disturbance_observer(aug, performance=np.eye(6))
    with pytest.raises(ValueError, match="measurement_noise"):
        design_disturbance_observer(aug, measurement_noise=[1.0])
    with pytest.raises(ValueError, match="alpha"):
        design_disturbance_observer(aug, alpha=-1.0)
    with pytest.raises(ValueError, match="tuning"):
        encoder_design(TABLE_I, bogus=1.0)
    with pytest.raises(ValueError, match="torque_drift"):
        encoder_design(TABLE_I, torque_drift=-1.0)
    with pytest.raises(ValueError, match="option"):
        EncoderObserver(TABLE_I, 0.01, bogus=1)


# ----------------------------------------------------------------- the estimator
def _open_loop(plant=TABLE_I, quantization=0.0, offset=0.0, T=20.0):
    env = RotorFrictionEnv(params=plant, quantization=quantization, observe_encoders=True)
    obs, _ = env.reset(options={"state": [0.0, 0.0, 0.0]})
    shift = np.array([0.0, offset, offset])
    est = EncoderObserver(TABLE_I, 0.01)
    est.reset([3.0, 3.0, 3.0], obs + shift)
    errs, xs = [], []
    for _ in range(round(T / 0.01)):
        obs, _, _, _, info = env.step(np.array([0.4], dtype=np.float32))
        xh = est.update(2.0, obs + shift)
        errs.append(np.linalg.norm(info["state"] - xh))
        xs.append(xh)
    return np.array(errs), np.array(xs), est


@pytest.fixture(scope="module")
def nominal_run():
    return _open_loop()


def test_nominal_converges_to_the_scheme_floor(nominal_run):
    errs, _, est = nominal_run
    assert np.median(errs[1000:]) < 2e-6
    assert np.abs(est.disturbance).max() < 1e-4


def test_friction_mismatch_is_absorbed_by_the_lower_torque():
    plant = dataclasses.replace(
        TABLE_I, Tsl=1.1 * TABLE_I.Tsl, T1=1.1 * TABLE_I.T1, T2=1.1 * TABLE_I.T2
    )
    errs, _, est = _open_loop(plant)
    assert np.median(errs[1000:]) < 5e-3  # SPR on y: 0.042 (docs/ablation.md)
    assert est.disturbance[1] < -0.005  # more friction = a braking torque on the lower disc


def test_common_encoder_offset_changes_nothing_but_theta_l(nominal_run):
    """A common offset of both angles (the mean of floor quantization) is absorbed by
    theta_l^ alone: x^ is unchanged (to round-off)."""
    _, xs0, est0 = nominal_run
    _, xs1, est1 = _open_loop(offset=-0.5 * Q2000)
    np.testing.assert_allclose(xs1, xs0, atol=1e-9)
    assert est1.theta_l - est0.theta_l == pytest.approx(-0.5 * Q2000, abs=1e-9)


def test_batched_equals_single():
    rng = np.random.default_rng(0)
    n = 3
    x0 = rng.uniform(-1, 1, (n, 3))
    meas0 = np.column_stack((np.zeros(n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)))
    meas0[:, 0] = meas0[:, 1] - meas0[:, 2]
    batch = EncoderObserver(TABLE_I, 0.01)
    singles = [EncoderObserver(TABLE_I, 0.01) for _ in range(n)]
    out_b = batch.reset(x0, meas0)
    out_s = [s.reset(x0[i], meas0[i]) for i, s in enumerate(singles)]
    np.testing.assert_array_equal(out_b, np.array(out_s))
    meas = meas0.copy()
    for _ in range(50):
        u = rng.uniform(-5, 5, n)
        meas[:, 1:] += rng.uniform(-0.05, 0.05, (n, 2))
        meas[:, 0] = meas[:, 1] - meas[:, 2]
        out_b = batch.update(u[:, None], meas)
        out_s = [s.update([u[i]], meas[i]) for i, s in enumerate(singles)]
        np.testing.assert_allclose(out_b, np.array(out_s), rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        batch.disturbance, np.array([s.disturbance for s in singles]), rtol=0, atol=1e-12
    )


def test_bad_measurement_leaves_state_unchanged():
    est = EncoderObserver(TABLE_I, 0.01)
    est.reset([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    est.update(1.0, [0.0, 0.01, 0.0])
    before = est.augmented_state
    with pytest.raises(ValueError, match="measurement"):
        est.update(1.0, [0.0, 0.01])
    with pytest.raises(ValueError, match="finite"):
        est.update(1.0, [0.0, np.nan, 0.0])
    np.testing.assert_array_equal(est.augmented_state, before)


# ----------------------------------------------------------------- in the loop
def test_wrapper_encoders_shape_info_and_errors():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from observers.rotor.wrapper import ObserverWrapper

    plant = dataclasses.replace(TABLE_I, Tsl=1.1 * TABLE_I.Tsl)
    env = ObserverWrapper(
        RotorFrictionEnv(params=plant, observe_encoders=True),
        measurement="encoders",
        nominal_params=TABLE_I,
    )
    obs, info = env.reset(options={"state": [0.0, 0.0, 0.0]})
    assert obs.shape == (3,) and env.observation_space.contains(obs)
    for _ in range(300):
        obs, _, _, _, info = env.step(np.array([0.4], dtype=np.float32))
    assert obs.shape == (3,)
    np.testing.assert_array_equal(info["x_hat"], obs)
    assert info["torques_hat"].shape == (2,) and isinstance(info["theta_l_hat"], float)
    assert abs(info["theta_l_hat"] - env.unwrapped.angles[1]) < 1e-3
    with pytest.raises(ValueError, match="observe_encoders"):
        ObserverWrapper(RotorFrictionEnv(), measurement="encoders")
    with pytest.raises(ValueError, match="measurement"):
        ObserverWrapper(RotorFrictionEnv(observe_encoders=True), measurement="bogus")
    with pytest.raises(ValueError, match="gains"):
        ObserverWrapper(
            RotorFrictionEnv(observe_encoders=True), measurement="encoders", decay_rate=1.0
        )
    made = gym.make("RotorFrictionObservedEncoders-v0")
    check_env(made.unwrapped)
    assert made.unwrapped.wrapper.encoder_observer is not None
    made.close()


def test_wrapper_equals_estimator_by_hand():
    from observers.rotor.wrapper import ObserverWrapper

    env = ObserverWrapper(RotorFrictionEnv(observe_encoders=True), measurement="encoders")
    plant = RotorFrictionEnv(observe_encoders=True)
    est = EncoderObserver(TABLE_I, 0.01)
    o1, _ = env.reset(seed=3)
    o2, _ = plant.reset(seed=3)
    np.testing.assert_array_equal(o1, est.reset([3.0, 3.0, 3.0], o2))
    for k in range(100):
        a = np.array([np.sin(0.1 * k)], dtype=np.float32)
        o1, _, _, _, _ = env.step(a)
        o2, _, _, _, info = plant.step(a)
        np.testing.assert_array_equal(o1, est.update(info["u"], o2))


_F = ("Tsl", "T1", "T2")


@pytest.mark.parametrize(
    ("name", "scale", "quantization"),
    [
        ("friction-10%", dict.fromkeys(_F, 0.9), 0.0),
        ("friction+10%,Jl+10%,km-5%", {**dict.fromkeys(_F, 1.1), "Jl": 1.1, "km": 0.95}, 0.0),
        (
            "friction-10%,Jl+10%,km-5%,quant-2000",
            {**dict.fromkeys(_F, 0.9), "Jl": 1.1, "km": 0.95},
            Q2000,
        ),
    ],
)
def test_lqi_on_encoder_observer_under_mismatch(name, scale, quantization):
    """On scenarios that are not in default-v1: 0 % stuck and tracking
    RMS <= 1e-3 rad/s over t >= 10 s (measured: 1e-5..1e-4 without, 2e-4 with encoders
    quantized; LQI on the SPR estimate: 0.07..0.27)."""
    from agents.baselines import LQIController
    from agents.evaluation import run_scenario
    from agents.scenarios import Scenario

    sc = Scenario(name=name, omega_ref=3.5, plant_scale=scale, quantization=quantization)
    res = run_scenario(
        LQIController(),
        sc,
        observation="x_hat",
        env_kwargs={"observe_encoders": True},
        observer_kwargs={"measurement": "encoders"},
    )
    assert res.metrics["stuck_fraction"] == 0.0
    assert res.metrics["tracking_rms"] <= (1e-3 if quantization else 2e-4)


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_vector_env_equals_single_envs(mode):
    """make_vec("RotorFrictionObservedEncoders-v0"): sub-env i is the single env reset with
    seed s + i (estimates to the plant vector env's round-off), across autoresets."""
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    env_id, n = "RotorFrictionObservedEncoders-v0", 3
    kw = {"horizon": 0.2, "params": dataclasses.replace(TABLE_I, Tsl=1.1 * TABLE_I.Tsl)}
    okw = {"nominal_params": TABLE_I}
    venv = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode(mode), observer_kwargs=okw, **kw,
    )  # fmt: skip
    singles = [gym.make(env_id, observer_kwargs=okw, **kw) for _ in range(n)]
    obs, info = venv.reset(seed=5)
    ref = np.stack([e.reset(seed=5 + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_allclose(obs, ref, rtol=0, atol=1e-9)
    assert info["torques_hat"].shape == (n, 2)
    rng = np.random.default_rng(2)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(45):
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(a)
        for i, e in enumerate(singles):
            if mode == "NextStep" and done[i]:
                o = e.reset()[0]
                resets += 1
            else:
                o, r, te, tr, inf = e.step(a[i])
                if mode == "SameStep" and (te or tr):
                    np.testing.assert_allclose(info["final_obs"][i], o, rtol=0, atol=1e-9)
                    o = e.reset()[0]
                    resets += 1
                else:
                    assert rew[i] == pytest.approx(float(r), abs=1e-9)
                    np.testing.assert_allclose(
                        info["torques_hat"][i], inf["torques_hat"], atol=1e-9
                    )
            np.testing.assert_allclose(obs[i], o, rtol=0, atol=1e-9)
        done = term | trunc
    assert resets == 2 * n
    with pytest.raises(ValueError, match="measurement"):
        gym.make_vec(
            env_id, num_envs=2, vectorization_mode="vector_entry_point",
            observer_kwargs={"measurement": "y"},
        )  # fmt: skip
    venv.close()
