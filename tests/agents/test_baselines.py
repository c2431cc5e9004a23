"""Model-based baselines: equilibrium, linearisation, LQI design, stick-slip removal."""

from __future__ import annotations

import numpy as np
import pytest

from agents.baselines import (
    LQIController,
    OpenLoopController,
    design_lqi,
    discretize_zoh,
    linearize_slip,
    slip_equilibrium,
)
from agents.evaluation import evaluate
from agents.policies import ScenarioContext
from agents.scenarios import make_suite
from rotor_gym import DEFAULT_PARAMS, RotorParams, friction_torque, lure_matrices

P = DEFAULT_PARAMS


def _field(x: np.ndarray, u: float, p: RotorParams = P) -> np.ndarray:
    A, B, _, G, _, _ = lure_matrices(p)
    return A @ x + B[:, 0] * u - G[:, 0] * float(friction_torque(x[2], p))


@pytest.mark.parametrize("omega", [1.5, 3.5, 6.5, -2.0])
def test_slip_equilibrium_is_a_zero_of_the_dynamics(omega: float) -> None:
    eq = slip_equilibrium(P, omega)
    assert np.allclose(_field(eq.x, eq.u), 0.0, atol=1e-12)
    assert eq.x[1] == eq.x[2] == omega


def test_paper_voltage_matches_its_equilibrium_speed() -> None:
    # u = 2 V of the paper corresponds to an equilibrium speed of about 3.52 rad/s
    assert slip_equilibrium(P, 3.52).u == pytest.approx(2.0, abs=0.01)


def test_linearisation_matches_finite_differences() -> None:
    A_lin, _, eq = linearize_slip(P, 2.5)
    h = 1e-6
    J = np.column_stack(
        [(_field(eq.x + h * e, eq.u) - _field(eq.x - h * e, eq.u)) / (2 * h) for e in np.eye(3)]
    )
    assert np.allclose(A_lin, J, atol=1e-6)
    # negative (Stribeck) slope: the open-loop slip equilibrium is unstable
    assert eq.friction_slope < 0.0
    assert np.max(np.linalg.eigvals(A_lin).real) > 0.0


def test_zoh_of_a_scalar_integrator() -> None:
    Ad, Bd = discretize_zoh(np.array([[-2.0]]), np.array([[1.0]]), 0.1)
    assert Ad[0, 0] == pytest.approx(np.exp(-0.2))
    assert Bd[0, 0] == pytest.approx((1 - np.exp(-0.2)) / 2)


def test_lqi_design_certificate() -> None:
    cert = design_lqi(P, 3.5, 0.01)
    (K, Ki), S, E = cert  # python-control style: gains, Riccati solution, eigenvalues
    x_eq, u_eq = cert.x_eq, cert.u_eq
    assert S is cert.P and E is cert.closed_loop_poles
    assert K.shape == (1, 3) and Ki.shape == (1, 1)  # 2-D gains, python-control's shapes
    assert np.array_equal(cert.K_aug, np.hstack((K, Ki))) and cert.K_aug.shape == (1, 4)
    assert cert.stable and cert.spectral_radius < 1.0
    assert cert.riccati_residual < 1e-9 and np.all(np.linalg.eigvalsh(cert.P) > 0)
    assert np.max(cert.open_loop_poles.real) > 0.0  # what the feedback has to fix
    assert u_eq == pytest.approx(slip_equilibrium(P, 3.5).u)
    assert np.allclose(x_eq, slip_equilibrium(P, 3.5).x)
    assert Ki[0, 0] > 0.0
    # the closed loop is Ad - Bd K_aug
    assert np.allclose(
        np.sort_complex(E), np.sort_complex(np.linalg.eigvals(cert.Ad - cert.Bd @ cert.K_aug))
    )


def test_lqi_gain_equals_python_controls_dlqr() -> None:
    ct = pytest.importorskip("control")
    cert = design_lqi(P, 3.5, 0.01)
    K, S, E = ct.dlqr(cert.Ad, cert.Bd, cert.Q, cert.R)
    assert K.shape == cert.K_aug.shape == (1, 4)
    assert np.allclose(K, cert.K_aug, rtol=1e-9, atol=0.0)
    assert np.allclose(S, cert.P, rtol=1e-9, atol=1e-12)
    assert np.allclose(np.sort_complex(E), np.sort_complex(cert.closed_loop_poles))


def test_lqi_law_uses_the_2d_gains_as_scalars() -> None:
    """The controller's first command is u* - K[0] (x - x*) (z = 0), to round-off."""
    c = LQIController()
    c.reset(ScenarioContext("x", 3.5, 0.01, P))
    d = c.design
    assert d is not None
    x = np.array([0.3, 3.0, 3.2])
    expected = d.u_eq - float((d.K @ (x - d.x_eq))[0])
    assert c(x)[0] == np.float32(min(max(expected, -P.u_max), P.u_max) / P.u_max)
    summary = d.summary()
    assert np.shape(summary["K"]) == (1, 3) and np.shape(summary["Ki"]) == (1, 1)


@pytest.mark.parametrize(("du", "dl"), [(0.0, 0.0), (0.05, 0.0), (0.0, -0.01), (0.2, 0.03)])
def test_lqi_torque_feedforward_holds_the_disturbed_equilibrium(du: float, dl: float) -> None:
    """At the slip equilibrium of the plant with torques (d_u, d_l), the command with those
    torques fed forward is the voltage that holds it: both discs' accelerations vanish."""
    c = LQIController()
    c.reset(ScenarioContext("x", 3.5, 0.01, P))
    w = 3.5
    x1 = (float(friction_torque(w, P)) - dl) / P.k_theta  # k_theta x1 + d_l = Tfl(w)
    x = np.array([x1, w, w])
    u = float(c(x, torques=(du, dl))[0]) * P.u_max
    upper = P.km * u + du - P.k_theta * x1 - P.bup * w  # Ju x2'
    lower = P.k_theta * x1 + dl - float(friction_torque(w, P))  # Jl x3'
    assert abs(upper) < 1e-5 * P.km * P.u_max and lower == pytest.approx(0.0, abs=1e-15)
    if du == dl == 0.0:
        c.reset(ScenarioContext("x", 3.5, 0.01, P))
        assert c(x, torques=(0.0, 0.0))[0] == c(x)[0]
    with pytest.raises(ValueError, match="torques expects an observation of size 2"):
        c(x, torques=(0.1,))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"omega_ref": 0.0}, "non-zero"),
        ({"omega_ref": 20.0}, "beyond the limit"),
        ({"dt": 0.0}, "dt must be > 0"),
        ({"R": -1.0}, "R must be > 0"),
        ({"Q": [1.0, 1.0]}, "Q must be"),
        ({"Q": [1.0, 1.0, 1.0, -1.0]}, "semidefinite"),
    ],
)
def test_lqi_design_rejects_bad_input(kwargs: dict, match: str) -> None:
    args = {"params": P, "omega_ref": 3.5, "dt": 0.01, **kwargs}
    with pytest.raises(ValueError, match=match):
        design_lqi(**args)


def test_controllers_validate_use() -> None:
    c = LQIController()
    with pytest.raises(ValueError, match="reset"):
        c(np.zeros(3))
    c.reset(ScenarioContext("x", 3.5, 0.01, P))
    with pytest.raises(ValueError, match="size 3"):
        c(np.zeros(1))
    with pytest.raises(ValueError, match="observation"):
        LQIController(observation="y")
    ol = OpenLoopController()
    ol.reset(ScenarioContext("x", 3.5, 0.01, P))
    assert ol(np.zeros(1))[0] == pytest.approx(slip_equilibrium(P, 3.5).u / P.u_max)


def test_lqi_on_observer_estimate_removes_stick_slip() -> None:
    """From the paper's start x = 0, x_hat = (3, 3, 3), at the ends of the stick-slip range."""
    suite = make_suite(
        "lqi",
        [
            {"name": f"paper-w{w}", "omega_ref": w, "horizon": 15.0, "t_transient": 10.0}
            for w in (1.5, 6.5)
        ],
    )
    open_loop = evaluate(OpenLoopController(), suite, record=False)
    assert all(r.metrics["stuck_fraction"] > 0.05 for r in open_loop.results)
    res = evaluate(LQIController(), suite, record=False)
    assert res.observation == "x_hat"
    for r in res.results:
        assert r.metrics["stuck_fraction"] == 0.0, r.scenario.name
        assert r.metrics["tracking_rms"] < 1e-2, r.scenario.name
        assert r.metrics["max_abs_u"] <= P.u_max + 1e-9
        assert r.metrics["final_estimation_error"] < 1e-3
        assert r.settled
