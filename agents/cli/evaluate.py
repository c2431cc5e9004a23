"""``rotor-gym evaluate``: controllers and trained agents on a versioned scenario suite.

Each policy runs every scenario of the suite (default-v1: the paper's set-points from
rest, random starts, friction and drive mismatch, measurement noise, encoder
quantization) and is scored after the transient on the time stuck, the tracking error,
the speed ripple and the voltage. Prints a table per policy and one comparing them;
writes <out>/<policy>/results.json, results.md and figures, and <out>/summary.md and
summary.json. The built-in controllers need only the core install (figures need the
[plots] extra); --load needs the [agents] extra.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

from agents.cli._common import (
    CommandError,
    add_deprecated_alias,
    describe,
    positive_int,
    print_table,
)

HELP = "score controllers and trained agents on a scenario suite"
DESCRIPTION = describe(__doc__)
EPILOG = """examples:
  rotor-gym evaluate --policy open-loop --policy lqi --out runs/eval
  rotor-gym evaluate --load runs/ppo-obs --policy lqi --out runs/eval --jobs 2
  rotor-gym evaluate --policy lqi --sweep setpoint --out runs/sweeps
  rotor-gym evaluate --policy lqi --measurement encoders --out runs/eval-enc
  rotor-gym evaluate --suite mismatch-v1 --policy lqi --policy lqi-encoders \\
      --policy lqi-numdiff --load ppo-observer-integral --jobs 2 --no-plots \\
      --out runs/mismatch-v1
"""


def _builtin(name: str) -> tuple[Any, str, dict[str, Any]]:
    from agents.baselines import builtin_policy

    return builtin_policy(name)


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", label).strip("-").lower()


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``evaluate``."""
    from agents.baselines import BUILTIN_POLICIES
    from agents.envs.ids import ALIASES
    from agents.scenarios import list_suites
    from agents.sweeps import SWEEPS

    p.add_argument(
        "--policy",
        action="append",
        default=[],
        choices=BUILTIN_POLICIES,
        metavar="NAME",
        help="a built-in controller: open-loop (constant voltage), lqi (LQI on the SPR "
        "observer's estimate), lqi-encoders (LQI on the encoder observer's estimate), "
        "lqi-numdiff (LQI on differentiated encoder angles) or lqi-state (LQI on the true "
        "state, a bound); repeatable",
    )
    p.add_argument(
        "--load",
        action="append",
        default=[],
        type=Path,
        metavar="AGENT",
        help="a trained agent: a shipped name (ppo-observer-integral, ...), a run folder of "
        "'rotor-gym train', an agent folder, a model.zip, an RL-Zoo run folder or any SB3 "
        "zip; repeatable",
    )
    p.add_argument(
        "--variant",
        default=None,
        metavar="ID",
        help="what a --load agent observes where its files do not say (a bare SB3 zip): a "
        f"policy env id or alias ({', '.join(ALIASES)}); checked against the files where "
        "they do",
    )
    p.add_argument(
        "--suite",
        action="append",
        default=None,
        metavar="NAME|FILE",
        help=f"a shipped suite ({', '.join(list_suites())}) or a suite JSON file (default "
        "default-v1; with --leaderboard, default-v1 and mismatch-v1; repeatable with "
        "--leaderboard)",
    )
    p.add_argument(
        "--scenarios",
        nargs="*",
        default=None,
        metavar="NAME",
        help="run only these scenarios of the suite (default: all)",
    )
    p.add_argument(
        "--sweep",
        choices=sorted(SWEEPS),
        default=None,
        metavar="NAME",
        help=f"run a parameter sweep instead of the suite: {', '.join(sorted(SWEEPS))}",
    )
    p.add_argument(
        "--leaderboard",
        action="store_true",
        help="score every shipped agent and every built-in policy and write "
        "leaderboard.md and leaderboard.json into --out (the project's docs/leaderboard.md "
        "is this page)",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--jobs", type=positive_int, default=1, metavar="N", help="worker processes")
    add_deprecated_alias(p, "--n-jobs", "--jobs", "jobs", positive_int)
    p.add_argument(
        "--no-plots", action="store_true", help="write no figures (and keep no trajectories)"
    )
    p.add_argument(
        "--measurement",
        choices=("y", "encoders"),
        default="y",
        help="what the observer behind the estimate measures: y (the twist angle, the SPR "
        "observer) or encoders (both disc angles, the encoder observer)",
    )


def run(args: argparse.Namespace) -> int:
    """Run ``evaluate``; returns the exit status."""
    from agents.baselines import BUILTIN_ESTIMATORS
    from agents.evaluation import compare_table, evaluate
    from agents.io import atomic_write_json, atomic_write_text
    from agents.sweeps import sweep_suite

    if args.leaderboard:
        return _leaderboard(args)
    if not args.policy and not args.load:
        raise CommandError("give at least one --policy or --load")
    suites = args.suite or ["default-v1"]
    if len(suites) > 1:
        raise CommandError("give one --suite (several only with --leaderboard)")
    suite = sweep_suite(args.sweep) if args.sweep else suites[0]
    results = []
    training: dict[str, str] = {}
    policies: list[tuple[Any, str, dict[str, Any]]] = [_builtin(p) for p in args.policy]
    if args.load:
        from agents.training import load_agent

        for path in args.load:
            agent = load_agent(path, variant=args.variant)
            policies.append((agent, agent.name, {}))
            steps, wall = agent.meta.get("num_timesteps"), agent.meta.get("train_wall_time_s")
            if steps is not None and wall is not None:
                training[agent.name] = f"{steps} steps, {wall / 60:.1f} min"
    if args.measurement == "encoders":  # the encoder observer behind every x_hat
        own = [p for p in args.policy if p in BUILTIN_ESTIMATORS]
        if own:
            raise CommandError(
                f"--measurement encoders sets the estimator of every policy; {own} choose "
                "their own (leave one of the two out)"
            )
        extra = BUILTIN_ESTIMATORS["lqi-encoders"]
        policies = [(p, f"{label}, encoders", extra) for p, label, _ in policies]
    for policy, label, kwargs in policies:
        res = evaluate(
            policy,
            suite,
            scenarios=args.scenarios,
            n_jobs=args.jobs,
            record=not args.no_plots,
            name=label,
            progress=None,  # a bar on a terminal, nothing in a pipe
            **kwargs,
        )
        print_table(f"{res.policy} on {res.ran}\n\n{res.table()}\n", res.rich_table())
        print(f"{res.policy}: {len(res.results)} scenarios in {res.wall_time:.1f} s")
        res.save(args.out / _slug(label), plots=not args.no_plots)
        results.append(res)
    table = compare_table(results, training or None)
    print(table)
    atomic_write_text(args.out / "summary.md", table + "\n")
    atomic_write_json(args.out / "summary.json", [r.to_dict() for r in results])
    print(f"wrote {args.out}/summary.md and one folder per policy")
    return 0


def _leaderboard(args: argparse.Namespace) -> int:
    """``evaluate --leaderboard``: every shipped agent and built-in policy, every suite."""
    from agents.leaderboard import LEADERBOARD_SUITES, build_leaderboard, write_leaderboard

    given = [o for o, v in (("--policy", args.policy), ("--load", args.load),
                            ("--sweep", args.sweep), ("--scenarios", args.scenarios),
                            ("--variant", args.variant)) if v]  # fmt: skip
    if args.measurement != "y":
        given.append("--measurement")
    if given:
        raise CommandError(
            f"--leaderboard scores its own fixed entries; leave out {', '.join(given)}"
        )
    suites = args.suite or list(LEADERBOARD_SUITES)
    board = build_leaderboard(suites, jobs=args.jobs, progress=None)
    json_path, md_path = write_leaderboard(board, args.out)
    for suite, rows in board["suites"].items():
        print(f"{suite}:")
        for i, r in enumerate(rows, 1):
            print(f"  {i}. {r['name']:<24} stuck {100 * r['stuck_fraction']:5.1f} %  "
                  f"RMS {r['tracking_rms']:.4g} rad/s")  # fmt: skip
    print(f"wrote {md_path} and {json_path}")
    return 0
