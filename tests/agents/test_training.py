"""Tiny-budget training end to end: save, load, resume, crash safety, reproducibility."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from agents.evaluation import evaluate
from agents.io import CorruptFileError
from agents.scenarios import make_suite
from agents.training import load_agent, make_config, train
from agents.zoo import load_hyperparams

TINY = {
    "ppo": {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 2,
            "checkpoint_freq": 128, "eval_freq": 10**9,
            "env_kwargs": {"horizon": 1.0}},
    "sac": {"learning_starts": 64, "batch_size": 32, "train_freq": 4, "gradient_steps": 1,
            "buffer_size": 2000, "checkpoint_freq": 128, "eval_freq": 10**9,
            "env_kwargs": {"horizon": 1.0}},
}  # fmt: skip
EVAL = make_suite("tiny", [{"name": "w3.5", "omega_ref": 3.5, "horizon": 1.0,
                            "t_transient": 0.5}])  # fmt: skip


def test_hyperparameters_are_data() -> None:
    for algo in ("ppo", "sac"):
        for env_id in ("RotorFrictionObservedTracking-v0", "RotorFrictionFrameStack-v0",
                       "RotorFrictionState-v0"):  # fmt: skip
            hp = load_hyperparams(algo, env_id)
            assert hp["n_timesteps"] > 0 and "policy" in hp
    cfg = make_config("ppo", "framestack")
    assert cfg.n_frames == 16 and "n_timesteps" not in cfg.algo_kwargs
    with pytest.raises(ValueError, match="unknown algorithm"):
        load_hyperparams("dqn", "observer")
    with pytest.raises(ValueError, match="unknown policy env"):
        load_hyperparams("ppo", "RotorFriction-v0-pixels")
    with pytest.raises(ValueError, match="unknown policy env"):
        load_hyperparams("ppo", "RotorFriction-v0-observer")


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_train_save_load_resume(algo: str, tmp_path: Path) -> None:
    out = tmp_path / algo
    res = train(
        algo,
        "RotorFrictionObservedTracking-v0",
        out,
        n_timesteps=256,
        overrides=TINY[algo],
        evaluate_during_training=False,
        tensorboard=True,
    )
    assert res.num_timesteps >= 256 and res.final_model.is_file()
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert latest["step"] == res.num_timesteps
    if algo == "sac":
        assert (out / "checkpoints" / latest["replay_buffer"]).is_file()
    assert any((out / "tb").rglob("events.out.tfevents*"))
    agent = load_agent(out)
    assert agent.env_id == "RotorFrictionObservedTracking-v0"
    assert agent.meta["num_timesteps"] == res.num_timesteps
    assert agent.meta["env_id"] == agent.meta["config"]["env_id"] == agent.env_id
    ev = evaluate(agent, EVAL, record=False)
    assert np.isfinite(ev.aggregate["episode_return"])
    # refuse to overwrite a run silently; resume continues from the checkpoint
    with pytest.raises(ValueError, match="already holds a run"):
        train(algo, "observer", out, n_timesteps=512, overrides=TINY[algo])
    res2 = train(
        algo,
        "observer",
        out,
        n_timesteps=512,
        overrides=TINY[algo],
        resume=True,
        evaluate_during_training=False,
    )
    assert res2.resumed_from == res.num_timesteps and res2.num_timesteps >= 512
    assert res2.wall_time >= res.wall_time
    with pytest.raises(ValueError, match="configuration differs"):
        train(
            algo,
            "observer",
            out,
            n_timesteps=768,
            resume=True,
            overrides={**TINY[algo], "gamma": 0.5},
        )


def test_periodic_eval_best_model_and_corrupt_checkpoint(tmp_path: Path) -> None:
    out = tmp_path / "run"
    over = {**TINY["ppo"], "eval_freq": 128, "eval_suite": "smoke-v1"}
    train("ppo", "state", out, n_timesteps=256, overrides=over, tensorboard=False)
    history = json.loads((out / "evals" / "history.json").read_text())
    assert len(history) >= 1 and "stuck_fraction" in history[0]["aggregate"]
    assert load_agent(out / "best").env_id == "RotorFrictionState-v0"
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    ckpt = out / "checkpoints" / latest["model"]
    ckpt.write_bytes(ckpt.read_bytes()[:100])  # a crash cannot do this, a disk fault can
    # the newest checkpoint is damaged: resume falls back to the one before, with a warning
    with pytest.warns(UserWarning, match=latest["model"]):
        res = train("ppo", "state", out, n_timesteps=384, overrides=over, resume=True)
    assert res.resumed_from == 128 and res.num_timesteps >= 384
    # every checkpoint damaged: a clear error naming the files, nothing trained
    for zf in (out / "checkpoints").glob("model_*.zip"):
        zf.write_bytes(zf.read_bytes()[:100])
    with pytest.warns(UserWarning), pytest.raises(CorruptFileError, match=r"model_\d+\.zip"):
        train("ppo", "state", out, n_timesteps=512, overrides=over, resume=True)


def test_training_is_reproducible(tmp_path: Path) -> None:
    params = []
    for name in ("a", "b"):
        train(
            "ppo",
            "state",
            tmp_path / name,
            n_timesteps=128,
            seed=3,
            overrides=TINY["ppo"],
            evaluate_during_training=False,
            tensorboard=False,
        )
        model = load_agent(tmp_path / name).model
        params.append(
            np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])
        )
    assert np.array_equal(params[0], params[1])


_KILL_RUN = """
import sys
from agents.training import train
train("ppo", "state", sys.argv[1], n_timesteps=10**6, overrides={overrides!r},
      resume=True, evaluate_during_training=False, tensorboard=False)
"""


@pytest.mark.slow
def test_resume_survives_repeated_kill_9(tmp_path: Path) -> None:
    """``kill -9`` at a random moment (often mid-checkpoint) three times in a row: each
    resume continues from a complete checkpoint, and the final run loads."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    over = {**TINY["ppo"], "checkpoint_freq": 128}
    script = _KILL_RUN.format(overrides=over)
    rng = np.random.default_rng(0)
    reached = 0
    for _ in range(3):
        proc = subprocess.Popen([sys.executable, "-c", script, str(out)], env=os.environ.copy())
        ptr = out / "checkpoints" / "latest.json"
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if ptr.is_file() and json.loads(ptr.read_text())["step"] >= reached + 256:
                break
            time.sleep(0.05)
        time.sleep(float(rng.uniform(0.0, 0.5)))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert proc.returncode == -signal.SIGKILL
        reached = json.loads(ptr.read_text())["step"]
    res = train("ppo", "state", out, n_timesteps=reached + 128, overrides=over, resume=True,
                evaluate_during_training=False, tensorboard=False)  # fmt: skip
    assert res.resumed_from is not None and res.resumed_from >= reached
    assert not [p for p in (out / "checkpoints").iterdir() if p.name.endswith(".tmp")]
    assert load_agent(out).meta["num_timesteps"] == res.num_timesteps


def test_algorithm_arguments_are_checked_against_the_constructor() -> None:
    from agents.zoo import check_algo_kwargs

    ok = {"train_freq": [4, "step"], "gradient_steps": -1, "ent_coef": "auto_0.1",
          "target_entropy": "auto",
          "policy_kwargs": {"net_arch": {"pi": [8], "qf": [8]}}}  # fmt: skip
    check_algo_kwargs("sac", "MlpPolicy", ok)
    for bad, fragment in [
        ({"train_freq": [4, "steps"]}, "unit must be 'step' or 'episode'"),
        ({"ent_coef": "autox"}, "ent_coef must be a number or 'auto'"),
        ({"ent_coef": "auto_0"}, "'auto_<x>' needs a number x > 0"),
        ({"tau": 1.5}, "tau must be >= 0 and <= 1, got 1.5"),
        ({"gradient_steps": 0}, "gradient_steps must be >= 1 (or -1), got 0"),
        ({"action_noise": "normal"}, "action_noise must be null"),
        ({"policy_kwargs": {"optimizer_class": "Adam"}}, "optimizer_class cannot be set"),
        ({"replay_buffer_kwargs": [1]}, "replay_buffer_kwargs must be a mapping or null"),
        ({"device": "cuda"}, "device is set by the trainer"),
    ]:
        with pytest.raises(ValueError, match="^" + ".*" + re.escape(fragment)):
            check_algo_kwargs("sac", "MlpPolicy", bad)
    with pytest.raises(ValueError, match=r"n_steps times n_envs must be >= 2, got 1 x 1"):
        check_algo_kwargs("ppo", "MlpPolicy", {"n_steps": 1, "batch_size": 2}, n_envs=1)


def test_overrides_win_and_are_validated_before_the_folder() -> None:
    assert make_config("ppo", "observer").shaping == 1.0  # the file's env_kwargs
    assert make_config("ppo", "observer", overrides={"shaping": 0.5}).shaping == 0.5
    cfg = make_config("ppo", "observer", overrides={"policy_kwargs": "dict(net_arch=[8])"})
    assert cfg.algo_kwargs["policy_kwargs"] == {
        "net_arch": [8], "log_std_init": -0.5, "activation_fn": "Tanh"
    }  # fmt: skip
    with pytest.raises(ValueError, match=r"^randomize .*need 0 < low <= high"):
        make_config("ppo", "observer", overrides={"randomize": {"low": 3.0, "high": 2.0}})
    with pytest.raises(ValueError, match=r"^overrides must be a mapping"):
        make_config("ppo", "observer", overrides=[("gamma", 0.5)])  # type: ignore[arg-type]


def test_load_agent_names_a_bad_path() -> None:
    with pytest.raises(ValueError, match=r"^load_agent: path must be a path or the name"):
        load_agent(123)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^load_agent: device must be a string"):
        load_agent("ppo-observer", device=0)  # type: ignore[arg-type]


def test_resume_without_a_budget_keeps_the_runs_own(tmp_path: Path) -> None:
    """``resume=True`` with no ``n_timesteps`` continues to the run's budget (its
    ``config.json``), not to the hyperparameter file's, and keeps ``config.json``."""
    out = tmp_path / "run"
    over = {**TINY["ppo"], "checkpoint_freq": 128}
    train("ppo", "state", out, n_timesteps=256, overrides=over, tensorboard=False,
          evaluate_during_training=False)  # fmt: skip
    before = (out / "config.json").read_text()
    res = train("ppo", "state", out, overrides=over, resume=True, tensorboard=False,
                evaluate_during_training=False)  # fmt: skip
    assert res.resumed_from is not None and 256 <= res.num_timesteps < 1024
    assert (out / "config.json").read_text() == before


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_every_id_is_registered_with_the_settings_it_trains_with(algo: str) -> None:
    """The shipped files' env_kwargs are the registered defaults (gym.make, make_vec)."""
    import gymnasium as gym

    from agents.envs import POLICY_ENVS, TRAINING_DEFAULTS, TRAINING_RANDOMIZE

    for env_id in POLICY_ENVS:
        cfg = make_config(algo, env_id)
        defaults = TRAINING_DEFAULTS[env_id]
        assert cfg.shaping == defaults["shaping"]
        assert {k: cfg.env_kwargs[k] for k in ("horizon", "reward_width")} == {
            k: defaults[k] for k in ("horizon", "reward_width")
        }
        assert cfg.randomize == TRAINING_RANDOMIZE
    env = gym.make("RotorFrictionObservedIntegral-v0")
    base = env.unwrapped
    assert (base.horizon, base.reward_width) == (10.0, 0.15)
    vec = gym.make_vec("RotorFrictionObservedIntegral-v0", num_envs=2,
                       vectorization_mode="vector_entry_point")  # fmt: skip
    assert (vec.shaping, vec.reward_width) == (1.0, 0.15)
    evaluation_like = gym.make("RotorFrictionObservedIntegral-v0", shaping=0.0, horizon=20.0)
    assert evaluation_like.unwrapped.horizon == 20.0
    env.close(), vec.close(), evaluation_like.close()


def test_rl_zoo_linear_schedules_train_save_and_load(tmp_path: Path) -> None:
    """``learning_rate: lin_<x>`` (RL-Zoo's form) is x times the fraction of the budget
    left, in training and in the loaded agent; a bad one is refused before the folder."""
    over = {**TINY["ppo"], "learning_rate": "lin_0.001", "clip_range": "lin_0.2"}
    out = tmp_path / "lin"
    train("ppo", "state", out, n_timesteps=256, overrides=over, tensorboard=False,
          evaluate_during_training=False, stop_at_parity=False)  # fmt: skip
    model = load_agent(out).model
    for p in (1.0, 0.5, 0.0):
        assert model.lr_schedule(p) == pytest.approx(0.001 * p)
        assert model.clip_range(p) == pytest.approx(0.2 * p)
    for bad in ("lin_abc", "lin_0", "lin_inf"):
        with pytest.raises(ValueError, match="learning_rate: a schedule must be 'lin_<x>'"):
            train("ppo", "state", tmp_path / bad, n_timesteps=64,
                  overrides={**TINY["ppo"], "learning_rate": bad})  # fmt: skip
        assert not (tmp_path / bad).exists()
    with pytest.raises(ValueError, match="learning_rate must be a finite number"):
        make_config("ppo", "state", overrides={"learning_rate": "exp_0.1"})
