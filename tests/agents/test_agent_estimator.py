"""A trained agent carries the estimator it was trained with into every evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.evaluation import evaluate
from agents.scenarios import make_suite

pytest.importorskip("stable_baselines3")

ENC = {"estimator": "encoder"}
SUITE = make_suite(
    "tiny-enc", [{"name": "w3.5", "omega_ref": 3.5, "horizon": 1.0, "t_transient": 0.5}]
)


def _save(folder: Path, observer_kwargs: object, env_id: str = "RotorFrictionObservedIntegral-v0"):
    import gymnasium as gym
    from stable_baselines3 import PPO

    from agents.artifacts import Agent

    env = gym.make(env_id)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, device="cpu", seed=0)
    meta = {"algo": "ppo", "config": {"observer_kwargs": observer_kwargs}}
    estimator = {k: v for k, v in dict(observer_kwargs).items() if k == "estimator"}
    Agent(model, env_id, 8, meta, True, estimator).save(folder)  # as agents.train saves
    return folder


def test_the_estimator_of_the_run_comes_back_with_the_agent(tmp_path: Path) -> None:
    from agents.artifacts import load_agent

    agent = load_agent(_save(tmp_path / "a", {**ENC, "x0_hat": [0.0, 0.0, 0.0]}))
    assert agent.observer_kwargs == ENC  # only what names the estimator
    assert agent.name == "PPO (observer-integral, encoder)"
    spr = load_agent(_save(tmp_path / "b", {}))
    assert spr.observer_kwargs == {} and spr.name == "PPO (observer-integral)"


def test_evaluate_puts_the_agents_estimator_in_the_loop(tmp_path: Path) -> None:
    from agents.artifacts import load_agent

    agent = load_agent(_save(tmp_path / "a", ENC))
    same = load_agent(tmp_path / "a")
    same.observer_kwargs = {}
    own = evaluate(agent, SUITE, record=False).aggregate["tracking_rms"]
    told = evaluate(same, SUITE, record=False, observer_kwargs=ENC).aggregate["tracking_rms"]
    spr = evaluate(same, SUITE, record=False).aggregate["tracking_rms"]
    assert own == told  # the same loop, bit for bit
    assert own != spr  # and not the SPR observer's
    # an evaluation that names another estimator replaces the agent's
    other = evaluate(agent, SUITE, record=False, observer_kwargs={"estimator": "numdiff"})
    ref = evaluate(same, SUITE, record=False, observer_kwargs={"estimator": "numdiff"})
    assert other.aggregate["tracking_rms"] == ref.aggregate["tracking_rms"]
    assert other.meta["estimator"] == {"estimator": "numdiff"}
    assert evaluate(same, SUITE, record=False).meta == {}  # the SPR observer


@pytest.mark.parametrize(
    ("observer_kwargs", "env_id", "match"),
    [
        ({"estimator": "kalmann"}, "RotorFrictionObservedIntegral-v0", "not one of"),
        ([1, 2], "RotorFrictionObservedIntegral-v0", "not an object"),
        ({"estimator": "encoder", "estimator_options": 3}, "RotorFrictionObservedIntegral-v0",
         "estimator_options"),
        (ENC, "RotorFrictionFrameStack-v0", "observes no x_hat"),
    ],
)  # fmt: skip
def test_a_bad_estimator_in_agent_json_is_named(
    tmp_path: Path, observer_kwargs: object, env_id: str, match: str
) -> None:
    from agents.artifacts import load_agent

    folder = _save(tmp_path / "a", {}, env_id)
    meta = json.loads((folder / "agent.json").read_text())
    meta["config"]["observer_kwargs"] = observer_kwargs
    (folder / "agent.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=match) as err:
        load_agent(folder)
    assert "agent.json" in str(err.value)


def test_the_estimator_is_saved_where_it_is_loaded_from(tmp_path: Path) -> None:
    """An agent saved with an estimator (set in code, or cleared) loads with the same one."""
    from agents.artifacts import load_agent

    agent = load_agent(_save(tmp_path / "a", {"substeps": 4}))
    agent.observer_kwargs = dict(ENC)
    agent.save(tmp_path / "b")
    again = load_agent(tmp_path / "b")
    assert again.observer_kwargs == ENC
    assert again.meta["config"]["observer_kwargs"] == {"substeps": 4, **ENC}
    again.observer_kwargs = {}
    again.save(tmp_path / "c")
    assert load_agent(tmp_path / "c").observer_kwargs == {}
    assert load_agent(tmp_path / "c").meta["config"]["observer_kwargs"] == {"substeps": 4}
