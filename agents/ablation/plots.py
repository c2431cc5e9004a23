"""Figures of an ablation run: heat maps (condition x observer) and error traces."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.ablation.results import AblationResult, format_value
from rotor_gym.extras import requires_extra

__all__ = ["write_plots"]


def write_plots(result: AblationResult, out: Path) -> dict[str, Path]:
    """Write ``residual.png``, ``closed_loop.png`` (if the grid has a closed loop) and
    ``traces.png`` (``|e(t)|`` of every observer in the first condition) into ``out``."""
    with requires_extra("the ablation's figures (or pass plots=False / --no-plots)"):
        from matplotlib.figure import Figure

    from agents.plotting import save_figure

    files: dict[str, Path] = {}
    obs = list(result.grid.observers)
    conds = list(result.grid.conditions)
    panels = [("open", "residual", "open loop: median |e|, last half")]
    if result.grid.run["closed_loop"] is not None:
        panels.append(("closed", "tracking_rms", "closed loop (LQI): tracking RMS [rad/s]"))
    for name, (loop, metric, title) in zip(("residual", "closed_loop"), panels, strict=False):
        M = np.full((len(conds), len(obs)), np.nan)
        for i, c in enumerate(conds):
            for j, o in enumerate(obs):
                v = result.value(o, c, loop, metric)
                M[i, j] = np.nan if v is None else v
        fig = Figure(figsize=(1.3 * len(obs) + 3.0, 0.42 * len(conds) + 1.6), layout="constrained")
        ax = fig.subplots()
        L = np.log10(np.maximum(M, 1e-12))
        im = ax.imshow(L, aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(obs)), obs)
        ax.set_yticks(range(len(conds)), conds)
        lo, hi = float(np.nanmin(L)), float(np.nanmax(L))
        for i in range(len(conds)):
            for j in range(len(obs)):
                bright = hi > lo and (L[i, j] - lo) / (hi - lo) > 0.6
                text = format_value(None if np.isnan(M[i, j]) else M[i, j], "num")
                ax.text(j, i, text, ha="center", va="center", fontsize=7,
                        color="k" if bright else "w")  # fmt: skip
        fig.colorbar(im, ax=ax, label="log10")
        ax.set_title(title, fontsize=9)
        files[name] = save_figure(fig, out / f"{name}.png")
    first = conds[0]
    fig = Figure(figsize=(7.5, 3.8), layout="constrained")
    ax = fig.subplots()
    for cell, rec in result.cells:
        if cell.condition != first:
            continue
        tr = rec["open_loop"]["trace"]
        ax.semilogy(tr["t"], np.maximum(tr["error_norm"], 1e-12), lw=1.0, label=cell.observer)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|x - x_hat| (floored at 1e-12)")
    ax.set_title(f"open loop, condition {first!r}, seed {result.grid.run['seeds'][0]}", fontsize=9)
    ax.legend(fontsize=8)
    files["traces"] = save_figure(fig, out / "traces.png")
    return files
