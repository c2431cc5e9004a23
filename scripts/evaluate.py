#!/usr/bin/env python
"""Evaluate controllers and trained agents on a scenario suite of RotorFriction-v0.

Examples
--------
    python scripts/evaluate.py --policy open-loop --policy lqi --out runs/eval
    python scripts/evaluate.py --load runs/ppo-obs --policy lqi --suite default-v1 \
        --out runs/eval --n-jobs 2
    python scripts/evaluate.py --policy lqi --sweep setpoint --out runs/sweeps

Prints a table per policy and a comparison table; writes ``<out>/<policy>/results.json``,
``results.md`` and plots (x3, u, estimate), plus ``<out>/summary.{md,json}``.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any


def _builtin(name: str) -> tuple[Any, str]:
    from agents.baselines import LQIController, OpenLoopController

    if name == "open-loop":
        return OpenLoopController(), "open-loop"
    if name == "lqi":
        return LQIController(), "LQI (x_hat)"
    if name == "lqi-state":
        return LQIController(observation="state"), "LQI (true state)"
    raise ValueError(f"unknown built-in policy {name!r}")


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", label).strip("-").lower()


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    from rich.console import Console

    from agents.evaluation import compare_table, evaluate
    from agents.io import atomic_write_json, atomic_write_text
    from agents.scenarios import list_suites
    from agents.sweeps import SWEEPS, sweep_suite
    from agents.training import load_agent

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--policy",
        action="append",
        default=[],
        choices=["open-loop", "lqi", "lqi-state"],
        help="built-in controller (repeatable)",
    )
    parser.add_argument(
        "--load",
        action="append",
        default=[],
        type=Path,
        help="trained agent: run folder, agent folder or model.zip",
    )
    parser.add_argument(
        "--suite",
        default="default-v1",
        help=f"shipped suite ({', '.join(list_suites())}) or a JSON path",
    )
    parser.add_argument("--scenarios", nargs="*", default=None, help="subset of scenarios")
    parser.add_argument(
        "--sweep",
        choices=sorted(SWEEPS),
        default=None,
        help="run a parameter sweep instead of the suite",
    )
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--no-plots", action="store_true")
    args = parser.parse_args(argv)
    if not args.policy and not args.load:
        parser.error("give at least one --policy or --load")
    console = Console()
    suite = sweep_suite(args.sweep) if args.sweep else args.suite
    results = []
    training: dict[str, str] = {}
    try:
        policies: list[tuple[Any, str]] = [_builtin(p) for p in args.policy]
        for path in args.load:
            agent = load_agent(path)
            policies.append((agent, agent.name))
            steps, wall = agent.meta.get("num_timesteps"), agent.meta.get("train_wall_time_s")
            if steps is not None and wall is not None:
                training[agent.name] = f"{steps} steps, {wall / 60:.1f} min"
        for policy, label in policies:
            res = evaluate(
                policy,
                suite,
                scenarios=args.scenarios,
                n_jobs=args.n_jobs,
                record=not args.no_plots,
                name=label,
            )
            console.print(res.rich_table())
            res.save(args.out / _slug(label), plots=not args.no_plots)
            results.append(res)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    table = compare_table(results, training or None)
    print(table)
    atomic_write_text(args.out / "summary.md", table + "\n")
    atomic_write_json(args.out / "summary.json", [r.to_dict() for r in results])
    print(f"wrote {args.out}/summary.md and one folder per policy")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
