"""The leaderboard: every shipped agent and every built-in baseline on the shipped suites.

:func:`build_leaderboard` evaluates each entry with the harness
(:func:`agents.evaluation.evaluate`) on each suite of :data:`LEADERBOARD_SUITES`, and
:func:`render_leaderboard` writes the generated page ``docs/leaderboard.md`` from the
numbers, which are kept beside it as ``docs/leaderboard.json`` (``rotor-gym evaluate
--leaderboard``). A row gives the time stuck, the tracking error, the return and, for a
trained agent, its training (wall time, steps, seed) from its ``agent.json``. The rows of
a suite are ranked by the mean time stuck, then by the mean RMS tracking error.
"""

from __future__ import annotations

import datetime as _dt
import platform
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from agents.baselines import BUILTIN_POLICIES, builtin_policy

__all__ = [
    "LEADERBOARD_SUITES",
    "build_leaderboard",
    "leaderboard_row",
    "render_leaderboard",
    "write_leaderboard",
]

#: The suites of the leaderboard: the default scenarios and the model-mismatch ones.
LEADERBOARD_SUITES = ("default-v1", "mismatch-v1")
#: The command that writes ``docs/leaderboard.md`` (printed in the page).
COMMAND = "rotor-gym evaluate --leaderboard --jobs 2 --out docs"
_TRAINING_KEYS = ("algo", "seed", "num_timesteps", "train_wall_time_s")


def leaderboard_row(result: Any, name: str, kind: str, meta: Mapping[str, Any]) -> dict[str, Any]:
    """One row: the entry's ``name`` (what ``--policy`` or ``--load`` takes), its ``kind``
    (``"baseline"`` or ``"agent"``), and from the :class:`~agents.evaluation.
    EvaluationResult` the label, what it observes and the aggregate metrics; for an agent
    the training record of its ``agent.json`` (``meta``)."""
    row: dict[str, Any] = {
        "name": name,
        "kind": kind,
        "label": result.policy,
        "observes": result.observes,
        **result.scores,
    }
    if kind == "agent":
        row["training"] = {k: meta.get(k) for k in _TRAINING_KEYS}
    return row


def _ranked(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    return sorted(rows, key=lambda r: (r["stuck_fraction"], r["tracking_rms"], r["name"]))


def build_leaderboard(
    suites: Sequence[str] = LEADERBOARD_SUITES,
    *,
    agents: Sequence[str] | None = None,
    baselines: Sequence[str] = BUILTIN_POLICIES,
    jobs: int = 1,
    progress: bool | None = False,
) -> dict[str, Any]:
    """Evaluate every entry on every suite; the board as JSON-ready data.

    Parameters
    ----------
    suites : sequence of str
        Shipped suite names or suite JSON files (default :data:`LEADERBOARD_SUITES`).
    agents : sequence of str, optional
        Agents for :func:`agents.artifacts.load_agent` (default: every shipped agent,
        :func:`agents.artifacts.list_pretrained`).
    baselines : sequence of str
        Built-in policies (:data:`agents.baselines.BUILTIN_POLICIES`).
    jobs : int
        Worker processes of each evaluation.
    progress : bool or None
        Progress bars (``None``: on a terminal).

    Returns
    -------
    dict
        ``{"date", "machine", "command", "suites": {suite: [row, ...]}}`` with the rows of
        :func:`leaderboard_row`, ranked.
    """
    from agents.artifacts import list_pretrained, load_agent
    from agents.evaluation import evaluate

    names = list(list_pretrained() if agents is None else agents)
    loaded = [(n, load_agent(n)) for n in names]
    board: dict[str, Any] = {
        "date": _dt.date.today().isoformat(),
        "machine": f"{platform.machine()}, {_cpus()} CPUs, Python {platform.python_version()}",
        "command": COMMAND,
        "suites": {},
    }
    for suite in suites:
        rows = []
        for b in baselines:
            ctrl, label, kwargs = builtin_policy(b)
            res = evaluate(ctrl, suite, n_jobs=jobs, record=False, name=label,
                           progress=progress, **kwargs)  # fmt: skip
            rows.append(leaderboard_row(res, b, "baseline", {}))
        for n, agent in loaded:
            res = evaluate(agent, suite, n_jobs=jobs, record=False, name=agent.name,
                           progress=progress)  # fmt: skip
            rows.append(leaderboard_row(res, n, "agent", agent.meta))
        board["suites"][str(suite)] = _ranked(rows)
    return board


def _cpus() -> int:
    import os

    return (
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    )


def _training(row: Mapping[str, Any]) -> str:
    t = row.get("training")
    if not t:
        return "—"
    parts = []
    if t.get("num_timesteps") is not None:
        parts.append(f"{int(t['num_timesteps']):,} steps")
    if t.get("train_wall_time_s") is not None:
        parts.append(f"{float(t['train_wall_time_s']) / 60:.1f} min")
    if t.get("seed") is not None:
        parts.append(f"seed {t['seed']}")
    return ", ".join(parts) or "—"


def render_leaderboard(board: Mapping[str, Any]) -> str:
    """The markdown page of ``board`` (:func:`build_leaderboard`): one ranked table per
    suite. The page is generated: edit the code or rerun the command, not the page."""
    lines = [
        "# Leaderboard",
        "",
        "<!-- Generated by `rotor-gym evaluate --leaderboard`; do not edit by hand. -->",
        "",
        "Every shipped agent (`load_agent(name)`, `rotor-gym evaluate --load name`) and every",
        "built-in baseline (`rotor-gym evaluate --policy name`), scored by the evaluation",
        "harness on each scenario suite after the transient ([agents.md](agents.md)). Rows",
        "are ranked by the mean time stuck, then by the mean RMS tracking error of the lower",
        "disc's speed. *stick-slip free* counts the scenarios with no time stuck; the",
        "training column is the agent's own record (`agent.json`: steps, wall time, seed).",
        "",
        f"Generated by `{board['command']}` (the date and machine are in `leaderboard.json`);",
        "the scores are deterministic, the same on every run with the same numpy and",
        "scipy (on 2000-count encoders the encoder observer's errors of ~1e-4 rad/s move",
        "by a few % between their versions); the wall times are the training runs'.",
    ]
    head = ["rank", "name", "policy", "kind", "stick-slip free", "stuck [%] mean / max",
            "RMS error [rad/s] mean / max", "return", "training"]  # fmt: skip
    for suite, rows in board["suites"].items():
        lines += ["", f"## {suite}", ""]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "|".join("---" for _ in head) + "|")
        for i, r in enumerate(rows, 1):
            cells = [
                str(i),
                f"`{r['name']}`",
                r["label"],
                r["kind"],
                f"{r['n_stick_slip_free']}/{r['n_scenarios']}",
                f"{100 * r['stuck_fraction']:.1f} / {100 * r['max_stuck_fraction']:.1f}",
                f"{r['tracking_rms']:.4g} / {r['max_tracking_rms']:.4g}",
                f"{r['episode_return']:.1f}",
                _training(r),
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_leaderboard(board: Mapping[str, Any], out: str | Path) -> tuple[Path, Path]:
    """Write ``leaderboard.json`` (the numbers) and ``leaderboard.md`` (the page) into
    the folder ``out``, atomically; returns their paths."""
    from agents.io import atomic_write_json, atomic_write_text

    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    j, m = folder / "leaderboard.json", folder / "leaderboard.md"
    atomic_write_json(j, dict(board))
    atomic_write_text(m, render_leaderboard(board))
    return j, m
