"""Orchestration: load the grid, reuse valid cells, run the rest, write every output."""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from agents.ablation.backends import RayOptions, execute_local, execute_ray, ray_module
from agents.ablation.grid import AblationGrid, Cell, load_grid
from agents.ablation.plots import write_plots
from agents.ablation.records import load_record, store_record
from agents.ablation.results import COLUMNS, SEED_COLUMNS, AblationResult, markdown_report, to_csv
from agents.ablation.versions import SCHEMA_VERSION
from agents.io import atomic_write_json, atomic_write_text
from agents.locks import folder_lock
from agents.progress import ProgressBar
from agents.progress import progress as progress_bar

__all__ = ["run_ablation"]


def _progress(total: int, enabled: bool | None, desc: str) -> ProgressBar:
    return progress_bar(total, desc, unit="cell", enabled=enabled)


def _local_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def run_ablation(
    grid: str | Path | Mapping[str, Any] | AblationGrid,
    out_dir: str | Path,
    *,
    jobs: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    ray_options: RayOptions | Mapping[str, Any] | None = None,
    force: bool = False,
    progress: bool | None = True,
    plots: bool = True,
    observers: Sequence[str] | None = None,
    conditions: Sequence[str] | None = None,
) -> AblationResult:
    """Run (or resume) an ablation grid and write its results.

    Parameters
    ----------
    grid : str, path, mapping or AblationGrid
        See :func:`~agents.ablation.grid.load_grid`.
    out_dir : str or path
        Output folder (created); finished cells go to ``<out_dir>/cells/``.
    jobs : int, optional
        Parallel workers. Default: the CPUs this process may use, except on a Ray
        cluster (``ray_address``), where all cells are submitted and Ray schedules. With
        Ray it caps the tasks in flight (and is the CPU count of a Ray started here).
    backend : {"local", "ray"}
        ``ProcessPoolExecutor`` (in-process for ``jobs=1``) or Ray tasks.
    ray_address : str, optional
        Ray cluster address (default: start a local Ray, or use an initialised one);
        shorthand for ``ray_options={"address": ...}``.
    ray_options : RayOptions or mapping, optional
        Per-task resources, retries, ``runtime_env`` and the connect timeout
        (:class:`~agents.ablation.backends.RayOptions`).
    force : bool
        Recompute finished cells.
    progress : bool or None
        A progress bar on standard error (:func:`agents.progress.progress`): ``True``
        always, ``None`` only on a terminal, ``False`` never.
    plots : bool
        Write the PNG figures.
    observers, conditions : sequence of str, optional
        Run only these (names must be in the grid).

    Returns
    -------
    AblationResult

    Raises
    ------
    ValueError
        Invalid grid, names, ``jobs``, backend or Ray options.
    TypeError
        ``progress`` neither a bool nor ``None``.
    ImportError
        ``backend="ray"`` without ray installed.
    ConnectionError
        The Ray cluster at ``ray_address`` cannot be reached within the connect timeout.
    agents.locks.FolderInUseError
        Another process writes into ``out_dir`` (nothing is run).
    """
    g = load_grid(grid)
    if observers is not None or conditions is not None:
        g = g.select(observers, conditions)
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    if progress is not None and not isinstance(progress, bool):
        raise TypeError(f"progress must be True, False or None, got {progress!r}")
    if backend != "ray" and (ray_address is not None or ray_options is not None):
        raise ValueError("ray_address and ray_options need backend='ray'")
    ray_opts: RayOptions | None = None
    if backend == "ray":
        if isinstance(ray_options, RayOptions):
            ray_opts = ray_options
        else:
            try:
                ray_opts = RayOptions(**dict(ray_options or {}))
            except TypeError as exc:
                raise ValueError(f"invalid ray_options: {exc}") from None
        if ray_address is not None:
            if ray_opts.address not in (None, ray_address):
                raise ValueError("ray_address and ray_options['address'] disagree")
            ray_opts = dataclasses.replace(ray_opts, address=ray_address)
        ray_module()  # fail early, before any work
    if jobs is None and not (ray_opts is not None and ray_opts.address is not None):
        jobs = _local_cpus()
    out = Path(out_dir)
    with folder_lock(out):  # one writer per output folder (FolderInUseError)
        return _run_locked(g, out, jobs, backend, ray_opts, force, progress, plots)


def _run_locked(
    g: AblationGrid,
    out: Path,
    jobs: int | None,
    backend: str,
    ray_opts: RayOptions | None,
    force: bool,
    progress: bool | None,
    plots: bool,
) -> AblationResult:
    """The work of :func:`run_ablation` (validated arguments, ``out`` locked)."""
    start = time.perf_counter()
    cell_dir = out / "cells"
    cell_dir.mkdir(parents=True, exist_ok=True)
    cells = g.cells()
    records: dict[str, dict[str, Any]] = {}
    pending: list[Cell] = []
    seen: set[str] = set()
    for c in cells:
        if c.key in seen:
            continue
        seen.add(c.key)
        rec = None if force else load_record(cell_dir / c.filename, c)
        if rec is None:
            pending.append(c)
        else:
            records[c.key] = rec
    reused = len(records)

    def sink(cell: Cell, rec: dict[str, Any]) -> None:
        store_record(cell_dir / cell.filename, rec, cell)
        records[cell.key] = rec

    bar = _progress(len(pending), progress, f"ablation {g.name} ({backend})")
    try:
        if pending:
            if ray_opts is None:
                assert jobs is not None
                execute_local(pending, jobs, sink, bar)
            else:
                execute_ray(pending, jobs, ray_opts, sink, bar)
    finally:
        bar.close()
    result = AblationResult(
        grid=g,
        cells=[(c, records[c.key]) for c in cells],
        out_dir=out,
        computed=len(pending),
        reused=reused,
        wall_time=time.perf_counter() - start,
        backend=backend,
        jobs=jobs,
    )
    rows = result.rows()
    files = {
        "csv": atomic_write_text(out / "ablation.csv", to_csv(rows, COLUMNS)),
        "seeds_csv": atomic_write_text(
            out / "ablation_seeds.csv", to_csv(result.seed_rows(), SEED_COLUMNS)
        ),
        "markdown": atomic_write_text(out / "ablation.md", markdown_report(result)),
    }
    if plots:
        files.update(write_plots(result, out))
    result.wall_time = time.perf_counter() - start
    meta = {
        "backend": backend,
        "jobs": jobs,
        "computed": result.computed,
        "reused": reused,
        "wall_time": result.wall_time,
        "cell_cpu_time": float(sum(r["wall_time"] for _, r in result.cells)),
    }
    files["json"] = atomic_write_json(
        out / "ablation.json",
        {"schema": SCHEMA_VERSION, "grid": g.to_dict(), "rows": rows, "meta": meta},
    )
    result.files = files
    return result
