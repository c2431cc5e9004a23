"""Parity with the LQI: the target, the stop-at-parity callback, its record in the run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents import parity
from agents.parity import PARITY_RATIO, ParityTarget, parity_target

pytest.importorskip("stable_baselines3")


def _agg(rms: float, free: int, n: int = 4) -> dict[str, float]:
    return {"tracking_rms": rms, "n_stick_slip_free": float(free), "n_scenarios": float(n)}


def test_parity_needs_every_scenario_stick_slip_free_and_the_rms_ratio() -> None:
    t = ParityTarget("s", lqi_rms=0.02)
    assert t.rms == pytest.approx(PARITY_RATIO * 0.02)
    assert t.check(_agg(0.02 * PARITY_RATIO, 4))
    assert t.check(_agg(0.001, 4))  # better than the LQI
    assert not t.check(_agg(0.02 * PARITY_RATIO * (1 + 1e-9), 4))
    assert not t.check(_agg(0.001, 3))  # one scenario stuck or stick-slipping
    assert not t.check(_agg(float("nan"), 4))
    assert ParityTarget("s", 0.02, ratio=2.0).check(_agg(0.039, 4))


@pytest.mark.parametrize("ratio", [0.0, -1.0, float("inf"), float("nan"), True, "1"])
def test_parity_target_refuses_a_bad_ratio(ratio) -> None:
    with pytest.raises(ValueError, match="ratio"):
        parity_target("smoke-v1", ratio=ratio)


def _suite(tmp_path: Path) -> str:
    path = tmp_path / "quick.json"
    path.write_text(
        json.dumps(
            {
                "name": "quick",
                "version": 1,
                "description": "one short scenario",
                "defaults": {"dt": 0.01, "horizon": 2.0, "t_transient": 1.0, "seed": 0},
                "scenarios": [{"name": "w3.5", "omega_ref": 3.5}],
            }
        )
    )
    return str(path)


def test_parity_target_is_the_lqi_on_the_same_suite(tmp_path: Path) -> None:
    from agents import LQIController, evaluate

    suite = _suite(tmp_path)
    target = parity_target(suite)
    lqi = evaluate(LQIController(), suite, record=False).aggregate["tracking_rms"]
    assert target.lqi_rms == lqi and target.suite == suite
    assert parity_target(suite, ratio=2.0).rms == pytest.approx(2.0 * lqi)  # cached LQI


TINY = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "checkpoint_freq": 10**6,
        "env_kwargs": {"horizon": 1.0}}  # fmt: skip


def test_training_stops_at_parity_and_records_it(tmp_path: Path, monkeypatch) -> None:
    from agents.training import load_agent, train

    monkeypatch.setattr(ParityTarget, "check", lambda self, agg: True)
    over = {**TINY, "parity_suite": _suite(tmp_path), "parity_freq": 128}
    res = train("ppo", "observer-integral", tmp_path / "run", n_timesteps=4096,
                overrides=over, tensorboard=False, evaluate_during_training=False)  # fmt: skip
    assert res.num_timesteps == 128  # the first evaluation is at parity: stop there
    assert res.parity_reached is not None and res.parity_reached["step"] == 128
    saved = json.loads((tmp_path / "run" / "parity.json").read_text())
    assert saved["reached"]["step"] == 128 and len(saved["history"]) == 1
    assert saved["target"]["ratio"] == PARITY_RATIO
    meta = load_agent(tmp_path / "run").meta
    assert meta["parity"]["reached"]["step"] == 128
    assert meta["num_timesteps"] == 128 and meta["train_wall_time_s"] > 0


def test_training_goes_on_below_parity_and_can_be_told_not_to_stop(
    tmp_path: Path, monkeypatch
) -> None:
    from agents.training import train

    monkeypatch.setattr(ParityTarget, "check", lambda self, agg: False)
    over = {**TINY, "parity_suite": _suite(tmp_path), "parity_freq": 128}
    res = train("ppo", "observer-integral", tmp_path / "a", n_timesteps=384, overrides=over,
                tensorboard=False, evaluate_during_training=False)  # fmt: skip
    assert res.num_timesteps == 384 and res.parity_reached is None
    assert [h["step"] for h in res.parity["history"]] == [128, 256, 384]
    monkeypatch.setattr(ParityTarget, "check", lambda self, agg: True)
    res = train("ppo", "observer-integral", tmp_path / "b", n_timesteps=384, overrides=over,
                tensorboard=False, evaluate_during_training=False,
                stop_at_parity=False)  # fmt: skip
    assert res.num_timesteps == 384 and res.parity is None
    assert not (tmp_path / "b" / "parity.json").exists()


def test_a_bad_parity_configuration_fails_before_the_run_folder(tmp_path: Path) -> None:
    from agents.training import train

    for over, match in (({"parity_ratio": 0.0}, "parity_ratio"),
                        ({"parity_suite": 3}, "parity_suite"),
                        ({"parity_suite": "no-such-suite"}, "no-such-suite")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            train("ppo", "observer-integral", tmp_path / "x", n_timesteps=128,
                  overrides={**TINY, **over}, tensorboard=False)  # fmt: skip
        assert not (tmp_path / "x").exists()


def test_parity_module_names() -> None:
    assert parity.PARITY_SUITE == "parity-v1"
