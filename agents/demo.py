"""The demo behind ``rotor-gym demo`` (the README's main job), in one call.

:func:`run_demo` shows, on the paper's start (``x(0) = 0``, ``x_hat(0) = (3, 3, 3)``):

1. the open loop at the paper's ``u = 2 V`` stick-slips (the lower disc sticks exactly);
2. the SPR observer converges from the wrong initial estimate, using only ``y = x1``;
3. the LQI baseline on the estimate removes stick-slip at every set-point;
4. a trained RL agent (the shipped one under ``agents/pretrained/``, or ``agent_path``)
   on the same scenarios.

It prints the comparison table and writes ``summary.md``, ``summary.json`` and figures
to ``out_dir``.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from agents.baselines import LQIController
from agents.evaluation import EvaluationResult, compare_table, evaluate
from agents.io import atomic_write_json, atomic_write_text
from agents.plotting import plot_overview, plot_scenario, save_figure
from agents.scenarios import load_suite, make_suite
from rotor_gym import DEFAULT_PARAMS
from rotor_gym.extras import requires_extra

with requires_extra("agents.demo (the demo's figures)"):
    from matplotlib.figure import Figure

__all__ = ["PRETRAINED", "DemoResult", "pretrained_agent_path", "run_demo"]

#: Folder name of the shipped agent inside the ``agents`` package.
PRETRAINED = "pretrained/ppo-observer-integral"


@dataclass(frozen=True, eq=False)
class DemoResult:
    """What :func:`run_demo` measured."""

    open_loop: EvaluationResult
    baseline: EvaluationResult
    agent: EvaluationResult | None
    table: str
    out_dir: Path


def pretrained_agent_path() -> Path | None:
    """Path of the shipped agent folder, or ``None`` if it is not installed."""
    folder = resources.files("agents") / PRETRAINED
    path = Path(str(folder))
    return path if (path / "model.zip").is_file() and (path / "agent.json").is_file() else None


class _PaperVoltage:
    """The paper's experiment: constant ``u = 2 V`` (``a = 2/u_max``), open loop.

    It runs on the observed env (so that the observer's estimate is recorded) but uses
    no observation: ``observes`` says so in the tables.
    """

    observes = "nothing (u = 2 V)"

    def __call__(self, obs: Any) -> np.ndarray:
        return np.array([2.0 / DEFAULT_PARAMS.u_max], dtype=np.float32)


def _observer_figure(res: EvaluationResult) -> Figure:
    r = res.results[0]
    tr = r.trajectory
    assert tr is not None and tr.x_hat is not None
    fig = Figure(figsize=(8, 5), layout="constrained")
    axs = fig.subplots(2, 1, sharex=True)
    for i, lab in enumerate(("x1", "x2", "x3")):
        (line,) = axs[0].plot(tr.t, tr.x[:, i], lw=1.0, label=lab)
        axs[0].plot(tr.t, tr.x_hat[:, i], "--", lw=1.0, color=line.get_color(),
                    label=f"{lab} estimate")  # fmt: skip
    axs[0].set_ylabel("state")
    axs[0].legend(fontsize=7, ncol=3)
    axs[0].set_title("Open loop, u = 2 V: stick-slip (x3 = 0 exactly while stuck) and the "
                     "SPR observer from x_hat(0) = (3, 3, 3)", fontsize=9)  # fmt: skip
    err = np.linalg.norm(tr.x - tr.x_hat, axis=1)
    axs[1].semilogy(tr.t, np.maximum(err, 1e-16), lw=1.0)
    axs[1].set_ylabel("|x - x_hat|")
    axs[1].set_xlabel("t [s]")
    return fig


def run_demo(
    out_dir: str | Path,
    quick: bool = True,
    *,
    agent_path: str | Path | None = None,
    n_jobs: int = 1,
    verbose: bool = True,
    progress: bool | None = None,
) -> DemoResult:
    """Run the open loop, the observer, the baseline and an agent; print and save.

    Parameters
    ----------
    out_dir : path
        Output folder (figures, ``summary.md``, ``summary.json``).
    quick : bool
        Only the five ``paper-*`` scenarios of ``default-v1`` (about half a minute);
        otherwise the whole suite.
    agent_path : path, optional
        A trained agent (run folder, agent folder or zip); default: the shipped one, if
        any.
    n_jobs : int
        Worker processes for the evaluations.
    verbose : bool
        Print the table.
    progress : bool or None
        A bar per evaluation on standard error (:func:`agents.progress.progress`):
        ``None`` (default) only on a terminal, ``True`` always, ``False`` never.

    Returns
    -------
    DemoResult
    """
    from agents.training import load_agent

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    suite = load_suite("default-v1")
    if quick:
        suite = suite.select([n for n in suite.names if n.startswith("paper-")])
    paper = make_suite("paper", [suite["paper-w3.5"]], "the paper's run, u = 2 V")
    open_loop = evaluate(
        _PaperVoltage(), paper, observation="x_hat", name="open loop u = 2 V", progress=progress
    )
    save_figure(_observer_figure(open_loop), out / "open_loop_and_observer.png")
    baseline = evaluate(
        LQIController(), suite, n_jobs=n_jobs, name="LQI on x_hat", progress=progress
    )
    save_figure(plot_overview(baseline), out / "baseline_overview.png")
    save_figure(plot_scenario(baseline["paper-w3.5"], baseline.policy), out / "baseline_w3.5.png")
    results = [open_loop, baseline]
    agent_res = None
    path = Path(agent_path) if agent_path is not None else pretrained_agent_path()
    extra: dict[str, str] = {}
    if path is not None:
        agent = load_agent(path)
        agent_res = evaluate(agent, suite, n_jobs=n_jobs, name=agent.name, progress=progress)
        save_figure(plot_overview(agent_res), out / "agent_overview.png")
        results.append(agent_res)
        steps, wall = agent.meta.get("num_timesteps"), agent.meta.get("train_wall_time_s")
        if steps is not None and wall is not None:
            extra[agent.name] = f"{steps} steps, {wall / 60:.1f} min"
    table = compare_table(results, extra or None)
    r0 = open_loop.results[0].metrics
    lines = [
        f"Open loop (u = 2 V, paper start): stuck {100 * r0['stuck_fraction']:.1f}% of "
        f"t >= 10 s, x3 peak-to-peak {r0['peak_to_peak']:.2f} rad/s.",
        f"Observer from x_hat(0) = (3, 3, 3): |x - x_hat| = "
        f"{r0['final_estimation_error']:.2e} at t = 20 s.",
        f"LQI baseline: {int(baseline.aggregate['n_settled'])}/{len(baseline.results)} "
        "scenarios stick-slip free and settled.",
        "",
        table,
    ]
    text = "\n".join(lines)
    atomic_write_text(out / "summary.md", text + "\n")
    atomic_write_json(out / "summary.json", [r.to_dict() for r in results])
    if verbose:
        print(text)
    return DemoResult(open_loop, baseline, agent_res, table, out)
