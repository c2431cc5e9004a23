"""Evaluation harness: suites, observations, validation of policies and outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.baselines import OpenLoopController
from agents.evaluation import evaluate, run_scenario
from agents.scenarios import Scenario, list_suites, load_suite, make_suite

SHORT = make_suite(
    "short",
    [
        {"name": "rest-w2.5", "omega_ref": 2.5, "horizon": 3.0, "t_transient": 1.0},
        {"name": "rest-w5.0", "omega_ref": 5.0, "horizon": 3.0, "t_transient": 1.0},
    ],
)


def test_shipped_suites_load_and_are_versioned() -> None:
    assert {"default-v1", "smoke-v1"} <= set(list_suites())
    s = load_suite("default-v1")
    assert s.version == 1 and len(s.scenarios) >= 10
    refs = sorted({sc.omega_ref for sc in s.scenarios})
    assert refs[0] <= 1.5 and refs[-1] >= 6.5
    paper = s["paper-w3.5"]
    assert paper.x0 == (0.0, 0.0, 0.0) and paper.x0_hat == (3.0, 3.0, 3.0)
    assert s["mismatch-drive-w3.5"].plant_params().km == pytest.approx(0.95 * 3.995)


def test_unknown_suite_and_scenario_raise() -> None:
    with pytest.raises(ValueError, match=r"unknown suite 'nope'.*default-v1"):
        evaluate(lambda o: [0.0], "nope", observation="y")
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        evaluate(lambda o: [0.0], "smoke-v1", scenarios=["nope"], observation="y")


def test_bad_scenario_definitions_raise() -> None:
    with pytest.raises(ValueError, match="unknown scenario keys"):
        Scenario.from_dict({"name": "a", "omega_ref": 1.0, "speed": 3})
    with pytest.raises(ValueError, match="not a RotorParams field"):
        Scenario.from_dict({"name": "a", "omega_ref": 1.0, "plant_scale": {"mass": 2}})
    with pytest.raises(ValueError, match="t_transient"):
        Scenario.from_dict({"name": "a", "omega_ref": 1.0, "horizon": 5.0, "t_transient": 6})
    with pytest.raises(ValueError, match="duplicate"):
        make_suite("d", [{"name": "a", "omega_ref": 1.0}, {"name": "a", "omega_ref": 2.0}])
    with pytest.raises(ValueError, match="scenario 'a': omega_ref must be a real number"):
        Scenario.from_dict({"name": "a", "omega_ref": "3.5"})
    with pytest.raises(ValueError, match="scenario 'a': noise_std must be a real number, not a"):
        Scenario.from_dict({"name": "a", "omega_ref": 1.0, "noise_std": True})
    with pytest.raises(ValueError, match=r"scenario 'a': plant_scale\['Tsl'\] must be >= 0"):
        Scenario.from_dict({"name": "a", "omega_ref": 1.0, "plant_scale": {"Tsl": -1.0}})


def test_nan_and_wrong_shape_policies_name_scenario_and_step() -> None:
    calls = {"n": 0}

    def nan_later(obs: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        return np.array([np.nan]) if calls["n"] > 5 else np.array([0.1])

    with pytest.raises(ValueError, match=r"scenario 'rest-w2.5', step 5: .*non-finite"):
        evaluate(nan_later, SHORT, observation="y")
    with pytest.raises(ValueError, match=r"scenario 'rest-w2.5', step 0: .*shape \(2,\)"):
        evaluate(lambda o: np.zeros(2), SHORT, observation="y")
    with pytest.raises(ValueError, match="non-numeric"):
        evaluate(lambda o: "up", SHORT, observation="y")
    with pytest.raises(ValueError, match="non-numeric"):  # no silent string coercion
        evaluate(lambda o: np.array(["0.5"]), SHORT, observation="y")
    with pytest.raises(ValueError, match="non-numeric"):
        evaluate(lambda o: [True], SHORT, observation="y")
    with pytest.raises(ValueError, match="non-numeric"):
        evaluate(lambda o: np.array([0.5 + 1j]), SHORT, observation="y")


def test_observation_must_be_known() -> None:
    with pytest.raises(ValueError, match="cannot tell what the policy observes"):
        evaluate(lambda o: [0.0], SHORT)
    with pytest.raises(ValueError, match="unknown observation"):
        evaluate(lambda o: [0.0], SHORT, observation="speed")
    with pytest.raises(ValueError, match="unknown policy env"):
        evaluate(lambda o: [0.0], SHORT, env_id="pixels")
    with pytest.raises(ValueError, match="policy must be"):
        evaluate(42, SHORT, observation="y")


def test_policy_envs_give_the_documented_observations() -> None:
    seen: dict[str, tuple[int, ...]] = {}

    def probe(key: str):
        def policy(obs: np.ndarray) -> list[float]:
            seen[key] = np.shape(obs)
            return [0.0]

        return policy

    sc = SHORT.scenarios[0]
    run_scenario(probe("y"), sc, observation="y")
    run_scenario(probe("state"), sc, observation="state")
    run_scenario(probe("framestack"), sc, env_id="framestack", n_frames=4)
    run_scenario(probe("state-env"), sc, env_id="RotorFrictionState-v0")
    assert seen == {"y": (1,), "state": (3,), "framestack": (9,), "state-env": (5,)}


def test_open_loop_stick_slips_and_results_are_saved(tmp_path: Path) -> None:
    suite = make_suite("ol", [{"name": "paper-w3.5", "omega_ref": 3.5}])
    res = evaluate(OpenLoopController(), suite)
    r = res["paper-w3.5"]
    # the paper's experiment: u = 2 V gives stick-slip (stuck a sizeable share of the time)
    assert r.metrics["max_abs_u"] == pytest.approx(1.988, abs=1e-3)
    assert 0.05 < r.metrics["stuck_fraction"] < 0.5
    assert r.metrics["peak_to_peak"] > 3.0 and not r.stick_slip_free and not r.settled
    path = res.save(tmp_path, plots=True)
    data = json.loads(path.read_text())
    assert data["scenarios"][0]["metrics"]["stuck_fraction"] == r.metrics["stuck_fraction"]
    assert (tmp_path / "paper-w3.5.png").stat().st_size > 1000
    assert (tmp_path / "overview.png").is_file()
    assert "paper-w3.5" in res.table() and "**mean**" in res.table()


def test_parallel_matches_serial() -> None:
    a = evaluate(OpenLoopController(), SHORT, record=False)
    b = evaluate(OpenLoopController(), SHORT, record=False, n_jobs=2)
    assert [r.metrics for r in a.results] == [r.metrics for r in b.results]
    with pytest.raises(ValueError, match="n_jobs"):
        evaluate(OpenLoopController(), SHORT, n_jobs=0)
    for bad in (True, 1.5, "2"):
        with pytest.raises(ValueError, match="n_jobs must be a positive integer"):
            evaluate(OpenLoopController(), SHORT, n_jobs=bad)
