"""The leaderboard command (``rotor-gym evaluate --leaderboard``) on a short suite."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.artifacts import list_pretrained, load_agent
from agents.baselines import BUILTIN_POLICIES, builtin_policy
from agents.cli import main
from agents.leaderboard import render_leaderboard


def _short_suite(tmp_path: Path) -> Path:
    path = tmp_path / "short.json"
    scenarios = [
        {"name": "rest-w2.5", "omega_ref": 2.5},
        {"name": "random-w5", "omega_ref": 5.0, "x0": None, "seed": 3},
    ]
    defaults = {"horizon": 2.0, "t_transient": 1.0}
    path.write_text(json.dumps({"name": "short", "defaults": defaults, "scenarios": scenarios}))
    return path


def test_leaderboard_scores_every_agent_and_baseline(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    suite = _short_suite(tmp_path)
    out = tmp_path / "board"
    assert main(["evaluate", "--leaderboard", "--suite", str(suite), "--out", str(out)]) == 0
    board = json.loads((out / "leaderboard.json").read_text())
    assert (out / "leaderboard.md").read_text() == render_leaderboard(board)
    (rows,) = board["suites"].values()
    assert [r["name"] for r in rows if r["kind"] == "baseline"] != []
    assert {r["name"] for r in rows if r["kind"] == "baseline"} == set(BUILTIN_POLICIES)
    assert sorted(r["name"] for r in rows if r["kind"] == "agent") == list_pretrained()
    keys = [(r["stuck_fraction"], r["tracking_rms"]) for r in rows]
    assert keys == sorted(keys)  # ranked
    for r in rows:
        assert r["n_scenarios"] == 2 and 0.0 <= r["stuck_fraction"] <= 1.0
        if r["kind"] == "agent":
            meta = load_agent(r["name"]).meta
            assert r["training"]["num_timesteps"] == meta["num_timesteps"]
            assert r["training"]["train_wall_time_s"] == meta["train_wall_time_s"]
    lqi = next(r for r in rows if r["name"] == "lqi")
    assert lqi["label"] == builtin_policy("lqi")[1]
    text = capsys.readouterr().out
    assert "wrote" in text and "leaderboard.md" in text


@pytest.mark.parametrize(
    "extra", [["--policy", "lqi"], ["--load", "ppo-observer"], ["--measurement", "encoders"]]
)
def test_leaderboard_takes_no_entries_of_its_own(tmp_path: Path, extra: list[str]) -> None:
    out = tmp_path / "board"
    assert main(["evaluate", "--leaderboard", *extra, "--out", str(out)]) == 2
    assert not out.exists()  # nothing written


def test_one_suite_without_leaderboard(tmp_path: Path) -> None:
    argv = ["evaluate", "--policy", "open-loop", "--suite", "default-v1", "--suite",
            "smoke-v1", "--out", str(tmp_path / "e")]  # fmt: skip
    assert main(argv) == 2
    with pytest.raises(ValueError, match="unknown built-in policy"):
        builtin_policy("pid")
