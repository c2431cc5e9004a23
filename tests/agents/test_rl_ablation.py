"""RL observer ablation (agents.rl_ablation): tiny budgets, resumable, local and Ray."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.rl_ablation import RL_ESTIMATORS, rl_estimator_spec, run_rl_ablation

TINY = {"n_envs": 2, "n_steps": 64, "batch_size": 128, "n_epochs": 1}
KW = {"n_timesteps": 128, "suite": "smoke-v1", "overrides": TINY}


def test_specs_name_the_estimator_and_its_grid_options() -> None:
    spec = rl_estimator_spec("numdiff", 1, **KW)
    assert spec["env_id"] == "RotorFrictionObservedTracking-v0"
    okw = spec["overrides"]["env_kwargs"]["observer_kwargs"]
    assert okw == {"estimator": "numdiff", "estimator_options": {"cutoff_hz": 10.0, "order": 2}}
    assert rl_estimator_spec("framestack", 0)["env_id"] == "RotorFrictionFrameStack-v0"
    assert rl_estimator_spec("spr", 0)["observer_kwargs"] == {}
    assert set(RL_ESTIMATORS) >= {"spr", "luenberger", "numdiff", "ekf", "state", "framestack"}
    with pytest.raises(ValueError, match="unknown estimator"):
        rl_estimator_spec("kalmanish", 0)
    with pytest.raises(ValueError, match="seed"):
        rl_estimator_spec("spr", -1)
    with pytest.raises(ValueError, match="n_timesteps"):
        rl_estimator_spec("spr", 0, n_timesteps=0)


def test_bad_arguments_run_nothing(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="backend"):
        run_rl_ablation(tmp_path, backend="slurm")
    with pytest.raises(ValueError, match="jobs"):
        run_rl_ablation(tmp_path, jobs=0)
    with pytest.raises(ValueError, match="distinct seeds"):
        run_rl_ablation(tmp_path, seeds=[0, 0])
    assert not any(tmp_path.iterdir())


@pytest.mark.slow  # 2 tiny trainings + smoke-v1 evaluations (~10-30 s on 2 shared cores)
def test_tiny_run_writes_table_and_resumes(tmp_path: Path) -> None:
    seen: list[str] = []
    two = {"estimators": ["numdiff", "framestack"], "seeds": [0], **KW}
    res = run_rl_ablation(tmp_path, progress=lambda r: seen.append(r["spec"]["estimator"]), **two)
    assert seen == ["numdiff", "framestack"]
    assert [r["estimator"] for r in res.table()] == ["numdiff", "framestack"]
    assert all(r["num_timesteps"] >= 128 for r in res.runs)
    md = (tmp_path / "results.md").read_text()
    assert "| numdiff | 1 |" in md and "stuck %" in md
    saved = json.loads((tmp_path / "results.json").read_text())
    assert len(saved["runs"]) == 2
    # the same command again: nothing retrained
    again = run_rl_ablation(tmp_path, progress=lambda r: seen.append("again"), **two)
    assert "again" not in seen and again.runs == res.runs
    # an interrupted run (no result.json) resumes from its checkpoint, no new steps
    (tmp_path / "runs" / "numdiff" / "seed0" / "result.json").unlink()
    third = run_rl_ablation(tmp_path, estimators=["numdiff"], seeds=[0], **KW)
    assert third.runs[0]["num_timesteps"] == res.runs[0]["num_timesteps"]
    # another configuration into the same folder is refused
    with pytest.raises(ValueError, match="another configuration"):
        run_rl_ablation(tmp_path, estimators=["numdiff"], seeds=[0],
                        **{**KW, "n_timesteps": 256})  # fmt: skip


@pytest.mark.slow  # starts a local Ray
def test_ray_backend_runs_the_same(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    res = run_rl_ablation(tmp_path, estimators=["state"], seeds=[0], backend="ray", jobs=1, **KW)
    assert (tmp_path / "runs" / "state" / "seed0" / "result.json").is_file()
    assert res.table()[0]["estimator"] == "state"


@pytest.mark.slow  # a tiny training with two periodic smoke-v1 evaluations
def test_periodic_evaluation_runs_the_training_estimator(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import agents.evaluation
    from agents.training import train

    seen: list[object] = []
    original = agents.evaluation.evaluate

    def spy(*args: object, **kwargs: object) -> object:
        seen.append(kwargs.get("observer_kwargs"))
        return original(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(agents.evaluation, "evaluate", spy)
    okw = {"estimator": "numdiff", "estimator_options": {"cutoff_hz": 10.0, "order": 2}}
    over = {**TINY, "eval_freq": 128, "checkpoint_freq": 10**9, "eval_suite": "smoke-v1",
            "env_kwargs": {"observer_kwargs": okw}}  # fmt: skip
    train("ppo", "RotorFrictionObservedTracking-v0", tmp_path / "run", n_timesteps=256,
          overrides=over, tensorboard=False)  # fmt: skip
    assert seen and all(o == okw for o in seen)
    assert sorted((tmp_path / "run" / "evals").glob("step_*.json"))


def test_table_statistics_per_estimator() -> None:
    """Mean, sample std and median over seeds, per estimator in RL_ESTIMATORS order."""
    from agents.rl_ablation import RLAblationResult

    def run(est: str, seed: int, stuck: float, rms: float) -> dict:
        agg = {"stuck_fraction": stuck, "tracking_rms": rms, "episode_return": 100.0 * seed,
               "n_settled": 10.0 - seed}  # fmt: skip
        spec = {"estimator": est, "seed": seed}
        return {"spec": spec, "num_timesteps": 1000, "train_wall_s": 2.0, "aggregate": agg}

    runs = [run("state", 0, 0.0, 0.03), run("spr", 0, 1.0, 3.7), run("spr", 1, 0.0, 0.1),
            run("spr", 2, 0.0, 0.2)]  # fmt: skip
    res = RLAblationResult(runs, Path("."))
    spr, state = res.table()
    assert (spr["estimator"], spr["seeds"], state["estimator"]) == ("spr", 3, "state")
    assert spr["stuck_pct"] == pytest.approx(100.0 / 3)
    assert spr["rms"] == pytest.approx(4.0 / 3) and spr["rms_median"] == pytest.approx(0.2)
    assert spr["rms_std"] == pytest.approx(((2.3667**2 + 1.2333**2 + 1.1333**2) / 2) ** 0.5, 1e-4)
    assert spr["settled"] == pytest.approx(9.0) and state["settled_std"] is None
    md = res.markdown().splitlines()
    assert "median RMS" in md[0] and md[2].startswith("| spr | 3 | 1000 | 33.3 ± 57.7 |")
