"""Labels say what ran and what each controller sees (tables, figure titles)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from agents.baselines import LQIController, OpenLoopController
from agents.evaluation import compare_table, evaluate
from agents.scenarios import load_suite, make_suite, selection_label

SHORT = make_suite(
    "short",
    [{"name": "rest-w3.5", "omega_ref": 3.5, "horizon": 1.0, "t_transient": 0.5}],
)


def _observes_column(table: str) -> dict[str, str]:
    """policy -> its "observes" cell of a :func:`compare_table`."""
    rows = [line.split("|")[1:-1] for line in table.splitlines()[2:]]
    return {cells[0].strip(): cells[1].strip() for cells in rows}


def test_selection_label() -> None:
    names = load_suite("default-v1").names
    assert selection_label("default-v1", names) == f"default-v1 ({len(names)} scenarios)"
    paper = [n for n in names if n.startswith("paper-")]
    assert selection_label("default-v1", paper) == "default-v1 (5 paper-* scenarios)"
    assert selection_label("default-v1", ["paper-w3.5"]) == "default-v1 (paper-w3.5)"
    assert selection_label("s", ["a", "b"]) == "s (a, b)"
    assert selection_label("s", []) == "s"
    with pytest.raises(TypeError, match="suite must be a string"):
        selection_label(None, ["a"])  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="names must be a sequence of strings"):
        selection_label("s", "paper-w3.5")
    with pytest.raises(TypeError, match="names must be a sequence of strings"):
        selection_label("s", ["a", 3])  # type: ignore[list-item]


def test_open_loop_rows_say_they_observe_nothing() -> None:
    """An open loop runs on an env that computes x_hat, but the table says it sees nothing."""
    from agents.demo import _PaperVoltage

    demo_open_loop = evaluate(
        _PaperVoltage(), SHORT, observation="x_hat", name="open loop u = 2 V", record=False
    )
    open_loop = evaluate(OpenLoopController(), SHORT, name="open-loop", record=False)
    lqi = evaluate(LQIController(), SHORT, name="LQI on x_hat", record=False)
    column = _observes_column(compare_table([demo_open_loop, open_loop, lqi]))
    assert column == {
        "open loop u = 2 V": "nothing (u = 2 V)",
        "open-loop": "nothing (constant u*)",
        "LQI on x_hat": "x_hat",
    }
    # the env's observation is still recorded (the demo's observer figure needs x_hat)
    assert demo_open_loop.observation == "x_hat"
    assert "final_estimation_error" in demo_open_loop.results[0].metrics
    record = demo_open_loop.to_dict()
    assert record["observation"] == "x_hat" and record["observes"] == "nothing (u = 2 V)"
    assert "nothing" in demo_open_loop.rich_table().title


def test_a_policy_without_observes_is_labelled_by_what_it_is_given() -> None:
    res = evaluate(lambda obs: [0.0], SHORT, observation="y", record=False)
    assert res.observes == "y"


def test_observes_must_be_a_string() -> None:
    class Odd:
        observation = "y"
        observes = 3

        def reset(self, context: object) -> None:
            pass

        def __call__(self, obs: object) -> list[float]:
            return [0.0]

    with pytest.raises(TypeError, match="observes must be a string, got 3"):
        evaluate(Odd(), SHORT, record=False)


# ------------------------------------------------------------------ figure titles
@dataclass
class _Trajectory:
    t: np.ndarray
    x: np.ndarray
    x_hat: None
    u: np.ndarray


@dataclass
class _Scenario:
    scenario: object
    metrics: dict[str, float]
    trajectory: _Trajectory


@dataclass
class _Suite:
    policy: str
    suite: str
    results: list[_Scenario]


def _recorded(names: list[str]) -> _Suite:
    suite = load_suite("default-v1")
    t = np.linspace(0.0, 1.0, 11)
    tr = _Trajectory(t, np.zeros((11, 3)), None, np.zeros(10))
    m = {"stuck_fraction": 0.0, "tracking_rms": 0.0, "peak_to_peak": 0.0}
    return _Suite("PPO", "default-v1", [_Scenario(suite[n], m, tr) for n in names])


def test_overview_title_says_which_scenarios_ran() -> None:
    pytest.importorskip("matplotlib")
    from agents.plotting import plot_overview

    names = load_suite("default-v1").names
    paper = [n for n in names if n.startswith("paper-")]
    title = plot_overview(_recorded(paper)).get_suptitle()
    assert title.startswith("PPO on default-v1 (5 paper-* scenarios): ")
    whole = plot_overview(_recorded(names)).get_suptitle()
    assert whole.startswith(f"PPO on default-v1 ({len(names)} scenarios): ")
