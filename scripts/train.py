#!/usr/bin/env python
"""Train an SB3 agent on RotorFriction-v0 (hyperparameters from agents/hyperparams/).

Examples
--------
    python scripts/train.py --algo ppo --env RotorFriction-v0-observer --out runs/ppo-obs
    python scripts/train.py --algo ppo --env RotorFriction-v0-observer --out runs/ppo-obs \
        --resume                      # after Ctrl-C / kill: continue from the checkpoint
    python scripts/train.py --algo sac --env RotorFriction-v0-state -n 20000 \
        --out runs/sac-state -p learning_rate:0.0005 -p batch_size:128

Ctrl-C saves a checkpoint and exits with status 130; ``--resume`` continues the run.
The final agent (``<out>/final``) is loadable with ``scripts/evaluate.py --load <out>``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import yaml


def _parse_override(text: str) -> tuple[str, Any]:
    if ":" not in text:
        raise argparse.ArgumentTypeError(f"expected key:value, got {text!r}")
    key, value = text.split(":", 1)
    return key.strip(), yaml.safe_load(value)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    from agents.envs import VARIANTS, env_key
    from agents.training import ALGOS, train

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algo", choices=ALGOS, default="ppo")
    parser.add_argument(
        "--env",
        default=env_key("observer"),
        help=f"env key, one of {[env_key(v) for v in VARIANTS]}",
    )
    parser.add_argument("--out", type=Path, required=True, help="run folder")
    parser.add_argument(
        "-n",
        "--n-timesteps",
        type=int,
        default=None,
        help="total env steps (default: from the hyperparameter file)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--resume", action="store_true", help="continue from the last checkpoint in --out"
    )
    parser.add_argument(
        "-p",
        "--param",
        type=_parse_override,
        action="append",
        default=[],
        metavar="KEY:VALUE",
        help="override a hyperparameter (YAML value)",
    )
    parser.add_argument(
        "--hyperparams", type=Path, default=None, help="another hyperparameter YAML file"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-eval", action="store_true", help="no periodic evaluation")
    parser.add_argument("--no-tensorboard", action="store_true")
    parser.add_argument("-v", "--verbose", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        result = train(
            args.algo, args.env, args.out, seed=args.seed, n_timesteps=args.n_timesteps,
            overrides=dict(args.param), hyperparams_path=args.hyperparams,
            resume=args.resume, progress_bar=not args.no_progress,
            tensorboard=not args.no_tensorboard, evaluate_during_training=not args.no_eval,
            verbose=args.verbose,
        )  # fmt: skip
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: checkpoint saved in {args.out}/checkpoints; continue with --resume",
            file=sys.stderr,
        )
        return 130
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(
        f"trained {result.num_timesteps} steps in {result.wall_time:.1f} s "
        f"(resumed from {result.resumed_from}); final agent: {result.final_model}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
