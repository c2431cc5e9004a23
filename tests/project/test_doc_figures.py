"""Figures in the docs that the code determines: they must say what the code does."""

from __future__ import annotations

import re
from pathlib import Path

from agents.ablation.grid import load_grid

ROOT = Path(__file__).resolve().parents[2]


def test_default_ablation_grid_size_in_the_docs() -> None:
    grid = load_grid("default-v1")
    n_obs, n_cond = len(grid.observers), len(grid.conditions)
    ablation = (ROOT / "docs" / "ablation.md").read_text()
    m = re.search(r"(\d+) observers x (\d+) conditions =\s+(\d+) cells", ablation)
    assert m is not None, "docs/ablation.md no longer states the default grid's size"
    assert tuple(map(int, m.groups())) == (n_obs, n_cond, len(grid.cells()))
    readme = (ROOT / "README.md").read_text()
    sizes = re.findall(r"default ablation grid \((\d+) cells\)", readme)
    assert sizes and all(int(s) == len(grid.cells()) for s in sizes)
