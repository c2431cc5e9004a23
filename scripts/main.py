"""The main job: the paper's story on the embedded defaults.

1. Open loop, u = 2 V from x(0) = 0: the rotor stick-slips (exact simulation, checked
   against the DOP853 reference).
2. The SPR observer (LMI gains) converges from the paper's wrong estimate (3, 3, 3).
3. The LQI baseline on the estimate removes stick-slip at every set-point.
4. The shipped PPO agent on the same scenarios.

Prints the metrics table and writes figures, ``summary.md`` and ``summary.json`` to
``--out`` (default ``results/main``). ``--full`` evaluates the whole ``default-v1`` suite.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from agents.story import run_story
from rotor_gym import RotorParams
from rotor_gym.simulation import simulate, simulate_reference


def open_loop(out: Path, params: RotorParams) -> dict[str, float]:
    dt, n = 0.01, 2000
    u = np.full(n, 2.0)
    X = simulate(np.zeros(3), u, dt, params)
    R = simulate_reference(np.zeros(3), u, dt, params)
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
    fig, ax = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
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
    fig.savefig(out / "open_loop.png", dpi=120)
    plt.close(fig)
    return summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/main"))
    ap.add_argument("--full", action="store_true", help="whole default-v1 suite (slower)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    params = RotorParams()

    ol = open_loop(args.out, params)
    print("== Open loop, u = 2 V, x(0) = 0 (the paper's experiment), exact simulation ==")
    for k, v in ol.items():
        print(f"  {k:34s} {v:.4g}")
    (args.out / "open_loop.json").write_text(json.dumps(ol, indent=2))
    print("\n== Observer, baseline and agent on the harness scenarios ==")
    run_story(args.out, quick=not args.full, n_jobs=args.jobs)
    print(f"\nfigures, summary.md and summary.json written to {args.out}/")


if __name__ == "__main__":
    main()
