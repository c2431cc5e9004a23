"""python-control systems in and out of the observer design (observers.statespace)."""

from __future__ import annotations

import numpy as np
import pytest

from observers import (
    DryFriction,
    LinearMap,
    LureSystem,
    SPRDesign,
    design_spr_observer,
    rotor_design,
    rotor_lure_system,
)
from observers.statespace import is_control_system, lure_from_statespace, observer_statespace
from rotor_gym import RotorParams, lure_matrices

ct = pytest.importorskip("control")

TABLE_I = RotorParams()
A2 = np.array([[0.0, 1.0], [-1.0, -1.0]])  # x'' = -x - x' - Sign(x'), y = x
B2, C2 = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
G2, H2 = np.array([[0.0], [1.0]]), np.array([[0.0, 1.0]])


def _same_system(a: LureSystem, b: LureSystem) -> None:
    for name in ("A", "B", "C", "G", "H"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.rho is b.rho


def test_from_statespace_equals_the_system_built_directly() -> None:
    rho = DryFriction(1.0)
    direct = LureSystem(A2, B2, C2, G2, H2, rho)
    _same_system(LureSystem.from_statespace(ct.ss(A2, B2, C2, 0), G2, H2, rho), direct)
    _same_system(lure_from_statespace(ct.ss(A2, B2, C2, 0, dt=None), G2, H2, rho), direct)


def test_from_statespace_slope_is_the_loop_transformation_of_the_rotor() -> None:
    """``slope=m``: ``A - m G H``, bit for bit the rotor's (14)."""
    rotor = rotor_lure_system(TABLE_I)
    plain = lure_matrices(TABLE_I)  # m = 0: the untransformed A
    sys = ct.ss(plain.A, plain.B, plain.C, 0)
    built = LureSystem.from_statespace(sys, plain.G, plain.H, rotor.rho, slope=rotor.rho.m)
    _same_system(built, rotor)


def test_design_from_a_statespace_equals_the_design_of_the_lure_system() -> None:
    rotor = rotor_lure_system(TABLE_I)
    plain = lure_matrices(TABLE_I)
    d = design_spr_observer(
        ct.ss(plain.A, plain.B, plain.C, 0),
        G=plain.G,
        H=plain.H,
        rho=rotor.rho,
        slope=rotor.rho.m,
    )
    ref = rotor_design(TABLE_I)
    for name in ("L", "K", "P", "Q"):
        assert np.array_equal(getattr(d, name), getattr(ref, name)), name
    assert d.decay_rate == ref.decay_rate
    assert d.system is not None
    _same_system(d.system, rotor)


def test_exported_observer_has_the_matrices_of_5() -> None:
    d = rotor_design(TABLE_I)
    s = d.system
    assert s is not None
    obs = d.to_statespace(name="spr")
    L, K = d.L, d.K
    assert obs.dt == 0 and obs.name == "spr"
    assert np.array_equal(obs.A, s.A - L @ s.C)
    assert np.array_equal(obs.B, np.hstack((s.B, L, -s.G)))
    assert np.array_equal(obs.C, np.vstack((np.eye(3), s.H - K @ s.C)))
    D = np.zeros((4, 3))
    D[3, 1] = K[0, 0]
    assert np.array_equal(obs.D, D)
    assert obs.input_labels == ["u[0]", "y[0]", "w[0]"]
    assert obs.output_labels == ["x_hat[0]", "x_hat[1]", "x_hat[2]", "z[0]"]
    assert obs.state_labels == ["x_hat[0]", "x_hat[1]", "x_hat[2]"]
    np.testing.assert_allclose(np.sort_complex(obs.poles()), np.sort_complex(d.poles), rtol=1e-9)
    same = observer_statespace(s, L, K)
    assert np.array_equal(same.A, obs.A) and np.array_equal(same.D, obs.D)


def test_exported_observer_closes_over_a_linear_map_in_python_control() -> None:
    """With ``rho(z) = k z`` the loop closes in python-control (by signal names) to
    ``A - L C - k G (H - K C)`` and ``[B, L - k G K]``, computed by hand."""
    k = 0.7
    system = LureSystem(A2, B2, C2, G2, H2, LinearMap(k))
    d = design_spr_observer(system)
    obs = d.to_statespace()
    rho = ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[k]],
                inputs=["z[0]"], outputs=["w[0]"])  # fmt: skip
    closed = ct.interconnect(
        [obs, rho], inplist=["u[0]", "y[0]"], outlist=["x_hat[0]", "x_hat[1]"]
    )
    M = H2 - d.K @ C2
    np.testing.assert_allclose(closed.A, A2 - d.L @ C2 - k * G2 @ M, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        closed.B, np.hstack((B2, d.L - k * G2 @ d.K)), rtol=1e-12, atol=1e-12
    )


@pytest.mark.parametrize(
    ("sys", "kwargs", "match"),
    [
        (ct.ss(A2, B2, C2, 0, dt=0.01), {}, r"discrete-time \(dt = 0.01\)"),
        (ct.ss(A2, B2, C2, 0, dt=True), {}, "discrete-time"),
        (ct.tf([1.0], [1.0, 1.0]), {}, r"StateSpace, got TransferFunction.*control.ss"),
        (np.eye(2), {}, r"control.StateSpace, got ndarray"),
        (ct.ss(A2, B2, C2, 0.5), {}, r"sys.D must be zero"),
        (ct.ss(A2, B2, C2, 0), {"G": None}, r"^G missing"),
        (ct.ss(A2, B2, C2, 0), {"G": None, "H": None}, r"^G and H missing"),
        (ct.ss(A2, B2, C2, 0), {"rho": None}, r"^rho missing"),
        (ct.ss(A2, B2, C2, 0), {"G": np.ones((3, 1))}, r"^G must"),
        (ct.ss(A2, B2, C2, 0), {"H": np.ones((1, 3))}, r"^H must"),
        (ct.ss(A2, B2, C2, 0), {"G": np.eye(2), "H": np.eye(2)}, "rho.dim"),
        (ct.ss(A2, B2, C2, 0), {"slope": float("nan")}, "slope"),
    ],
)  # fmt: skip
def test_from_statespace_refuses_bad_input(sys: object, kwargs: dict, match: str) -> None:
    args = {"G": G2, "H": H2, "rho": DryFriction(), **kwargs}
    slope = args.pop("slope", 0.0)
    with pytest.raises(ValueError, match=match):
        lure_from_statespace(sys, args["G"], args["H"], args["rho"], slope=slope)  # type: ignore[arg-type]
    if is_control_system(sys) or kwargs:
        with pytest.raises(ValueError, match=match):
            design_spr_observer(sys, **args, slope=slope)


def test_design_refuses_mixed_or_unknown_systems() -> None:
    system = LureSystem(A2, B2, C2, G2, H2, DryFriction())
    with pytest.raises(ValueError, match="G, H given with a LureSystem"):
        design_spr_observer(system, G=G2, H=H2)
    with pytest.raises(ValueError, match="slope given with a LureSystem"):
        design_spr_observer(system, slope=-0.1)
    with pytest.raises(ValueError, match=r"LureSystem or a control\.StateSpace, got ndarray"):
        design_spr_observer(A2)
    with pytest.raises(ValueError, match="LureSystem, got ndarray"):
        observer_statespace(A2, [[1.0], [1.0]], [[0.0]])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="L must"):
        observer_statespace(system, [[1.0], [1.0], [1.0]], [[0.0]])
    d = design_spr_observer(system)
    hand = SPRDesign(**{f: getattr(d, f) for f in d.__dataclass_fields__ if f != "system"})
    with pytest.raises(ValueError, match="no system"):
        hand.to_statespace()
