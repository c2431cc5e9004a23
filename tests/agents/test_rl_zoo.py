"""agents/hyperparams/*.yml are RL-Baselines3-Zoo files: RL-Zoo trains from them, and so
does the project's trainer (agents.zoo)."""

from __future__ import annotations

import subprocess
import sys
from importlib import resources
from pathlib import Path

import gymnasium as gym
import pytest
import yaml

from agents.envs import POLICY_ENVS
from agents.zoo import (
    TRAINER_KEYS,
    TRAINER_SECTION,
    ZOO_KEYS,
    load_hyperparams,
    parse_policy_kwargs,
)

ALGOS = ("ppo", "sac")


def _file(algo: str) -> Path:
    return Path(str(resources.files("agents") / "hyperparams" / f"{algo}.yml"))


@pytest.mark.parametrize("algo", ALGOS)
def test_every_entry_is_a_registered_id_with_valid_kwargs(algo: str) -> None:
    """Keys are the registered ids; env_kwargs build the env; the rest builds the model."""
    from stable_baselines3 import PPO, SAC

    from agents.zoo import resolve_policy_kwargs, resolve_schedules

    data = yaml.safe_load(_file(algo).read_text())
    assert set(data) == {*POLICY_ENVS, TRAINER_SECTION}
    assert set(data[TRAINER_SECTION]) == set(TRAINER_KEYS)
    cls = {"ppo": PPO, "sac": SAC}[algo]
    for env_id in POLICY_ENVS:
        hp = load_hyperparams(algo, env_id)
        assert isinstance(data[env_id]["policy_kwargs"], str)  # RL-Zoo's string form
        env = gym.make(env_id, **hp["env_kwargs"])
        env.reset(seed=0)
        kwargs = {k: v for k, v in hp.items() if k not in ZOO_KEYS and k not in TRAINER_KEYS}
        kwargs = resolve_schedules(kwargs)  # "lin_<x>", as RL-Zoo preprocesses it
        kwargs["policy_kwargs"] = resolve_policy_kwargs(kwargs["policy_kwargs"])
        if algo == "ppo":
            kwargs.update(n_steps=64, batch_size=64)  # small buffers: construction stays cheap
        model = cls(hp["policy"], env, device="cpu", **kwargs)
        assert model.observation_space.shape == env.observation_space.shape


def test_policy_kwargs_string_is_parsed_without_eval() -> None:
    got = parse_policy_kwargs("dict(net_arch=[64, 64], log_std_init=-0.5, activation_fn=nn.Tanh)")
    assert got == {"net_arch": [64, 64], "log_std_init": -0.5, "activation_fn": "Tanh"}
    assert parse_policy_kwargs("dict(net_arch=dict(pi=[8], vf=[8]))") == {
        "net_arch": {"pi": [8], "vf": [8]}
    }
    assert parse_policy_kwargs({"net_arch": [4]}) == {"net_arch": [4]}
    for bad in (
        "__import__('os').system('true')",
        "dict(activation_fn=os.system)",
        "dict(optimizer_class=th.optim.Adam)",
        "dict(net_arch=[nn.Tanh])",
        "dict(**x)",
        "[1, 2]",
        "dict(net_arch=[64,",
    ):
        with pytest.raises(ValueError, match="policy_kwargs"):
            parse_policy_kwargs(bad)


def test_loader_errors_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown algorithm"):
        load_hyperparams("dqn", "observer")
    with pytest.raises(ValueError, match="unknown policy env"):
        load_hyperparams("ppo", "RotorFriction-v0-pixels")
    f = tmp_path / "h.yml"
    f.write_text("RotorFrictionState-v0: {n_timesteps: 10}\nagents.training: {seed: 1}\n")
    with pytest.raises(ValueError, match="may only hold"):
        load_hyperparams("ppo", "state", f)
    with pytest.raises(ValueError, match="no entry"):
        load_hyperparams("ppo", "observer", f)
    with pytest.raises(ValueError, match="not a file"):
        load_hyperparams("ppo", "state", tmp_path / "missing.yml")
    hp = load_hyperparams("ppo", "framestack")  # an alias of RotorFrictionFrameStack-v0
    assert hp["env_kwargs"]["n_frames"] == 16 and hp["eval_suite"] == "smoke-v1"


def test_rl_zoo_trains_from_the_file_outside_the_repo(tmp_path: Path) -> None:
    """The command of docs/agents.md, from a folder outside the repository (installed
    package; the file found through importlib.resources)."""
    env_id = "RotorFrictionObservedIntegral-v0"
    cmd = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", env_id,
        "--gym-packages", "rotor_gym", "-conf", str(_file("ppo")), "-n", "2000",
        "--eval-freq", "-1", "--seed", "0", "--log-folder", str(tmp_path / "logs"),
    ]  # fmt: skip
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert (tmp_path / "logs" / "ppo" / f"{env_id}_1" / f"{env_id}.zip").is_file()
    assert "'shaping': 1.0" in out.stdout  # env_kwargs of the file reached gym.make


def test_subproc_workers_from_python_c_find_the_ids(tmp_path: Path) -> None:
    """SB3's SubprocVecEnv (forkserver workers) with a plain id from ``python -c``."""
    code = (
        "import rotor_gym\n"
        "from stable_baselines3.common.env_util import make_vec_env\n"
        "from stable_baselines3.common.vec_env import SubprocVecEnv\n"
        "v = make_vec_env('RotorFrictionObservedIntegral-v0', n_envs=2,"
        " vec_env_cls=SubprocVecEnv, env_kwargs={'horizon': 0.1})\n"
        "assert v.reset().shape == (2, 6)\n"
        "v.close()\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]


# ------------------------------------------------------------------ RL-Zoo's evaluation env
@pytest.mark.parametrize("algo", ALGOS)
def test_eval_env_kwargs_are_the_training_ones_without_the_training_only_terms(
    algo: str,
) -> None:
    """For every entry (whatever its values): the evaluation env gets the entry's
    env_kwargs with the training-only terms at their evaluation values (shaping 0), and so
    has training's episodes, observations and reward without the shaping term."""
    import numpy as np

    from agents.zoo import TRAINING_ONLY_ENV_KWARGS, eval_env_kwargs

    assert TRAINING_ONLY_ENV_KWARGS == {"shaping": 0.0}
    data = yaml.safe_load(_file(algo).read_text())
    for env_id in POLICY_ENVS:
        train = load_hyperparams(algo, env_id)["env_kwargs"]
        assert "eval_env_kwargs" not in data[env_id]  # RL-Zoo would pass it to the algorithm
        ev = eval_env_kwargs(algo, env_id)
        assert ev == {**train, **TRAINING_ONLY_ENV_KWARGS}
        a, b = gym.make(env_id, **train), gym.make(env_id, **ev)
        assert a.spec.max_episode_steps == b.spec.max_episode_steps
        assert a.spec.max_episode_steps == round(train.get("horizon", 20.0) / 0.01)
        oa, _ = a.reset(seed=3)
        ob, _ = b.reset(seed=3)
        assert np.array_equal(oa, ob)
        for u in (0.2, 0.6, -0.1):
            act = np.array([u], dtype=np.float32)
            oa, _, _, _, ia = a.step(act)
            ob, rb, _, _, _ = b.step(act)
            assert np.array_equal(oa, ob) and ia["env_reward"] == rb  # minus the shaping


def test_zoo_eval_env_args_read_back_with_rl_zoos_own_parser() -> None:
    import argparse

    from rl_zoo3.utils import StoreDict

    from agents.zoo import eval_env_kwargs, zoo_eval_env_args

    parser = argparse.ArgumentParser()
    parser.add_argument("--eval-env-kwargs", type=str, nargs="+", action=StoreDict)
    for algo in ALGOS:
        for env_id in POLICY_ENVS:
            args = parser.parse_args(["--eval-env-kwargs", *zoo_eval_env_args(algo, env_id)])
            assert args.eval_env_kwargs == eval_env_kwargs(algo, env_id)


def test_an_eval_env_kwargs_entry_is_refused_naming_the_flag(tmp_path: Path) -> None:
    from agents.training import make_config

    f = tmp_path / "h.yml"
    f.write_text(
        "RotorFrictionState-v0: {n_timesteps: 10, env_kwargs: {horizon: 1.0},"
        " eval_env_kwargs: {horizon: 1.0}}\n"
    )
    with pytest.raises(ValueError, match=r"eval_env_kwargs is not a hyperparameter.*--eval-env"):
        make_config("ppo", "state", hyperparams_path=f)


# ------------------------------------------------------------------ rl_zoo3.train --optimize
def test_what_the_zoo_tuner_needs_is_installed_and_in_dev(tmp_path: Path) -> None:
    """``--optimize`` imports optuna (sampler, pruner, plots) and writes its report with
    ``study.trials_dataframe()`` (pandas): both import, the report call works, and both
    are in the ``[dev]`` extra."""
    import optuna
    import pandas  # noqa: F401
    import rl_zoo3.exp_manager  # noqa: F401  (what --optimize runs)
    import tomllib

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    study.optimize(lambda t: t.suggest_float("x", 0.0, 1.0), n_trials=1)
    study.trials_dataframe().to_csv(tmp_path / "report.csv")
    assert (tmp_path / "report.csv").read_text().startswith(",number,value")
    root = Path(__file__).resolve().parents[2]
    dev = tomllib.loads((root / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    names = {r.split(">")[0].split("<")[0].split("=")[0].strip() for r in dev["dev"]}
    assert {"optuna", "pandas", "rl_zoo3"} <= names


@pytest.mark.slow
def test_rl_zoo_optimize_runs_one_trial(tmp_path: Path) -> None:
    """One tiny trial of ``rl_zoo3.train --optimize`` on the shipped file (random sampler,
    no pruner, 1 s episodes, one sub-env): 25 s to 3 min on 2 shared cores, by load."""
    env_id = "RotorFrictionObservedTracking-v0"
    cmd = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", env_id,
        "--gym-packages", "rotor_gym", "-conf", str(_file("ppo")), "-optimize",
        "--n-trials", "1", "-n", "256", "--n-evaluations", "1", "--eval-episodes", "1",
        "--sampler", "random", "--pruner", "none", "--no-optim-plots", "--n-jobs", "1",
        "-params", "n_envs:1", "--env-kwargs", "horizon:1.0", "shaping:1.0",
        "--eval-env-kwargs", "horizon:1.0", "--seed", "0", "-f", str(tmp_path / "logs"),
    ]  # fmt: skip
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "Trial 0 finished with value" in out.stdout + out.stderr
    reports = list((tmp_path / "logs" / "ppo").glob(f"report_{env_id}_1-trials-*.csv"))
    assert len(reports) == 1 and reports[0].read_text().startswith(",number,value")
