"""``rotor-gym ablation``: the observer ablation grid (logic in :mod:`agents.ablation`).

Estimators x conditions (noise, quantization, delay, friction/inertia mismatch, wrong
initial estimate), open loop and closed loop, run locally in parallel or as Ray tasks.
Reruns skip the cells already in ``<out>/cells/`` (``--force`` recomputes them). Writes
``ablation.csv``, ``ablation_seeds.csv``, ``ablation.json``, ``ablation.md`` and
``residual.png``, ``closed_loop.png``, ``traces.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import time

from agents.cli._common import describe, names, positive_int

HELP = "the observer ablation grid (estimators x conditions), local or on Ray"
DESCRIPTION = describe(__doc__)
EPILOG = """examples:
  rotor-gym ablation                                   # default grid, all local cores
  rotor-gym ablation --grid full --jobs 2 --out results/ablation-full
  rotor-gym ablation --backend ray                     # the same cells as Ray tasks
  rotor-gym ablation --backend ray --ray-address auto  # on a running cluster
  rotor-gym ablation --observers spr,ekf --conditions nominal,delay-1
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``ablation``."""
    from agents.ablation import list_grids

    p.add_argument(
        "--grid",
        default="default",
        help=f"grid name ({', '.join(list_grids())}; 'default'/'full' = newest) or JSON path",
    )
    p.add_argument("--out", default="results/ablation", help="output folder")
    p.add_argument(
        "--jobs", type=positive_int, default=None, help="parallel workers (None: all CPUs)"
    )
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="executor")
    p.add_argument(
        "--ray-address", default=None, help="Ray cluster address (None: start Ray locally)"
    )
    p.add_argument("--force", action="store_true", help="recompute finished cells")
    p.add_argument("--observers", default=None, help="comma-separated subset of observers")
    p.add_argument("--conditions", default=None, help="comma-separated subset of conditions")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Run ``ablation``; returns the exit status."""
    from agents.ablation import run_ablation

    start = time.perf_counter()
    result = run_ablation(
        args.grid,
        args.out,
        jobs=args.jobs,
        backend=args.backend,
        ray_address=args.ray_address,
        force=args.force,
        progress=not args.no_progress,
        plots=not args.no_plots,
        observers=names(args.observers),
        conditions=names(args.conditions),
    )
    print(result.markdown())
    print(
        f"{len(result.cells)} cells ({result.computed} computed, {result.reused} reused) with "
        f"backend {result.backend}, {result.jobs} jobs, in {time.perf_counter() - start:.1f} s; "
        f"results in {result.out_dir}"
    )
    return 0
