"""Figures of evaluation results (matplotlib, Agg canvas: no display, no pyplot state).

The functions take any object with the attributes of the harness results
(:class:`agents.evaluation.ScenarioResult`, :class:`agents.evaluation.EvaluationResult`),
named here as the protocols :class:`RecordedScenario` and :class:`RecordedSuite`, so
this module does not import the harness: ``agents.evaluation`` imports it (on demand,
for ``EvaluationResult.save``), never the other way round.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from agents.io import atomic_path
from agents.scenarios import Scenario, selection_label
from rotor_gym.extras import requires_extra

with requires_extra("plotting (agents.plotting)"):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

__all__ = [
    "RecordedScenario",
    "RecordedSuite",
    "RecordedTrajectory",
    "plot_overview",
    "plot_scenario",
    "plot_stick_slip_suppression",
    "save_figure",
]


class RecordedTrajectory(Protocol):
    """A sampled episode (:class:`agents.evaluation.Trajectory`)."""

    @property
    def t(self) -> NDArray[np.float64]:
        """Sample times [s], ``N + 1``."""

    @property
    def x(self) -> NDArray[np.float64]:
        """True states at ``t``, ``(N + 1, 3)``."""

    @property
    def x_hat(self) -> NDArray[np.float64] | None:
        """Estimates at ``t`` (``None`` without an observer)."""

    @property
    def u(self) -> NDArray[np.float64]:
        """Voltage of each step [V], ``N``."""


class RecordedScenario(Protocol):
    """One scenario's result (:class:`agents.evaluation.ScenarioResult`)."""

    @property
    def scenario(self) -> Scenario:
        """The scenario run."""

    @property
    def metrics(self) -> Mapping[str, float]:
        """Its metrics (``stuck_fraction``, ``tracking_rms``, ``peak_to_peak``, ...)."""

    @property
    def trajectory(self) -> RecordedTrajectory | None:
        """The trajectory, if recorded."""


class RecordedSuite(Protocol):
    """A suite's results (:class:`agents.evaluation.EvaluationResult`)."""

    @property
    def policy(self) -> str:
        """Policy name."""

    @property
    def suite(self) -> str:
        """Suite name."""

    @property
    def results(self) -> Sequence[RecordedScenario]:
        """One result per scenario."""


def save_figure(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Render ``fig`` to PNG at ``path`` atomically."""
    FigureCanvasAgg(fig)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return Path(path)


def plot_scenario(result: RecordedScenario, policy: str = "") -> Figure:
    """Speeds (``x3``, its estimate, the set-point), voltage and estimation error."""
    tr = result.trajectory
    if tr is None:
        raise ValueError("the result has no trajectory (evaluate with record=True)")
    sc = result.scenario
    rows = 3 if tr.x_hat is not None else 2
    fig = Figure(figsize=(8, 2.2 * rows + 0.6), layout="constrained")
    axs = fig.subplots(rows, 1, sharex=True)
    ax = axs[0]
    ax.plot(tr.t, tr.x[:, 2], label="x3 (lower disc)", lw=1.2)
    ax.plot(tr.t, tr.x[:, 1], label="x2 (upper disc)", lw=0.8, alpha=0.7)
    if tr.x_hat is not None:
        ax.plot(tr.t, tr.x_hat[:, 2], "--", label="x̂3 (estimate)", lw=1.0)
    ax.axhline(sc.omega_ref, color="k", lw=0.8, ls=":", label="omega_ref")
    ax.axvspan(sc.t_transient, tr.t[-1], color="0.9", zorder=-1)
    ax.set_ylabel("speed [rad/s]")
    ax.legend(loc="upper right", fontsize=7, ncol=2)
    m = result.metrics
    ax.set_title(
        f"{policy} — {sc.name}: stuck {100 * m['stuck_fraction']:.1f}%, "
        f"RMS {m['tracking_rms']:.3g} rad/s, p2p {m['peak_to_peak']:.3g} rad/s",
        fontsize=9,
    )
    axs[1].step(tr.t[:-1], tr.u, where="post", lw=1.0)
    axs[1].set_ylabel("u [V]")
    if tr.x_hat is not None:
        err = np.linalg.norm(tr.x - tr.x_hat, axis=1)
        axs[2].semilogy(tr.t, np.maximum(err, 1e-16), lw=1.0)
        axs[2].set_ylabel("|x - x̂|")
    axs[-1].set_xlabel("t [s]")
    return fig


def plot_overview(result: RecordedSuite) -> Figure:
    """Grid of ``x3(t)`` against the set-point for every recorded scenario.

    The title names the policy and what ran (:func:`agents.scenarios.selection_label`):
    the suite and which of its scenarios, not the suite alone.
    """
    recs = [r for r in result.results if r.trajectory is not None]
    if not recs:
        raise ValueError("no recorded trajectories to plot")
    cols = min(3, len(recs))
    rows = math.ceil(len(recs) / cols)
    fig = Figure(figsize=(4.2 * cols, 2.4 * rows + 0.5), layout="constrained")
    axs = np.atleast_1d(fig.subplots(rows, cols, sharex=True, squeeze=False)).ravel()
    for ax, r in zip(axs, recs, strict=False):
        tr = r.trajectory
        assert tr is not None
        ax.plot(tr.t, tr.x[:, 2], lw=1.0)
        ax.axhline(r.scenario.omega_ref, color="k", lw=0.8, ls=":")
        ax.set_title(
            f"{r.scenario.name} (stuck {100 * r.metrics['stuck_fraction']:.0f}%)", fontsize=8
        )
    for ax in axs[len(recs) :]:
        ax.set_visible(False)
    ran = selection_label(result.suite, [r.scenario.name for r in result.results])
    fig.suptitle(f"{result.policy} on {ran}: lower-disc speed x3 [rad/s]", fontsize=10)
    return fig


def plot_stick_slip_suppression(
    open_loop: RecordedScenario, controlled: RecordedScenario, controller: str = "LQI on x̂"
) -> Figure:
    """The open loop's stick-slip cycle beside a controller that removes it.

    Top: the lower-disc speed ``x3`` of both runs (stick phases, ``x3 == 0`` exactly,
    shaded) and the set-point. Bottom: the observer's error ``|x - x_hat|`` in both runs
    (log scale). Both results need their trajectories and estimates (an observer in the
    loop, ``record=True``).

    Parameters
    ----------
    open_loop, controlled : RecordedScenario
        The uncontrolled run (e.g. the paper's constant 2 V) and the controlled one.
    controller : str
        Label of the controlled run.

    Returns
    -------
    Figure

    Raises
    ------
    ValueError
        If either result has no trajectory or no estimate.
    """
    runs = []
    for name, r in (("open_loop", open_loop), ("controlled", controlled)):
        tr = r.trajectory
        if tr is None or tr.x_hat is None:
            raise ValueError(f"{name} has no recorded trajectory with an estimate x_hat")
        runs.append(tr)
    ol, cl = runs
    fig = Figure(figsize=(7.2, 4.2), layout="constrained")
    ax, ax_e = fig.subplots(2, 1, sharex=True, height_ratios=(1.6, 1.0))
    u_ol = float(np.median(ol.u))
    ax.fill_between(ol.t, 0.0, 1.0, where=ol.x[:, 2] == 0.0, color="tab:red", alpha=0.12,
                    lw=0, transform=ax.get_xaxis_transform(),
                    label="open loop stuck (x3 = 0 exactly)")  # fmt: skip
    ax.plot(ol.t, ol.x[:, 2], color="tab:red", lw=1.1, label=f"open loop, u = {u_ol:.3g} V")
    ax.plot(cl.t, cl.x[:, 2], color="tab:blue", lw=1.3, label=controller)
    ax.axhline(controlled.scenario.omega_ref, color="k", lw=0.8, ls=":", label="set-point")
    ax.set_ylabel("lower-disc speed x3 [rad/s]", fontsize=8)
    ax.set_ylim(-0.4, 1.3 * max(float(ol.x[:, 2].max()), float(cl.x[:, 2].max())))
    ax.legend(loc="upper left", fontsize=7, ncol=4, framealpha=0.9)
    m_ol, m_cl = open_loop.metrics, controlled.metrics
    ax.set_title(
        f"time stuck over t >= {controlled.scenario.t_transient:g} s: open loop "
        f"{100 * m_ol['stuck_fraction']:.1f} %, {controller} "
        f"{100 * m_cl['stuck_fraction']:.1f} % (tracking RMS {m_cl['tracking_rms']:.2g} rad/s)",
        fontsize=8,
    )
    for tr, color in ((ol, "tab:red"), (cl, "tab:blue")):
        err = np.linalg.norm(tr.x - tr.x_hat, axis=1)  # type: ignore[operator]
        ax_e.semilogy(tr.t, np.maximum(err, 1e-12), color=color, lw=1.0)
    ax_e.set_ylabel("observer error |x - x̂|", fontsize=8)
    ax_e.set_xlabel("t [s]", fontsize=8)
    for a in (ax, ax_e):
        a.tick_params(labelsize=7)
        a.grid(alpha=0.3)
    ax.set_xlim(ol.t[0], ol.t[-1])
    return fig
