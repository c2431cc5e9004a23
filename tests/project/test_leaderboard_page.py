"""docs/leaderboard.md: generated from docs/leaderboard.json, and both match what ships."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.artifacts import list_pretrained, load_agent
from agents.baselines import BUILTIN_POLICIES, builtin_policy
from agents.evaluation import evaluate
from agents.leaderboard import LEADERBOARD_SUITES, render_leaderboard

DOCS = Path(__file__).resolve().parents[2] / "docs"
BOARD = json.loads((DOCS / "leaderboard.json").read_text())


def test_the_page_is_the_rendering_of_its_numbers() -> None:
    assert (DOCS / "leaderboard.md").read_text() == render_leaderboard(BOARD)
    assert tuple(BOARD["suites"]) == LEADERBOARD_SUITES


@pytest.mark.parametrize("suite", LEADERBOARD_SUITES)
def test_every_shipped_agent_and_baseline_is_on_it(suite: str) -> None:
    rows = BOARD["suites"][suite]
    assert sorted(r["name"] for r in rows if r["kind"] == "agent") == list_pretrained()
    assert sorted(r["name"] for r in rows if r["kind"] == "baseline") == sorted(BUILTIN_POLICIES)
    for r in rows:
        if r["kind"] == "agent":  # the training record is the shipped agent's own
            meta = load_agent(r["name"]).meta
            assert r["training"] == {k: meta.get(k) for k in r["training"]}
            assert r["label"] == load_agent(r["name"]).name


def test_a_row_reproduces() -> None:
    """The numbers are the harness's, deterministic: the open loop on default-v1 again."""
    ctrl, label, kwargs = builtin_policy("open-loop")
    res = evaluate(ctrl, "default-v1", record=False, name=label, **kwargs)
    (row,) = [r for r in BOARD["suites"]["default-v1"] if r["name"] == "open-loop"]
    a = res.aggregate
    for key in ("stuck_fraction", "max_stuck_fraction", "tracking_rms", "episode_return"):
        assert row[key] == pytest.approx(a[key], rel=1e-12), key
