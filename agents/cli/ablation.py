"""``rotor-gym ablation``: the observer ablation grid, locally in parallel or on Ray.

Runs every estimator of the grid (the SPR observer, a Luenberger observer, an EKF, ...)
under every condition (measurement noise, encoder quantization, delay, friction and
inertia mismatch, a wrong initial estimate), open loop and in closed loop with the LQI
controller, several seeds each. Finished cells are kept in <out>/cells/ and reused by
the next run (--force recomputes them). Writes ablation.csv, ablation_seeds.csv,
ablation.json, ablation.md and the figures residual.png, closed_loop.png and traces.png
to --out. docs/ablation.md explains the grid and its results.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from agents.cli._common import CommandError, describe, names, positive_int

HELP = "compare state estimators under noise, delay and mismatch (local or on Ray)"
DESCRIPTION = describe(__doc__)
EPILOG = """examples:
  rotor-gym ablation                            # default grid, all local cores
  rotor-gym ablation --grid full --jobs 2 --out results/ablation-full
  rotor-gym ablation --backend ray              # the same cells as Ray tasks
  rotor-gym ablation --backend ray --ray-address auto   # on a running cluster
  rotor-gym ablation --backend ray --ray-address head:6379 --jobs 64 \\
      --ray-runtime-env runtime_env.json --ray-max-retries 2
  rotor-gym ablation --observers spr,ekf --conditions nominal,delay-1

runtime_env.json is a Ray runtime environment, e.g. {"pip": ["rotor-gym"]}.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``ablation``."""
    from agents.ablation import list_grids

    p.add_argument(
        "--grid",
        default="default",
        metavar="NAME|FILE",
        help=f"a shipped grid ({', '.join(list_grids())}; default and full name the newest of "
        "each) or a grid JSON file",
    )
    p.add_argument("--out", default="results/ablation", metavar="DIR", help="output folder")
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=None,
        metavar="N",
        help="parallel workers, or Ray tasks in flight (default: every local CPU; on a Ray "
        "cluster, every cell at once)",
    )
    p.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="where the cells run: local worker processes or Ray tasks",
    )
    ray = p.add_argument_group("Ray backend (docs/ablation.md, 'Running on a cluster')")
    ray.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="cluster address: auto, host:port or ray://host:port (default: start Ray "
        "on this machine)",
    )
    ray.add_argument(
        "--ray-connect-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="time to reach --ray-address before failing (default: 20)",
    )
    ray.add_argument(
        "--ray-num-cpus", type=float, default=None, metavar="N", help="CPUs per task (default: 1)"
    )
    ray.add_argument(
        "--ray-num-gpus", type=float, default=None, metavar="N", help="GPUs per task (default: 0)"
    )
    ray.add_argument(
        "--ray-memory", type=int, default=None, metavar="BYTES", help="memory per task"
    )
    ray.add_argument(
        "--ray-resources",
        default=None,
        metavar="JSON",
        help="custom resources per task: a JSON object or file, e.g. '{\"rotor\": 1}'",
    )
    ray.add_argument(
        "--ray-max-retries",
        type=int,
        default=None,
        metavar="N",
        help="retries of a task whose worker died (default: 3)",
    )
    ray.add_argument(
        "--ray-runtime-env",
        default=None,
        metavar="JSON",
        help='Ray runtime_env of every task: a JSON object or file, e.g. \'{"working_dir": "."}\'',
    )
    p.add_argument("--force", action="store_true", help="recompute finished cells")
    p.add_argument(
        "--observers",
        default=None,
        metavar="NAMES",
        help="run only these estimators of the grid, comma-separated (e.g. spr,ekf)",
    )
    p.add_argument(
        "--conditions",
        default=None,
        metavar="NAMES",
        help="run only these conditions of the grid, comma-separated (e.g. nominal,delay-1)",
    )
    p.add_argument("--no-plots", action="store_true", help="write no figures")
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (there is none anyway when stderr is not a terminal)",
    )


def _json_object(text: str | None, flag: str) -> dict[str, Any] | None:
    """A JSON object given inline or as the path of a JSON file."""
    if text is None:
        return None
    path = Path(text)
    source = path.read_text(encoding="utf-8") if path.is_file() else text
    try:
        value = json.loads(source)
    except json.JSONDecodeError as exc:
        raise CommandError(f"{flag} must be a JSON object or a JSON file: {exc}") from None
    if not isinstance(value, dict):
        raise CommandError(f"{flag} must be a JSON object, got {value!r}")
    return value


def _ray_options(args: argparse.Namespace) -> dict[str, Any] | None:
    """The ``--ray-*`` task options as ``run_ablation(ray_options=...)``."""
    opts: dict[str, Any] = {}
    for name in ("num_cpus", "num_gpus", "memory", "max_retries", "connect_timeout"):
        value = getattr(args, f"ray_{name}")
        if value is not None:
            opts[name] = value
    for name in ("resources", "runtime_env"):
        value = _json_object(getattr(args, f"ray_{name}"), f"--ray-{name.replace('_', '-')}")
        if value is not None:
            opts[name] = value
    if opts and args.backend != "ray":
        raise CommandError("the --ray-* options need --backend ray")
    return opts or None


def run(args: argparse.Namespace) -> int:
    """Run ``ablation``; returns the exit status."""
    from agents.ablation import run_ablation

    start = time.perf_counter()
    try:
        result = run_ablation(
            args.grid,
            args.out,
            jobs=args.jobs,
            backend=args.backend,
            ray_address=args.ray_address,
            ray_options=_ray_options(args),
            force=args.force,
            progress=False if args.no_progress else None,  # None: on a terminal only
            plots=not args.no_plots,
            observers=names(args.observers),
            conditions=names(args.conditions),
        )
    except ConnectionError as exc:
        raise CommandError(str(exc)) from None
    print(result.markdown())
    jobs = "cluster-scheduled" if result.jobs is None else f"{result.jobs} jobs"
    print(
        f"{len(result.cells)} cells ({result.computed} computed, {result.reused} reused) with "
        f"backend {result.backend}, {jobs}, in {time.perf_counter() - start:.1f} s; "
        f"results in {result.out_dir}"
    )
    return 0
