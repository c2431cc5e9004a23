"""Results of an ablation run: rows, tidy CSV and the markdown tables.

:class:`AblationResult` holds the grid and every cell record; :meth:`AblationResult.rows`
gives one row per cell and loop (seed aggregates), :meth:`AblationResult.seed_rows` one
per seed, :func:`markdown_report` the pivot tables (condition x observer) of the main
metrics. All of it is deterministic (no timings), so both backends write identical files.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.ablation.grid import AblationGrid, Cell
from agents.ablation.metrics import CLOSED_LOOP_METRICS, ESTIMATION_METRICS

__all__ = [
    "COLUMNS",
    "SEED_COLUMNS",
    "AblationResult",
    "format_value",
    "markdown_report",
    "to_csv",
]


@dataclass
class AblationResult:
    """Everything an ablation run produced (see :func:`run_ablation`).

    Attributes
    ----------
    grid : AblationGrid
        The grid that was run.
    cells : list of (Cell, dict)
        Each cell with its record (as in ``cells/<key>.json``).
    out_dir : Path
        Output folder.
    computed, reused : int
        Cells computed now / taken from earlier runs.
    wall_time : float
        Seconds for this run.
    backend : str
        ``"local"`` or ``"ray"``.
    jobs : int or None
        Workers (or Ray tasks in flight; ``None``: as many as the cluster schedules).
    files : dict
        Output name -> path of every file written.
    """

    grid: AblationGrid
    cells: list[tuple[Cell, dict[str, Any]]]
    out_dir: Path
    computed: int
    reused: int
    wall_time: float
    backend: str
    jobs: int | None
    files: dict[str, Path] = field(default_factory=dict)

    def rows(self) -> list[dict[str, Any]]:
        """One row per cell and loop (seed aggregates)."""
        out = []
        for cell, rec in self.cells:
            for loop in ("open", "closed"):
                part = rec["open_loop"] if loop == "open" else rec["closed_loop"]
                if part is None:
                    continue
                out.append(
                    {
                        "observer": cell.observer,
                        "condition": cell.condition,
                        "loop": loop,
                        "n_seeds": len(part["seeds"]),
                        **part["aggregate"],
                        "key": cell.key,
                    }
                )
        return out

    def seed_rows(self) -> list[dict[str, Any]]:
        """One row per cell, loop and seed."""
        out = []
        for cell, rec in self.cells:
            for loop in ("open", "closed"):
                part = rec["open_loop"] if loop == "open" else rec["closed_loop"]
                if part is None:
                    continue
                for m in part["seeds"]:
                    out.append(
                        {
                            "observer": cell.observer,
                            "condition": cell.condition,
                            "loop": loop,
                            **m,
                            "key": cell.key,
                        }
                    )
        return out

    def value(self, observer: str, condition: str, loop: str, metric: str) -> float | None:
        """One aggregate metric (``ValueError`` if the row does not exist)."""
        for r in self.rows():
            if (r["observer"], r["condition"], r["loop"]) == (observer, condition, loop):
                if metric not in r:
                    raise ValueError(f"no metric {metric!r} in the {loop}-loop rows")
                v = r[metric]
                return None if v is None else float(v)
        raise ValueError(f"no row ({observer}, {condition}, {loop})")

    def markdown(self) -> str:
        """The result tables (see :func:`markdown_report`)."""
        return markdown_report(self)


#: Columns of ``ablation.csv``.
COLUMNS: tuple[str, ...] = (
    "observer",
    "condition",
    "loop",
    "n_seeds",
    *ESTIMATION_METRICS,
    *CLOSED_LOOP_METRICS,
    "key",
)


#: Columns of ``ablation_seeds.csv``.
SEED_COLUMNS: tuple[str, ...] = ("observer", "condition", "loop", "seed", *COLUMNS[4:])


def to_csv(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """CSV text (floats written with ``repr``, so they read back exactly)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        cells = []
        for c in columns:
            v = r.get(c, "")
            cells.append("" if v is None else (repr(v) if isinstance(v, float) else v))
        w.writerow(cells)
    return buf.getvalue()


def format_value(v: float | None, kind: str) -> str:
    """Table text of a metric: ``kind`` is ``"pct"``, ``"time"`` or ``"num"``."""
    if v is None:
        return "never"
    if kind == "pct":
        return f"{100.0 * v:.1f}"
    if kind == "time":
        return f"{v:.2f}"
    if v == 0.0:
        return "0"
    return f"{v:.2e}" if (abs(v) < 1e-2 or abs(v) >= 1e3) else f"{v:.3f}"


def _pivot(result: AblationResult, loop: str, metric: str, kind: str, title: str) -> list[str]:
    obs = list(result.grid.observers)
    lines = [f"**{title}**", "", "| condition | " + " | ".join(obs) + " |"]
    lines.append("|---|" + "|".join("---:" for _ in obs) + "|")
    for c in result.grid.conditions:
        vals = [format_value(result.value(o, c, loop, metric), kind) for o in obs]
        lines.append(f"| {c} | " + " | ".join(vals) + " |")
    return [*lines, ""]


def markdown_report(result: AblationResult) -> str:
    """Markdown: pivot tables (condition x observer) of the main metrics and the grid.

    Deterministic (no timings), so it is identical for both backends.
    """
    g = result.grid
    run = g.run
    has_cl = run["closed_loop"] is not None
    lines = [
        f"## Observer ablation `{g.name}`",
        "",
        f"dt = {run['dt']} s, horizon {run['horizon']} s, metric window t >= "
        f"{run['t_transient']} s, tolerance |e| < {run['tolerance']}, seeds {run['seeds']} "
        "(deterministic cells run the first seed only). Open loop: u = "
        f"{run['open_loop']['u']} V from x(0) = {run['open_loop']['x0']}, "
        f"x_hat(0) = {run['x0_hat']} unless the condition says otherwise."
        + (
            f" Closed loop: LQI on the estimate, omega_ref = {run['closed_loop']['omega_ref']} "
            f"rad/s from x(0) = {run['closed_loop']['x0']}."
            if has_cl
            else ""
        ),
        "",
    ]
    lines += _pivot(
        result, "open", "residual", "num", "Open loop: steady residual median |e|, last half"
    )
    lines += _pivot(
        result, "open", "convergence_time", "time",
        f"Open loop: convergence time [s] to |e| < {run['tolerance']}",
    )  # fmt: skip
    lines += _pivot(result, "open", "rms_e3", "num", "Open loop: RMS error of x3 [rad/s], window")
    lines += _pivot(
        result, "open", "peak_e3", "num", "Open loop: peak error of x3 [rad/s], window"
    )
    if has_cl:
        lines += _pivot(
            result, "closed", "tracking_rms", "num", "Closed loop (LQI): tracking RMS [rad/s]"
        )
        lines += _pivot(
            result, "closed", "stuck_fraction", "pct", "Closed loop (LQI): stuck fraction [%]"
        )
        lines += _pivot(
            result, "closed", "residual", "num", "Closed loop (LQI): residual median |e|"
        )
    lines += [
        "**Conditions**",
        "",
        "| condition | encoder_noise_std | quantization | delay | plant_scale | x0_hat |",
    ]
    lines.append("|---|---:|---:|---:|---|---|")
    for c, d in g.conditions.items():
        scale = ", ".join(f"{k} x{v:g}" for k, v in d["plant_scale"].items()) or "-"
        lines.append(
            f"| {c} | {d['encoder_noise_std']:g} | {d['quantization']:.6g} | {d['delay']} | "
            f"{scale} | {d['x0_hat']} |"
        )
    lines += ["", "**Observers**", "", "| observer | type | options |", "|---|---|---|"]
    for o, entry in g.observers.items():
        opts = entry["options"]
        lines.append(f"| {o} | {entry['type']} | {json.dumps(opts) if opts else 'defaults'} |")
    return "\n".join(lines) + "\n"
