"""``rotor-gym evaluate``: controllers and trained agents on a scenario suite.

Prints a table per policy and a comparison table; writes ``<out>/<policy>/results.json``,
``results.md`` and plots (x3, u, estimate), plus ``<out>/summary.{md,json}``. Built-in
policies need the core install only (plots need [plots]); ``--load`` needs [agents].
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

from agents.cli._common import CommandError, describe, positive_int, print_table

HELP = "evaluate controllers and trained agents on a versioned scenario suite"
DESCRIPTION = describe(__doc__)
EPILOG = """examples:
  rotor-gym evaluate --policy open-loop --policy lqi --out runs/eval
  rotor-gym evaluate --load runs/ppo-obs --policy lqi --suite default-v1 --out runs/eval \\
      --n-jobs 2
  rotor-gym evaluate --policy lqi --sweep setpoint --out runs/sweeps
  rotor-gym evaluate --policy lqi --measurement encoders --out runs/eval-encoders
  rotor-gym evaluate --suite mismatch-v1 --policy lqi --policy lqi-encoders \
      --policy lqi-numdiff --load ppo-observer-integral --n-jobs 2 --no-plots \
      --out runs/mismatch-v1
"""

_BUILTIN = ("open-loop", "lqi", "lqi-encoders", "lqi-numdiff", "lqi-state")
#: The estimator behind the x_hat of a built-in LQI (evaluate's keyword arguments).
_ESTIMATOR_KWARGS: dict[str, dict[str, Any]] = {
    # the encoder observer on both encoder angles (observers.rotor.encoders)
    "lqi-encoders": {
        "env_kwargs": {"observe_encoders": True},
        "observer_kwargs": {"measurement": "encoders"},
    },
    # differentiated encoder angles, 10 Hz Butterworth (observers.rotor.numdiff)
    "lqi-numdiff": {"observer_kwargs": {"estimator": "numdiff"}},
}


def _builtin(name: str) -> tuple[Any, str, dict[str, Any]]:
    """A built-in policy, its label and the ``evaluate`` arguments it needs."""
    from agents.baselines import LQIController, OpenLoopController

    if name == "open-loop":
        return OpenLoopController(), "open-loop", {}
    if name == "lqi":
        return LQIController(), "LQI (x_hat)", {}
    if name == "lqi-encoders":
        return LQIController(), "LQI (x_hat, encoder observer)", _ESTIMATOR_KWARGS[name]
    if name == "lqi-numdiff":
        return LQIController(), "LQI (x_hat, numerical differentiation)", _ESTIMATOR_KWARGS[name]
    return LQIController(observation="state"), "LQI (true state)", {}


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", label).strip("-").lower()


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``evaluate``."""
    from agents.scenarios import list_suites
    from agents.sweeps import SWEEPS

    p.add_argument(
        "--policy",
        action="append",
        default=[],
        choices=_BUILTIN,
        help="built-in controller (lqi: on the SPR observer's x_hat; lqi-encoders: on the "
        "encoder observer's; lqi-numdiff: on differentiated encoder angles); repeatable",
    )
    p.add_argument(
        "--load",
        action="append",
        default=[],
        type=Path,
        help="trained agent: shipped name (agents.list_pretrained()), run folder, agent "
        "folder or model.zip; repeatable",
    )
    p.add_argument(
        "--suite",
        default="default-v1",
        help=f"shipped suite ({', '.join(list_suites())}) or a JSON path",
    )
    p.add_argument("--scenarios", nargs="*", default=None, help="subset of the suite's scenarios")
    p.add_argument(
        "--sweep",
        choices=sorted(SWEEPS),
        default=None,
        help="a parameter sweep instead of the suite",
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--n-jobs", type=positive_int, default=1, help="worker processes")
    p.add_argument("--no-plots", action="store_true", help="no trajectories, no PNG figures")
    p.add_argument(
        "--measurement",
        choices=("y", "encoders"),
        default="y",
        help="what the observer of x_hat uses: y (the SPR observer, default) or both encoder "
        "angles (observers.rotor.encoders)",
    )


def run(args: argparse.Namespace) -> int:
    """Run ``evaluate``; returns the exit status."""
    from agents.evaluation import compare_table, evaluate
    from agents.io import atomic_write_json, atomic_write_text
    from agents.sweeps import sweep_suite

    if not args.policy and not args.load:
        raise CommandError("give at least one --policy or --load")
    suite = sweep_suite(args.sweep) if args.sweep else args.suite
    results = []
    training: dict[str, str] = {}
    policies: list[tuple[Any, str, dict[str, Any]]] = [_builtin(p) for p in args.policy]
    if args.load:
        from agents.training import load_agent

        for path in args.load:
            agent = load_agent(path)
            policies.append((agent, agent.name, {}))
            steps, wall = agent.meta.get("num_timesteps"), agent.meta.get("train_wall_time_s")
            if steps is not None and wall is not None:
                training[agent.name] = f"{steps} steps, {wall / 60:.1f} min"
    if args.measurement == "encoders":  # the encoder observer behind every x_hat
        own = [p for p in args.policy if p in _ESTIMATOR_KWARGS]
        if own:
            raise CommandError(
                f"--measurement encoders sets the estimator of every policy; {own} choose "
                "their own (leave one of the two out)"
            )
        extra = _ESTIMATOR_KWARGS["lqi-encoders"]
        policies = [(p, f"{label}, encoders", extra) for p, label, _ in policies]
    for policy, label, kwargs in policies:
        res = evaluate(
            policy,
            suite,
            scenarios=args.scenarios,
            n_jobs=args.n_jobs,
            record=not args.no_plots,
            name=label,
            **kwargs,
        )
        print_table(f"{res.policy} on {res.suite}\n\n{res.table()}\n", res.rich_table())
        print(f"{res.policy}: {len(res.results)} scenarios in {res.wall_time:.1f} s")
        res.save(args.out / _slug(label), plots=not args.no_plots)
        results.append(res)
    table = compare_table(results, training or None)
    print(table)
    atomic_write_text(args.out / "summary.md", table + "\n")
    atomic_write_json(args.out / "summary.json", [r.to_dict() for r in results])
    print(f"wrote {args.out}/summary.md and one folder per policy")
    return 0
