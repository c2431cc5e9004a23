"""RL-Zoo round trip: Zoo run folders and bare SB3 zips load through the safe loader
(agents.zoo_runs, agents.artifacts.load_agent) and evaluate with ``rotor-gym evaluate``.

The fast tests build folders of RL-Zoo's layout by hand with SB3's ``model.save`` and
RL-Zoo's own ``yaml.dump`` of an ``OrderedDict``; the slow one trains with
``python -m rl_zoo3.train``.
"""

from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import sys
from collections import OrderedDict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium import spaces

from agents.artifacts import load_agent, observation_size
from agents.cli import main
from agents.envs import POLICY_ENVS
from agents.io import CorruptFileError
from agents.zoo_runs import MAX_YAML_BYTES, find_zoo_run, read_zoo_run, read_zoo_yaml

ROOT = Path(__file__).resolve().parents[2]
INTEGRAL = "RotorFrictionObservedIntegral-v0"
ENV_KWARGS = {
    "horizon": 10.0,
    "randomize": {"high": 6.5, "low": 1.5, "p_rest": 0.5},
    "reward_width": 0.15,
    "shaping": 1.0,
}


class _Spaces(gym.Env[Any, Any]):
    def __init__(self, n_obs: int) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)


def _model(n_obs: int, learning_rate: Any = None) -> Any:
    """A PPO as RL-Zoo builds it: numbers become ``ConstantSchedule`` objects."""
    import torch.nn as nn
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import ConstantSchedule

    return PPO(
        "MlpPolicy",
        _Spaces(n_obs),
        learning_rate=ConstantSchedule(3e-4) if learning_rate is None else learning_rate,
        clip_range=ConstantSchedule(0.2),
        n_steps=64,
        batch_size=64,
        policy_kwargs={"net_arch": [8, 8], "log_std_init": -0.5, "activation_fn": nn.Tanh},
        seed=0,
        device="cpu",
    )


def _dump(path: Path, data: dict[str, Any]) -> None:
    """What RL-Zoo writes: ``yaml.dump`` of an ``OrderedDict`` of the sorted keys."""
    path.write_text(yaml.dump(OrderedDict([(k, data[k]) for k in sorted(data)])))


def _zoo_run(
    root: Path,
    env_id: str = INTEGRAL,
    *,
    env_kwargs: dict[str, Any] | None = None,
    n_obs: int | None = None,
    config: dict[str, Any] | None = None,
    args: dict[str, Any] | None = None,
    best: bool = False,
) -> Path:
    """``root/ppo/<id>_1`` in RL-Zoo's layout (final model, optional best model)."""
    ekw = dict(ENV_KWARGS if env_kwargs is None else env_kwargs)
    run = root / "ppo" / f"{env_id}_1"
    (run / env_id).mkdir(parents=True)
    n = n_obs if n_obs is not None else observation_size(env_id, ekw.get("n_frames", 8))
    model = _model(n)
    model.save(run / env_id)  # SB3 appends .zip: <run>/<id>.zip, as RL-Zoo saves it
    if best:
        model.save(run / "best_model")
    hp = {
        "batch_size": 64, "clip_range": 0.2, "ent_coef": 0.0, "env_kwargs": ekw,
        "learning_rate": 0.0003, "n_envs": 4, "n_steps": 64, "n_timesteps": 2048,
        "policy": "MlpPolicy",
        "policy_kwargs": "dict(net_arch=[8, 8], log_std_init=-0.5, activation_fn=nn.Tanh)",
        **(config or {}),
    }  # fmt: skip
    _dump(run / env_id / "config.yml", hp)
    cli = {
        "algo": "ppo", "env": env_id, "env_kwargs": None, "eval_env_kwargs": None,
        "gym_packages": ["rotor_gym"], "n_timesteps": 2048, "seed": 7, **(args or {}),
    }  # fmt: skip
    _dump(run / env_id / "args.yml", cli)
    return run


def _suite(folder: Path) -> str:
    """A one-scenario suite of 2 s (the paper's start at 3.5 rad/s), to keep CLI runs short."""
    import json

    path = folder / "short-v1.json"
    path.write_text(json.dumps({
        "name": "short-v1", "version": 1, "description": "2 s, for tests",
        "defaults": {"dt": 0.01, "horizon": 2.0, "t_transient": 1.0, "seed": 0,
                     "x0": [0.0, 0.0, 0.0], "x0_hat": [3.0, 3.0, 3.0]},
        "scenarios": [{"name": "paper-w3.5", "omega_ref": 3.5}],
    }))  # fmt: skip
    return str(path)


def _same_actions(agent: Any, zip_path: Path) -> None:
    """The agent acts as SB3's own load of the (test-made, trusted) zip, bit for bit."""
    from stable_baselines3 import PPO

    reference = PPO.load(zip_path, device="cpu")
    obs = np.random.default_rng(0).normal(size=(16, *agent.model.observation_space.shape))
    obs = obs.astype(np.float32)
    a, _ = agent.predict(obs, deterministic=True)
    b, _ = reference.predict(obs, deterministic=True)
    assert np.array_equal(a, b)


# ------------------------------------------------------------------ run folders
def test_zoo_yaml_is_read_as_plain_data(tmp_path: Path) -> None:
    f = tmp_path / "config.yml"
    _dump(f, {"b": 1, "a": {"x": [1, 2]}, "policy_kwargs": "dict(net_arch=[8])"})
    with pytest.raises(yaml.constructor.ConstructorError):
        yaml.safe_load(f.read_text())  # why a loader of its own is needed
    assert read_zoo_yaml(f) == {"a": {"x": [1, 2]}, "b": 1, "policy_kwargs": "dict(net_arch=[8])"}
    assert type(read_zoo_yaml(f)) is dict


def test_zoo_run_folder_loads_and_acts_as_sb3(tmp_path: Path) -> None:
    run = _zoo_run(tmp_path, best=True)
    final = run / f"{INTEGRAL}.zip"
    for path in (run, run / INTEGRAL, final):
        assert find_zoo_run(path) == (run, final)
    agent = load_agent(run)
    assert agent.env_id == INTEGRAL and agent.n_frames == 8
    assert agent.meta["source"] == "rl-zoo" and agent.meta["model"] == final.name
    assert agent.meta["config"]["env_kwargs"] == ENV_KWARGS
    assert agent.model.learning_rate(1.0) == pytest.approx(3e-4)  # RL-Zoo's ConstantSchedule
    _same_actions(agent, final)
    best = load_agent(run / "best_model.zip")  # a zip inside the run: the run's metadata
    assert best.env_id == INTEGRAL and best.meta["model"] == "best_model.zip"
    # saved as a project agent, it loads again with the same checks
    saved = agent.save(tmp_path / "as-agent")
    again = load_agent(saved)
    assert again.env_id == INTEGRAL and again.meta["source"] == "rl-zoo"
    _same_actions(again, final)


def test_zoo_run_env_kwargs_give_n_frames_and_the_command_line_wins(tmp_path: Path) -> None:
    env_id = "RotorFrictionFrameStack-v0"
    run = _zoo_run(tmp_path / "a", env_id, env_kwargs={**ENV_KWARGS, "n_frames": 16})
    agent = load_agent(run)
    assert agent.env_id == env_id and agent.n_frames == 16
    assert agent.model.observation_space.shape == (33,)
    # --env-kwargs on RL-Zoo's command line replaced the file's env_kwargs
    run = _zoo_run(tmp_path / "b", env_id, env_kwargs={"n_frames": 4}, n_obs=5,
                   args={"env_kwargs": {"n_frames": 2}})  # fmt: skip
    assert read_zoo_run(run).env_kwargs == {"n_frames": 2}
    assert load_agent(run).n_frames == 2


def test_evaluate_command_takes_a_zoo_run(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run = _zoo_run(tmp_path / "logs")
    out = tmp_path / "eval"
    code = main(["evaluate", "--load", str(run), "--suite", _suite(tmp_path), "--no-plots",
                 "--out", str(out)])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert (out / "summary.md").is_file()
    assert "PPO (observer-integral)" in (out / "summary.md").read_text()


# ------------------------------------------------------------------ bare zips
def test_bare_zip_variant_from_name_shape_or_argument(tmp_path: Path) -> None:
    run = _zoo_run(tmp_path / "logs")
    final = run / f"{INTEGRAL}.zip"
    named = tmp_path / "elsewhere" / final.name
    named.parent.mkdir()
    shutil.copy(final, named)  # RL-Zoo's <id>.zip, away from its run
    assert load_agent(named).meta["variant_from"] == "file name"
    plain = tmp_path / "model.zip"
    shutil.copy(final, plain)
    # 6 observations: both integral tasks have them
    with pytest.raises(ValueError, match=r"\(6,\) does not tell.*Integral-v0, .*CondIntegral"):
        load_agent(plain)
    agent = load_agent(plain, variant="observer-integral")
    assert agent.env_id == INTEGRAL and agent.meta == {
        "algo": "ppo", "source": "sb3-zip", "variant_from": "variant"
    }  # fmt: skip
    _same_actions(agent, final)
    with pytest.raises(ValueError, match=r"observes 6 entries, but .*Tracking-v0 gives 5"):
        load_agent(plain, variant="observer")
    with pytest.raises(ValueError, match="unknown policy env 'nope'"):
        load_agent(plain, variant="nope")


def test_bare_zip_of_an_ambiguous_shape_needs_the_variant(tmp_path: Path) -> None:
    plain = tmp_path / "ppo.zip"
    _model(5).save(plain)
    with pytest.raises(ValueError, match=r"\(5,\) does not tell.*variant="):
        load_agent(plain)
    assert load_agent(plain, variant="observer").env_id == "RotorFrictionObservedTracking-v0"
    assert load_agent(plain, variant="state").env_id == "RotorFrictionState-v0"
    stack = load_agent(plain, variant="framestack")  # 5 = 2 n_frames + 1
    assert stack.n_frames == 2
    wide = tmp_path / "wide.zip"
    _model(33).save(wide)  # a frame stack fits every odd size: never guessed
    with pytest.raises(ValueError, match=r"it fits RotorFrictionFrameStack-v0 \(n_frames=16\)"):
        load_agent(wide)
    agent = load_agent(wide, variant="framestack")
    assert agent.env_id == "RotorFrictionFrameStack-v0" and agent.n_frames == 16
    named = tmp_path / "RotorFrictionFrameStack-v0.zip"
    shutil.copy(wide, named)
    assert load_agent(named).n_frames == 16
    for n_obs in (3, 4):  # the base envs' x_hat (3), nothing (4)
        odd = tmp_path / f"odd{n_obs}.zip"
        _model(n_obs).save(odd)
        with pytest.raises(ValueError, match="does not tell"):
            load_agent(odd)
    with pytest.raises(ValueError, match="observes 4 entries"):
        load_agent(tmp_path / "odd4.zip", variant="framestack")


def test_evaluate_command_variant_option(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    plain = tmp_path / "ppo.zip"
    _model(5).save(plain)
    args = ["evaluate", "--load", str(plain), "--suite", _suite(tmp_path), "--no-plots"]
    assert main([*args, "--out", str(tmp_path / "e1")]) == 2
    assert "--variant" in capsys.readouterr().err
    assert main([*args, "--variant", "state", "--out", str(tmp_path / "e2")]) == 0
    assert "PPO (state)" in (tmp_path / "e2" / "summary.md").read_text()


@pytest.mark.parametrize("env_id", list(POLICY_ENVS))
def test_observation_size_is_the_envs(env_id: str) -> None:
    env = gym.make(env_id, n_frames=16)
    assert env.observation_space.shape == (observation_size(env_id, 16),)


# ------------------------------------------------------------------ refusals
def _marker_pickle(marker: Path) -> bytes:
    class Evil:
        def __reduce__(self) -> tuple[Any, ...]:
            return (os.system, (f"touch {marker}",))

    return pickle.dumps(Evil())


def test_vecnormalize_statistics_are_refused_unread(tmp_path: Path) -> None:
    marker = tmp_path / "MARKER"
    run = _zoo_run(tmp_path / "a")
    (run / INTEGRAL / "vecnormalize.pkl").write_bytes(_marker_pickle(marker))
    with pytest.raises(ValueError, match=r"VecNormalize \(vecnormalize.pkl is there\).*never"):
        load_agent(run)
    assert not marker.exists()
    run = _zoo_run(tmp_path / "b", config={"normalize": True})
    with pytest.raises(ValueError, match=r"VecNormalize \(normalize = True\)"):
        load_agent(run)
    run = _zoo_run(tmp_path / "c", config={"normalize": "dict(norm_obs=True)"})
    with pytest.raises(ValueError, match="VecNormalize"):
        load_agent(run)


@pytest.mark.parametrize(
    ("config", "args", "match"),
    [
        ({"frame_stack": 4}, {}, r"changes the observation with \{'frame_stack': 4\}"),
        ({"env_wrapper": "gymnasium.wrappers.ClipAction"}, {}, "env_wrapper"),
        ({}, {"algo": "dqn"}, "algorithm 'dqn' cannot be loaded"),
        ({}, {"env": "CartPole-v1"}, "trained on 'CartPole-v1', which is not a policy env"),
        ({}, {"env": 3}, "must be strings"),
        ({"policy_kwargs": "dict(activation_fn=os.system)"}, {}, "policy_kwargs"),
        ({"env_kwargs": {"n_frames": 0}}, {}, "n_frames 0 is not a positive integer"),
        ({"env_kwargs": [1]}, {}, "env_kwargs is \\[1\\], not a mapping"),
    ],
)
def test_zoo_runs_the_harness_cannot_rebuild_are_refused(
    tmp_path: Path, config: dict, args: dict, match: str
) -> None:
    run = _zoo_run(tmp_path, config=config, args=args)
    with pytest.raises(ValueError, match=match):
        load_agent(run)


def test_zoo_run_checks_the_variant_and_the_model(tmp_path: Path) -> None:
    run = _zoo_run(tmp_path / "a")
    with pytest.raises(ValueError, match=r"variant 'state' given, but the RL-Zoo run"):
        load_agent(run, variant="state")
    assert load_agent(run, variant="observer-integral").env_id == INTEGRAL
    run = _zoo_run(tmp_path / "b", n_obs=5)  # args.yml says integral, the model has 5
    with pytest.raises(ValueError, match="does not fit the model"):
        load_agent(run)
    run = _zoo_run(tmp_path / "c")
    (run / f"{INTEGRAL}.zip").rename(run / "rl_model_2048_steps.zip")
    with pytest.raises(FileNotFoundError, match=r"no final model.*rl_model_2048_steps.zip"):
        load_agent(run)
    assert load_agent(run / "rl_model_2048_steps.zip").env_id == INTEGRAL
    (run / "other").mkdir()
    shutil.copy(run / INTEGRAL / "args.yml", run / "other" / "args.yml")
    shutil.copy(run / INTEGRAL / "config.yml", run / "other" / "config.yml")
    with pytest.raises(ValueError, match="several RL-Zoo config folders"):
        load_agent(run)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("a: !!python/object/apply:os.system ['touch {marker}']", "without running code"),
        ("a: !!python/name:os.system ''", "without running code"),
        ("!!python/object/apply:collections.OrderedDict [[[a, 1], [b]]]", "without running code"),
        ("a: [1, 2", "not valid YAML"),
        ("- 1\n- 2\n", "holds a list, not a mapping"),
    ],
)
def test_zoo_yaml_that_would_run_code_or_is_damaged_is_refused(
    tmp_path: Path, text: str, match: str
) -> None:
    marker = tmp_path / "MARKER"
    run = _zoo_run(tmp_path / "logs")
    (run / INTEGRAL / "config.yml").write_text(text.format(marker=marker))
    with pytest.raises(CorruptFileError, match=match):
        load_agent(run)
    assert not marker.exists()


def test_zoo_yaml_is_bounded(tmp_path: Path) -> None:
    big = tmp_path / "big.yml"
    big.write_text("a: " + "x" * MAX_YAML_BYTES)
    with pytest.raises(CorruptFileError, match="more than the 1 MiB"):
        read_zoo_yaml(big)
    laughs = ["a: &a [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 9):  # 10^9 values once the aliases are expanded
        prev = chr(ord("a") + i - 1)
        name = chr(ord("a") + i)
        laughs.append(f"{name}: &{name} [*{prev}, *{prev}, *{prev}, *{prev}, *{prev}, "
                      f"*{prev}, *{prev}, *{prev}, *{prev}, *{prev}]")  # fmt: skip
    bomb = tmp_path / "bomb.yml"
    bomb.write_text("\n".join(laughs))
    with pytest.raises(CorruptFileError, match="more than 100000 values"):
        read_zoo_yaml(bomb)
    deep = tmp_path / "deep.yml"
    deep.write_text("[" * 200 + "]" * 200)
    with pytest.raises(CorruptFileError, match="nest"):
        read_zoo_yaml(deep)


def test_zoo_linear_schedule_loads_as_the_same_function(tmp_path: Path) -> None:
    zoo_utils = pytest.importorskip("rl_zoo3.utils")
    plain = tmp_path / "lin.zip"
    _model(6, learning_rate=zoo_utils.SimpleLinearSchedule(3e-4)).save(plain)
    agent = load_agent(plain, variant="observer-integral")
    for p in (1.0, 0.5, 0.0):
        assert agent.model.learning_rate(p) == pytest.approx(p * 3e-4, rel=1e-12, abs=1e-18)


# ------------------------------------------------------------------ a genuine RL-Zoo run
@pytest.mark.slow
def test_a_zoo_trained_run_evaluates(tmp_path: Path) -> None:
    """``python -m rl_zoo3.train`` with the shipped file and the evaluation arguments of
    agents.zoo.zoo_eval_env_args (RL-Zoo's eval episodes as long as training's), then
    ``rotor-gym evaluate --load <run>``: 26 to 75 s on 2 shared cores, by load."""
    from agents.zoo import zoo_eval_env_args

    logs = tmp_path / "logs"
    cmd = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", INTEGRAL,
        "--gym-packages", "rotor_gym", "-conf", str(ROOT / "agents/hyperparams/ppo.yml"),
        "-n", "2048", "--eval-freq", "2048", "--eval-episodes", "1", "--seed", "0",
        "-f", str(logs), "--eval-env-kwargs", *zoo_eval_env_args("ppo", INTEGRAL),
    ]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = logs / "ppo" / f"{INTEGRAL}_1"
    assert (run / f"{INTEGRAL}.zip").is_file() and (run / "best_model.zip").is_file()
    with np.load(run / "evaluations.npz", allow_pickle=False) as ev:
        assert ev["ep_lengths"].ravel().tolist() == [1000]  # horizon 10 s, as in training
    agent = load_agent(run)
    assert agent.env_id == INTEGRAL and agent.meta["config"]["env_kwargs"]["horizon"] == 10.0
    out = tmp_path / "eval"
    assert main(["evaluate", "--load", str(run), "--load", str(run / "best_model.zip"),
                 "--scenarios", "paper-w3.5", "--no-plots", "--out", str(out)]) == 0  # fmt: skip
    assert (out / "summary.json").is_file()
