"""``rotor-gym demo``: the paper's story in one command, on the default parameters.

1. Open loop at u = 2 V from rest: the lower disc stick-slips (exact simulation,
   checked against a high-accuracy reference).
2. The SPR observer, which measures only the twist angle y = x1, converges from the
   paper's wrong initial estimate (3, 3, 3).
3. The LQI controller on that estimate removes stick-slip at every set-point.
4. The shipped PPO agent (or your own, with --agent) on the same scenarios.

Prints the results and writes figures, summary.md and summary.json to --out. Runs the
five paper-* scenarios of the default-v1 suite (--full: all of them). Needs the [agents]
and [plots] extras.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from agents.cli._common import describe, positive_int
from rotor_gym import RotorParams

HELP = "the paper's story: open loop, observer, LQI controller, shipped PPO agent"
DESCRIPTION = describe(__doc__)
EPILOG = """examples:
  rotor-gym demo                     # the paper-* scenarios, into results/main/
  rotor-gym demo --full --jobs 2     # the whole default-v1 suite
  rotor-gym demo --out /tmp/story --agent runs/ppo-obs   # your own agent
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``demo``."""
    p.add_argument(
        "--out", type=Path, default=Path("results/main"), metavar="DIR", help="output folder"
    )
    p.add_argument(
        "--full",
        action="store_true",
        help="run the whole default-v1 suite, not only its five paper-* scenarios",
    )
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=min(2, os.cpu_count() or 1),
        metavar="N",
        help="worker processes for the evaluations",
    )
    p.add_argument(
        "--agent",
        type=Path,
        default=None,
        metavar="AGENT",
        help="a trained agent to show instead of the shipped one: a run folder, an agent "
        "folder or a model.zip",
    )


def open_loop(out: Path, params: RotorParams) -> dict[str, float]:
    """The paper's open-loop experiment (u = 2 V, x(0) = 0, 20 s): stick-slip figures.

    Writes ``open_loop.png`` to ``out``; returns the stuck fraction after 10 s, the
    stick-slip period, the x3 range and the largest state error against the DOP853
    reference.
    """
    from agents.plotting import save_figure
    from agents.progress import progress
    from rotor_gym.extras import requires_extra
    from rotor_gym.simulation import simulate, simulate_reference

    with requires_extra("rotor-gym demo"):
        from matplotlib.figure import Figure

    dt, n = 0.01, 2000
    u = np.full(n, 2.0)
    with progress(2, "open loop: exact run, then the reference", unit="run") as bar:
        X = simulate(np.zeros(3), u, dt, params)
        bar.update()
        R = simulate_reference(np.zeros(3), u, dt, params)
        bar.update()
    t = np.arange(n + 1) * dt
    tail = slice(1000, None)  # t >= 10 s
    stuck = X[tail, 2] == 0.0
    starts = np.flatnonzero(np.diff(stuck.astype(int)) == 1)  # slip -> stick instants
    period = float(np.mean(np.diff(t[tail][starts]))) if starts.size >= 2 else float("nan")
    summary = {
        "stuck_fraction_after_10s": float(stuck.mean()),
        "stick_slip_period_s": period,
        "x3_max_rad_s": float(X[tail, 2].max()),
        "x3_min_rad_s": float(X[tail, 2].min()),
        "max_state_error_vs_reference": float(np.abs(X - R).max()),
    }
    fig = Figure(figsize=(8, 6.5))
    ax = fig.subplots(3, 1, sharex=True)
    for i, (lab, unit) in enumerate(
        [("x1 twist", "rad"), ("x2 upper speed", "rad/s"), ("x3 lower speed", "rad/s")]
    ):
        ax[i].plot(t, X[:, i], lw=1.2)
        ax[i].set_ylabel(f"{lab} [{unit}]")
        ax[i].grid(alpha=0.3)
    ax[2].fill_between(t, 0, X[:, 2].max(), where=X[:, 2] == 0.0, color="r", alpha=0.12,
                       label="stick (x3 = 0 exactly)")  # fmt: skip
    ax[2].legend(loc="upper right")
    ax[2].set_xlabel("t [s]")
    fig.suptitle("Open loop, u = 2 V, x(0) = 0: stick-slip limit cycle")
    fig.tight_layout()
    save_figure(fig, out / "open_loop.png", dpi=120)
    return summary


def run(args: argparse.Namespace) -> int:
    """Run ``demo``; returns the exit status."""
    from rotor_gym.extras import require

    require("rotor-gym demo", "matplotlib", "torch", "stable_baselines3")
    from agents.demo import run_demo

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    ol = open_loop(out, RotorParams())
    print("== Open loop, u = 2 V, x(0) = 0 (the paper's experiment), exact simulation ==")
    for k, v in ol.items():
        print(f"  {k:34s} {v:.4g}")
    (out / "open_loop.json").write_text(json.dumps(ol, indent=2))
    print("\n== Observer, baseline and agent on the harness scenarios ==", flush=True)
    run_demo(out, quick=not args.full, n_jobs=args.jobs, agent_path=args.agent, progress=None)
    print(f"\nfigures, summary.md and summary.json written to {out}/")
    return 0
