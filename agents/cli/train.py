"""``rotor-gym train``: train a Stable-Baselines3 agent on a rotor env; resumable.

The hyperparameters come from the shipped file of the algorithm
(agents/hyperparams/<algo>.yml, one entry per env id); -p overrides single entries and
--hyperparams reads another file. Ctrl-C saves a checkpoint and exits with status 130;
--resume continues from it. Training stops early once the agent matches the LQI
controller on the validation suite (parity-v1; --no-stop trains the whole budget). One
process at a time trains into a run folder (a second one stops at once, naming the
first). The final agent, <out>/final, loads with 'rotor-gym evaluate --load <out>' or
agents.load_agent. Needs the [agents] extra.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from agents.cli._common import CommandError, describe, positive_int

#: agents.zoo.CONFIGURED_ALGOS (the algorithms with a shipped configuration), repeated so
#: that loading this module imports nothing (a test keeps them equal)
ALGOS = ("ppo", "sac")
HELP = "train a Stable-Baselines3 agent (PPO, SAC) with the shipped hyperparameters"
DESCRIPTION = describe(__doc__)
EPILOG = """examples:
  rotor-gym train --out runs/ppo
  rotor-gym train --out runs/ppo --resume        # continue after Ctrl-C
  rotor-gym train --out runs/ppo-enc --measurement encoders
  rotor-gym train --algo ppo --env RotorFrictionObservedTracking-v0 \\
      --out runs/ppo-obs
  rotor-gym train --algo sac --env RotorFrictionState-v0 -n 20000 \\
      --out runs/sac-state -p learning_rate:0.0005 -p batch_size:128
"""


def hyperparameter_override(text: str) -> tuple[str, Any]:
    """argparse type of ``-p KEY:VALUE`` (VALUE parsed as YAML)."""
    if ":" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY:VALUE, got {text!r}")
    from rotor_gym.extras import MissingExtraError, requires_extra

    try:
        with requires_extra("rotor-gym train"):
            import yaml
    except MissingExtraError as exc:  # argparse reports it as an error of -p
        raise argparse.ArgumentTypeError(str(exc)) from exc

    key, value = text.split(":", 1)
    return key.strip(), yaml.safe_load(value)


def add_override_argument(parser: argparse.ArgumentParser, help: str) -> None:
    """Add the repeatable ``-p/--param KEY:VALUE`` option (a list of ``(key, value)``)."""
    parser.add_argument(
        "-p",
        "--param",
        type=hyperparameter_override,
        action="append",
        default=[],
        metavar="KEY:VALUE",
        help=help,
    )


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``train``."""
    from agents.envs import POLICY_ENVS

    p.add_argument("--algo", choices=ALGOS, default="ppo", help="algorithm")
    p.add_argument(
        "--env",
        default="RotorFrictionObservedIntegral-v0",
        metavar="ID",
        help=f"what the agent observes, a policy env id: {', '.join(POLICY_ENVS)}",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="run folder")
    p.add_argument(
        "-n",
        "--n-timesteps",
        type=positive_int,
        default=None,
        metavar="STEPS",
        help="total env steps (default: the hyperparameter file's; with --resume, the run's own)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument(
        "--measurement",
        choices=("y", "encoders"),
        default="y",
        help="what the observer behind the agent's estimate measures: y (the twist angle, "
        "the SPR observer) or encoders (both disc angles, the encoder observer); the agent "
        "is evaluated on the same observer",
    )
    p.add_argument(
        "--resume", action="store_true", help="continue from the last checkpoint in --out"
    )
    add_override_argument(p, "override a hyperparameter (VALUE is YAML); repeatable")
    p.add_argument(
        "--hyperparams",
        type=Path,
        default=None,
        metavar="FILE",
        help="another hyperparameter YAML file",
    )
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (there is none anyway when the output is not a terminal)",
    )
    p.add_argument(
        "--no-eval",
        action="store_true",
        help="no periodic evaluation on the hyperparameter file's suite (smoke-v1)",
    )
    p.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs")
    p.add_argument(
        "--no-stop",
        action="store_true",
        help="train the whole budget instead of stopping at parity with the LQI controller",
    )
    p.add_argument(
        "-v",
        "--verbose",
        type=int,
        default=0,
        metavar="LEVEL",
        help="Stable-Baselines3 log level: 0 quiet, 1 training statistics, 2 debug",
    )


def run(args: argparse.Namespace) -> int:
    """Run ``train``; returns the exit status."""
    from agents.locks import check_free

    check_free(args.out)  # another process trains there: say so, not "use --resume"
    if (args.out / "config.json").exists() and not args.resume:
        raise CommandError(
            f"{args.out} already holds a run (config.json): continue it with --resume, "
            "or choose another --out"
        )
    from agents.progress import is_terminal
    from agents.training import train

    overrides = dict(args.param)
    if args.measurement == "encoders":
        if "observer_kwargs" in overrides:
            raise CommandError(
                "--measurement encoders sets observer_kwargs; leave out -p observer_kwargs"
            )
        overrides["observer_kwargs"] = {"estimator": "encoder"}

    # SB3's bar (tqdm with rich) draws on stdout: only when both streams are terminals
    bar = not args.no_progress and is_terminal(sys.stderr) and is_terminal(sys.stdout)
    try:
        result = train(
            args.algo, args.env, args.out, seed=args.seed, n_timesteps=args.n_timesteps,
            overrides=overrides, hyperparams_path=args.hyperparams,
            resume=args.resume, progress_bar=bar,
            tensorboard=not args.no_tensorboard, evaluate_during_training=not args.no_eval,
            stop_at_parity=not args.no_stop, verbose=args.verbose,
        )  # fmt: skip
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: checkpoint saved in {args.out}/checkpoints; continue with --resume",
            file=sys.stderr,
        )
        return 130
    resumed = "" if result.resumed_from is None else f" (resumed from step {result.resumed_from})"
    print(
        f"trained {result.num_timesteps} steps in {result.wall_time:.1f} s{resumed}; "
        f"final agent: {result.final_model}"
    )
    print(parity_summary(result.parity))
    return 0


def parity_summary(record: dict[str, Any] | None) -> str:
    """One line on the stop-at-parity check of a run (its ``parity.json``)."""
    if record is None:
        return "parity check: off (no parity_suite in the configuration, or --no-stop)"
    target = record["target"]
    where = f"{target['suite']} (LQI mean RMS {target['lqi_rms']:.4g} rad/s x {target['ratio']:g})"
    reached = record.get("reached")
    if reached is not None:
        return (
            f"parity with the LQI on {where} at step {reached['step']}, "
            f"{reached['elapsed']:.1f} s of training"
        )
    history = record.get("history") or []
    if not history:
        return f"parity with the LQI on {where}: not evaluated (budget below parity_freq)"
    best = min(history, key=lambda h: h["tracking_rms"])
    return (
        f"parity with the LQI on {where}: not reached in {len(history)} evaluations "
        f"(best mean RMS {best['tracking_rms'] / target['lqi_rms']:.2f} x LQI, "
        f"{int(best['n_stick_slip_free'])}/{int(best['n_scenarios'])} stick-slip free)"
    )
