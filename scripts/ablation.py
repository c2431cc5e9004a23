#!/usr/bin/env python
"""Run the observer ablation grid (logic in :mod:`agents.ablation`).

Examples
--------
::

    python scripts/ablation.py                              # default grid, all local cores
    python scripts/ablation.py --grid full --jobs 2 --out results/ablation-full
    python scripts/ablation.py --backend ray                # same cells as Ray tasks
    python scripts/ablation.py --backend ray --ray-address auto   # on a running cluster
    python scripts/ablation.py --observers spr,ekf --conditions nominal,delay-1

Reruns skip the cells already in ``<out>/cells/`` (``--force`` recomputes them).
Writes ``ablation.csv``, ``ablation_seeds.csv``, ``ablation.json``, ``ablation.md`` and
``residual.png``, ``closed_loop.png``, ``traces.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import sys
import time

from agents.ablation import list_grids, run_ablation


def _names(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [s.strip() for s in text.split(",") if s.strip()]
    return names or None


def main(argv: list[str] | None = None) -> int:
    """Parse the command line, run the grid, print the tables; returns the exit code."""
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    ap.add_argument(
        "--grid",
        default="default",
        help=f"grid name ({', '.join(list_grids())}; 'default'/'full' = newest) or JSON path",
    )
    ap.add_argument("--out", default="results/ablation", help="output folder")
    ap.add_argument("--jobs", type=int, default=None, help="parallel workers (default: all CPUs)")
    ap.add_argument("--backend", choices=("local", "ray"), default="local")
    ap.add_argument(
        "--ray-address", default=None, help="Ray cluster address (default: start Ray locally)"
    )
    ap.add_argument("--force", action="store_true", help="recompute finished cells")
    ap.add_argument("--observers", default=None, help="comma-separated subset of observers")
    ap.add_argument("--conditions", default=None, help="comma-separated subset of conditions")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    start = time.perf_counter()
    try:
        result = run_ablation(
            args.grid,
            args.out,
            jobs=args.jobs,
            backend=args.backend,
            ray_address=args.ray_address,
            force=args.force,
            progress=not args.no_progress,
            plots=not args.no_plots,
            observers=_names(args.observers),
            conditions=_names(args.conditions),
        )
    except (ValueError, ImportError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(result.markdown())
    print(
        f"{len(result.cells)} cells ({result.computed} computed, {result.reused} reused) with "
        f"backend {result.backend}, {result.jobs} jobs, in {time.perf_counter() - start:.1f} s; "
        f"results in {result.out_dir}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
