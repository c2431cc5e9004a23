"""The demo of the main job (slow: it runs the paper scenarios with the observer)."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.demo import pretrained_agent_path, run_demo


@pytest.mark.slow
def test_run_demo_quick(tmp_path: Path) -> None:
    res = run_demo(tmp_path, quick=True, verbose=False)
    ol = res.open_loop.results[0].metrics
    assert ol["stuck_fraction"] > 0.05  # the paper's u = 2 V stick-slips
    assert ol["final_estimation_error"] < 1e-2  # the observer converged from (3, 3, 3)
    assert res.baseline.aggregate["max_stuck_fraction"] == 0.0
    assert res.baseline.aggregate["n_settled"] == len(res.baseline.results)
    assert (tmp_path / "summary.md").is_file()
    assert (tmp_path / "open_loop_and_observer.png").is_file()
    if pretrained_agent_path() is not None:
        assert res.agent is not None and (tmp_path / "agent_overview.png").is_file()
