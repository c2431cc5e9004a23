"""RotorParams, the friction law (13), its loop transformation (14) and the Lur'e matrices."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import TABLE_I, tfl_slip

from rotor_gym import (
    RotorParams,
    friction_interval,
    friction_resolvent,
    friction_slope,
    friction_torque,
    loop_transform,
    lure_matrices,
    stribeck_min_slope,
    transformed_friction,
)

P = RotorParams()
M = loop_transform(P)


def test_defaults_are_table_i() -> None:
    for name, value in TABLE_I.items():
        assert getattr(P, name) == value
    assert P.u_max == 5.0


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("Ju", 0.0), ("Jl", -0.1), ("k_theta", 0.0), ("km", -1.0), ("Tsl", -0.01),
        ("bl", -1.0), ("bup", -1.0), ("w1", -1.0), ("u_max", 0.0),
        ("T1", math.nan), ("T2", math.inf), ("Ju", "heavy"), ("Jl", None),
    ],
)  # fmt: skip
def test_invalid_params_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        RotorParams(**{field: value})


def test_params_frozen_hashable_replace() -> None:
    with pytest.raises(AttributeError):
        P.Ju = 1.0  # type: ignore[misc]
    assert hash(P) == hash(RotorParams())
    q = P.replace(Tsl=0.2)
    assert q.Tsl == 0.2 and P.Tsl == 0.1642
    with pytest.raises(ValueError, match="Tsl"):
        P.replace(Tsl=-1.0)


def test_friction_matches_printed_exponential_form() -> None:
    w = np.array([-7.0, -1.3, -1e-3, 1e-9, 0.5, 3.5, 12.0])
    expected = [tfl_slip(v, math.copysign(1.0, v), TABLE_I) for v in w]
    np.testing.assert_allclose(friction_torque(w), expected, rtol=1e-13, atol=1e-15)


def test_friction_is_set_valued_at_zero() -> None:
    lo, hi = friction_interval(np.array([0.0, 1.0]))
    assert lo[0] == -P.Tsl and hi[0] == P.Tsl
    assert lo[1] == hi[1] == friction_torque(1.0)
    # one-sided limits at zero are +-Tsl: the law is discontinuous, not smoothed
    assert friction_torque(1e-12) == pytest.approx(P.Tsl, abs=1e-12)
    assert friction_torque(-1e-12) == pytest.approx(-P.Tsl, abs=1e-12)


def test_slope_matches_finite_differences() -> None:
    w = np.linspace(0.05, 15.0, 50)
    h = 1e-6
    fd = (np.asarray(friction_torque(w + h)) - np.asarray(friction_torque(w - h))) / (2 * h)
    np.testing.assert_allclose(friction_slope(w), fd, rtol=1e-6, atol=1e-9)


def test_most_negative_slope_is_computed_and_paper_m_is_not_monotone() -> None:
    s = stribeck_min_slope(P)
    # independent dense grid
    w = np.linspace(1e-4, 30.0, 600_001)
    assert s.slope == pytest.approx(float(np.min(friction_slope(w))), abs=1e-10)
    assert s.slope == pytest.approx(-0.0208614, abs=1e-7)
    assert s.omega == pytest.approx(1.3369, abs=1e-3)
    assert M == s.slope
    # the paper's m = -0.02 leaves a decreasing stretch of Tfl - m*w near |w| = 1.34
    g = np.asarray(friction_torque(w)) + 0.02 * w
    assert np.any(np.diff(g) < 0.0)
    with pytest.raises(ValueError, match="monotone"):
        loop_transform(P, -0.02)
    assert loop_transform(P, -0.03) == -0.03


@given(st.floats(-50, 50), st.floats(-50, 50))
def test_transformed_map_is_monotone(a: float, b: float) -> None:
    if a == b:
        return
    lo_a, hi_a = friction_interval(a)
    lo_b, hi_b = friction_interval(b)
    ta = np.array([lo_a, hi_a]) - M * a
    tb = np.array([lo_b, hi_b]) - M * b
    # <T(a) - T(b), a - b> >= 0 for every selection of the set-valued map
    assert np.all(np.subtract.outer(ta, tb) * (a - b) >= -1e-15)


@given(st.floats(-20, 20), st.floats(1e-4, 5.0))
def test_resolvent_solves_the_inclusion(a: float, b: float) -> None:
    w = float(friction_resolvent(a, b, P, M))
    if abs(a) <= b * P.Tsl:
        assert w == 0.0  # stick decided exactly
    else:
        assert w != 0.0 and math.copysign(1.0, w) == math.copysign(1.0, a)
        residual = w + b * float(transformed_friction(w, P, M)) - a
        assert abs(residual) <= 1e-12 * max(1.0, abs(a))


def test_resolvent_stick_boundary_and_errors() -> None:
    b = 0.3
    assert friction_resolvent(b * P.Tsl, b, P, M) == 0.0
    assert friction_resolvent(-b * P.Tsl, b, P, M) == 0.0
    assert friction_resolvent(b * P.Tsl * (1 + 1e-9), b, P, M) > 0.0
    with pytest.raises(ValueError):
        friction_resolvent(1.0, 0.0, P, M)
    with pytest.raises(ValueError):
        friction_resolvent(math.nan, 0.1, P, M)


def test_lure_matrices() -> None:
    A, B, C, G, H, _ = lure_matrices(P)
    kt, Ju, Jl = P.k_theta, P.Ju, P.Jl
    np.testing.assert_array_equal(A, [[0, 1, -1], [-kt / Ju, -P.bup / Ju, 0], [kt / Jl, 0, 0]])
    np.testing.assert_array_equal(B.ravel(), [0, P.km / Ju, 0])
    np.testing.assert_array_equal(G.ravel(), [0, 0, 1 / Jl])
    np.testing.assert_array_equal(C, [[1, 0, 0]])
    np.testing.assert_array_equal(H, [[0, 0, 1]])
    At = lure_matrices(P, M).A
    assert At[2, 2] == pytest.approx(-M / Jl)  # A~ = A - m G H
    np.testing.assert_array_equal(At[:2], A[:2])
    # the Lur'e form reproduces (12) for x3 != 0
    x = np.array([0.7, 2.0, 1.5])
    u = 2.0
    xdot = A @ x + B.ravel() * u - G.ravel() * friction_torque(x[2])
    xdot_t = At @ x + B.ravel() * u - G.ravel() * transformed_friction(x[2], P, M)
    np.testing.assert_allclose(xdot, xdot_t, rtol=1e-14)


def test_friction_exports_write_the_law_once() -> None:
    """The coefficients exported for the steppers reproduce the printed law (13)."""
    from rotor_gym import (
        slip_branch,
        stribeck_coefficients,
        stribeck_magnitude,
        stribeck_magnitude_slope,
    )

    w = np.array([-7.0, -1.3, -1e-3, 1e-9, 0.5, 3.5, 12.0])
    expected = [tfl_slip(v, math.copysign(1.0, v), TABLE_I) for v in w]
    mag = stribeck_magnitude(w, P)
    np.testing.assert_allclose(mag * np.sign(w) + P.bl * w, expected, rtol=1e-12, atol=1e-15)
    c = stribeck_coefficients(P)
    for v, e in zip(w, expected, strict=True):
        s = math.copysign(1.0, v)
        assert c.slip_torque(v, s) == pytest.approx(e, rel=1e-12, abs=1e-15)
        assert c.magnitude(v) == pytest.approx(float(stribeck_magnitude(v, P)), rel=1e-15)
        b = slip_branch(P, s, P.Jl)
        tb = b.g0 + b.g1 * math.tanh(b.c1 * s * v) + b.g2 * math.tanh(b.c2 * s * v) + b.gb * v
        assert tb * P.Jl == pytest.approx(e, rel=1e-12, abs=1e-15)
    # the magnitude slope is the derivative in |v| (central difference)
    v, h = np.array([0.3, 1.34, 5.0]), 1e-6
    fd = (stribeck_magnitude(v + h, P) - stribeck_magnitude(v - h, P)) / (2 * h)
    np.testing.assert_allclose(stribeck_magnitude_slope(v, P), fd, rtol=1e-7, atol=1e-9)
    with pytest.raises(ValueError, match="slip direction"):
        slip_branch(P, 0.0)


# ------------------------------------------------------------- the exact minimum slope
def test_min_slope_steep_stribeck_is_exact() -> None:
    """w2 = 1e3 gave -109.8 and w2 = 1e4 gave -131 (coarse grid); the infimum is the limit
    at 0+, T1 w1/2 + T2 w2/2 + bl."""
    for w2 in (1e3, 1e4):
        q = P.replace(w2=w2)
        r = stribeck_min_slope(q)
        exact = 0.5 * (q.T1 * q.w1 + q.T2 * q.w2) + q.bl
        assert r.slope == pytest.approx(exact, rel=1e-12) and r.omega == 0.0
        with pytest.raises(ValueError, match="monotone"):
            loop_transform(q, 0.5 * (exact + (-109.8 if w2 == 1e3 else -131.0)))
    assert loop_transform(P) == pytest.approx(-0.0208613784805, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(1e-3, 0.3),
    st.floats(-0.3, -1e-3),
    st.floats(1e-2, 1e4),
    st.floats(1e-2, 1e4),
    st.floats(0.0, 0.1),
    st.booleans(),
)
def test_min_slope_matches_dense_grid(
    t1: float, t2: float, w1: float, w2: float, bl: float, swap: bool
) -> None:
    """Against a dense log grid (plus a fine grid around the returned point): never above
    the grid minimum, and attained to 1e-9 relative."""
    if swap:
        t1, t2 = -t1, -t2
    q = P.replace(T1=t1, T2=t2, w1=w1, w2=w2, bl=bl)
    r = stribeck_min_slope(q)
    lo = 1e-9 / max(w1, w2)
    grid = np.geomspace(lo, 200.0 / min(w1, w2), 200_001)
    if math.isfinite(r.omega) and r.omega > 0.0:
        grid = np.concatenate([grid, r.omega * (1.0 + np.linspace(-1e-3, 1e-3, 2001))])
    s = np.asarray(friction_slope(grid, q))
    scale = abs(r.slope) + 1e-12
    assert r.slope <= s.min() + 1e-9 * scale
    # attained: the grid gets within 1e-9 relative (limits at 0+ / inf included)
    near = min(s.min(), float(friction_slope(lo, q)), bl)
    assert near - r.slope <= 1e-9 * scale


def test_params_refuse_only_what_cannot_be_finite() -> None:
    """Stiff parameter sets are integrated with shorter steps; only beyond the
    stiffness bound (or absurd magnitudes) the constructor refuses, naming the fields."""
    from rotor_gym.params import STIFFNESS_MAX

    assert P.stiffness == pytest.approx(8.9, abs=0.05)
    RotorParams(Ju=0.007)  # stiff, accepted: the steppers shorten their steps
    RotorParams(bup=1e4)
    with pytest.raises(ValueError, match=r"bup\)/Ju.*1e\+05|bup\)/Ju"):
        RotorParams(Ju=1e-6)
    with pytest.raises(ValueError, match="Jl"):
        RotorParams(Jl=1e-6)
    assert RotorParams(Ju=1e-3).stiffness < STIFFNESS_MAX
    with pytest.raises(ValueError, match=r"km.*magnitude"):
        RotorParams(km=1e300)
    for bad in (True, "0.5", 1 + 0j, {"v": 1}):
        with pytest.raises(ValueError, match="Ju"):
            RotorParams(Ju=bad)  # type: ignore[arg-type]
