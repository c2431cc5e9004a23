"""Figures in the docs that the code determines: they must say what the code does."""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import pytest

import rotor_gym  # noqa: F401  (registers the ids)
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


@pytest.mark.parametrize(
    "env_id",
    [
        "RotorFrictionObservedTracking-v0",
        "RotorFrictionObservedIntegral-v0",
        "RotorFrictionFrameStack-v0",
        "RotorFrictionState-v0",
    ],
)
def test_policy_observation_sizes_in_the_docs(env_id: str) -> None:
    """docs/agents.md's table of what a policy sees states each id's observation size."""
    table = (ROOT / "docs" / "agents.md").read_text()
    row = next(line for line in table.splitlines() if line.startswith(f"| `{env_id}`"))
    size = int(re.search(r"\((\d+)[;)]", row.split("|")[2]).group(1))  # type: ignore[union-attr]
    assert gym.make(env_id).observation_space.shape == (size,)
