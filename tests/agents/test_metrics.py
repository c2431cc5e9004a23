"""Metric functions on constructed trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from agents import metrics


def _t(n: int = 2001, dt: float = 0.01) -> np.ndarray:
    return np.arange(n) * dt


def test_stuck_fraction_counts_exact_zeros_after_transient() -> None:
    t = _t()
    x3 = np.full(t.size, 2.0)
    x3[:1000] = 0.0  # stuck during the transient: ignored
    after = np.flatnonzero(t >= 10.0)
    x3[after[::4]] = 0.0  # every 4th sample after 10 s sticks
    expected = len(after[::4]) / len(after)
    assert metrics.stuck_fraction(t, x3, 10.0) == pytest.approx(expected)
    assert metrics.stuck_fraction(t, np.full(t.size, 1e-300), 10.0) == 0.0  # tiny != stuck


def test_tracking_rms_and_peak_to_peak_of_a_sine() -> None:
    t = _t(20001, 0.001)
    x3 = 3.5 + 0.2 * np.sin(2 * np.pi * t)
    assert metrics.tracking_rms(t, x3, 3.5, 10.0) == pytest.approx(0.2 / np.sqrt(2), rel=1e-3)
    assert metrics.peak_to_peak(t, x3, 10.0) == pytest.approx(0.4, rel=1e-6)
    # a constant offset only
    assert metrics.tracking_rms(t, np.full(t.size, 3.0), 3.5, 0.0) == pytest.approx(0.5)


def test_effort_and_return() -> None:
    u = np.array([3.0, -4.0, 3.0, -4.0])
    assert metrics.effort_rms(u) == pytest.approx(np.sqrt(12.5))
    assert metrics.episode_return([0.5, 0.25, 1.0]) == pytest.approx(1.75)


def test_transient_window_is_inclusive() -> None:
    t = np.array([0.0, 1.0, 2.0])
    assert metrics.after_transient(t, 1.0).tolist() == [False, True, True]


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.arange(3.0), np.zeros(4), 0.0), "same length"),
        ((np.arange(3.0), np.array([0.0, np.nan, 1.0]), 0.0), "finite"),
        ((np.arange(3.0), np.zeros(3), 5.0), "no samples after the transient"),
        ((np.array([0.0, 2.0, 1.0]), np.zeros(3), 0.0), "non-decreasing"),
        ((np.zeros((2, 2)), np.zeros(2), 0.0), "one-dimensional"),
    ],
)
def test_bad_input_raises(args: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        metrics.stuck_fraction(*args)


def test_empty_and_nonfinite_reference() -> None:
    with pytest.raises(ValueError, match="empty"):
        metrics.effort_rms([])
    with pytest.raises(ValueError, match="omega_ref"):
        metrics.tracking_rms([0.0, 1.0], [1.0, 1.0], float("nan"))
    with pytest.raises(ValueError, match="omega_ref must be a real number"):
        metrics.tracking_rms([0.0, 1.0], [1.0, 1.0], "3.5")
    with pytest.raises(ValueError, match="t_transient must be finite"):
        metrics.stuck_fraction([0.0, 1.0], [1.0, 1.0], float("inf"))
