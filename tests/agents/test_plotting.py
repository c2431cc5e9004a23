"""agents.plotting: the README's figure (plot_stick_slip_suppression) and its script."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from agents.plotting import plot_stick_slip_suppression, save_figure
from agents.scenarios import Scenario

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class _Trajectory:
    t: np.ndarray
    x: np.ndarray
    x_hat: np.ndarray | None
    u: np.ndarray


@dataclass(frozen=True)
class _Result:
    scenario: Scenario
    metrics: dict[str, float]
    trajectory: _Trajectory | None


def _result(u: float, stuck: bool, x_hat: bool = True) -> _Result:
    t = np.arange(201) * 0.1
    x = np.zeros((201, 3))
    x[:, 2] = 0.0 if stuck else 3.5 * (1 - np.exp(-t))
    est = x + np.exp(-t)[:, None] if x_hat else None
    tr = _Trajectory(t, x, est, np.full(200, u))
    metrics = {"stuck_fraction": 1.0 if stuck else 0.0, "tracking_rms": 0.01}
    return _Result(Scenario(name="paper-w3.5", omega_ref=3.5), metrics, tr)


def test_stick_slip_figure_renders(tmp_path: Path) -> None:
    fig = plot_stick_slip_suppression(_result(2.0, True), _result(2.4, False), "LQI")
    ax, ax_e = fig.axes
    assert ax_e.get_yscale() == "log"
    labels = [line.get_label() for line in ax.get_lines()]
    assert "LQI" in labels and "open loop, u = 2 V" in labels
    assert "open loop 100.0 %, LQI 0.0 %" in ax.get_title()
    path = save_figure(fig, tmp_path / "f.png", dpi=50)
    assert path.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("which", ["open_loop", "controlled"])
def test_stick_slip_figure_needs_trajectories_with_estimates(which: str) -> None:
    bad = _result(2.0, True, x_hat=False)
    good = _result(2.0, False)
    args = (bad, good) if which == "open_loop" else (good, bad)
    with pytest.raises(ValueError, match=f"{which} has no recorded trajectory"):
        plot_stick_slip_suppression(*args)
    none = _Result(good.scenario, good.metrics, None)
    with pytest.raises(ValueError, match="no recorded trajectory"):
        plot_stick_slip_suppression(none, good)


@pytest.mark.slow  # two 20 s scenarios with the observer in the loop (~10 s)
def test_make_figures_writes_the_readme_figure(tmp_path: Path) -> None:
    """scripts/make_figures.py regenerates the tracked figure: same size and pixels."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "make_figures.py"), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == 0, proc.stderr
    new = tmp_path / "stick_slip_lqi.png"
    old = ROOT / "docs" / "figures" / "stick_slip_lqi.png"
    from matplotlib.image import imread

    a, b = imread(new), imread(old)
    assert a.shape == b.shape
    assert np.mean(np.abs(a - b)) < 0.01  # fonts may render differently elsewhere
