#!/usr/bin/env python
"""RL observer ablation: PPO on each estimator x seeds, evaluated on default-v1.

Trains the same PPO configuration (``agents/hyperparams/ppo.yml``) with each estimator
of :data:`agents.rl_ablation.RL_ESTIMATORS` in the loop (SPR, Luenberger, encoder
differentiation, EKF, encoder observer, true state, raw ``y`` frame stack), evaluates
every final agent on the suite with its own estimator, and writes ``results.md`` (mean ±
std over seeds of stuck %, RMS, return and training wall time per estimator) and
``results.json`` to ``--out``. Rerunning the same command resumes: finished runs are
kept, interrupted ones continue from their last checkpoint.

Examples
--------
    python scripts/rl_ablation.py --out runs/rl-ablation               # full budget
    python scripts/rl_ablation.py --out runs/rl-tiny -n 2048 --seeds 0 \\
        -p n_steps:256 -p batch_size:256 -p n_epochs:2           # smoke test
    python scripts/rl_ablation.py --out runs/rl-ablation --backend ray --jobs 8 \\
        --ray-address auto --ray-runtime-env '{"pip": ["rotor-gym[agents]"]}'
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.cli.train import add_override_argument


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    from agents.locks import FolderInUseError
    from agents.rl_ablation import RL_ESTIMATORS, run_rl_ablation

    parser = argparse.ArgumentParser(
        description=(__doc__ or "").split("\n\n")[0],
        epilog="Examples:\n" + (__doc__ or "").split("--------\n", 1)[-1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--estimators",
        nargs="+",
        default=list(RL_ESTIMATORS),
        choices=list(RL_ESTIMATORS),
        help="estimators (default: all)",
    )
    parser.add_argument(
        "--seeds",
        nargs="+",
        type=int,
        default=[0, 1, 2],
        help="seeds per estimator (default: 0 1 2)",
    )
    parser.add_argument(
        "-n",
        "--n-timesteps",
        type=int,
        default=None,
        help="training steps per run (default: from ppo.yml)",
    )
    parser.add_argument(
        "--suite", default="default-v1", help="evaluation suite (default: %(default)s)"
    )
    add_override_argument(parser, "PPO/env override for every run (YAML value)")
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="where the runs go (default: %(default)s)",
    )
    parser.add_argument("--jobs", type=int, default=1, help="runs at once (default: 1)")
    parser.add_argument(
        "--ray-address", default=None, help="Ray cluster address (default: local Ray)"
    )
    parser.add_argument(
        "--ray-num-cpus", type=float, default=1.0, help="CPUs per run (default: 1)"
    )
    parser.add_argument(
        "--ray-max-retries",
        type=int,
        default=3,
        help="retries of a run whose worker died (default: 3)",
    )
    parser.add_argument(
        "--ray-runtime-env",
        type=json.loads,
        default=None,
        help="Ray runtime_env of every run, as JSON",
    )
    args = parser.parse_args(argv)  # fmt: skip
    ray_options = None
    try:
        if args.backend == "ray":
            from agents.ablation.backends import RayOptions

            ray_options = RayOptions(
                address=args.ray_address, num_cpus=args.ray_num_cpus,
                max_retries=args.ray_max_retries, runtime_env=args.ray_runtime_env,
            )  # fmt: skip

        def progress(r: dict[str, Any]) -> None:
            a = r["aggregate"]
            print(
                f"{r['spec']['estimator']:>10} seed {r['spec']['seed']}: "
                f"{r['num_timesteps']} steps in {r['train_wall_s']:.0f} s, stuck "
                f"{100 * a['stuck_fraction']:.1f} %, RMS {a['tracking_rms']:.4f}, "
                f"return {a['episode_return']:.1f}",
                flush=True,
            )

        result = run_rl_ablation(
            args.out, estimators=args.estimators, seeds=args.seeds,
            n_timesteps=args.n_timesteps, suite=args.suite, overrides=dict(args.param),
            backend=args.backend, jobs=args.jobs, ray_options=ray_options, progress=progress,
        )  # fmt: skip
    except (ValueError, FolderInUseError) as exc:
        parser.error(str(exc))
    print(result.markdown())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
