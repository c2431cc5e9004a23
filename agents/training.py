"""Training of Stable-Baselines3 agents on the rotor, crash-safe and resumable.

Layout of a run folder ``out_dir``::

    config.json                 algorithm, env key, seed, resolved hyperparameters
    tb/                         TensorBoard logs (SB3 logger + eval/* scalars)
    checkpoints/latest.json     pointer to the newest complete checkpoint (written last)
    checkpoints/model_<n>.zip   model at step n          } one set per checkpoint,
    checkpoints/replay_<n>.pkl  SAC/TD3 replay buffer    } the two newest are kept
    checkpoints/rng_<n>.pkl     torch/numpy/python RNG states
    evals/step_<n>.json         periodic harness evaluation; evals/history.json
    best/model.zip              best periodic evaluation (+ agent.json)
    final/model.zip             final model (+ agent.json), loadable by load_agent

Every file is written atomically (:mod:`agents.io`), so ``kill -9`` at any time leaves
the last complete checkpoint usable; ``train(..., resume=True)`` continues from it and
loses at most one checkpoint interval. Episodes running at the interruption are
restarted (a resumed run is not bit-identical to an uninterrupted one, but it is
deterministic given the checkpoint).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import os
import pickle
import random
import time
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from agents.envs import env_key, make_policy_env, split_env_key
from agents.io import (
    CorruptFileError,
    atomic_path,
    atomic_write_bytes,
    atomic_write_json,
    check_zip,
    read_json,
)
from rotor_gym.extras import require, requires_extra

with requires_extra("agents.training (training and loading SB3 agents)"):
    import yaml
# torch and SB3 are imported where used (slow imports); check up front that they exist
require("agents.training (training and loading SB3 agents)", "torch", "stable_baselines3")

__all__ = [
    "ALGOS",
    "Agent",
    "TrainConfig",
    "TrainResult",
    "load_agent",
    "load_hyperparams",
    "make_config",
    "make_vec_env",
    "train",
]

#: Algorithms by name (lower case, as in the hyperparameter file names).
ALGOS = ("ppo", "sac", "td3", "a2c")
_OFF_POLICY = ("sac", "td3")
_OWN_KEYS = (
    "n_timesteps", "n_envs", "policy", "env_kwargs", "randomize", "n_frames",
    "eval_freq", "checkpoint_freq", "eval_suite", "shaping", "observer_kwargs",
)  # fmt: skip
_KEEP_CHECKPOINTS = 2


def _algo_class(algo: str) -> type[Any]:
    import stable_baselines3 as sb3

    classes: dict[str, type[Any]] = {
        "ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3, "a2c": sb3.A2C,
    }  # fmt: skip
    if algo not in classes:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {ALGOS}")
    return classes[algo]


def load_hyperparams(algo: str, key: str, path: str | Path | None = None) -> dict[str, Any]:
    """Hyperparameters of ``algo`` for the env key (e.g. ``RotorFriction-v0-observer``).

    Parameters
    ----------
    algo : str
        ``"ppo"``, ``"sac"``, ... (the file ``agents/hyperparams/<algo>.yml``).
    key : str
        Env key or bare variant name.
    path : path, optional
        Another YAML file with the same layout.

    Raises
    ------
    ValueError
        Unknown algorithm, missing file, or no entry for the key.
    """
    algo = algo.lower()
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {ALGOS}")
    full = env_key(split_env_key(key))
    if path is None:
        res = resources.files("agents") / "hyperparams" / f"{algo}.yml"
        if not res.is_file():
            raise ValueError(f"no hyperparameter file agents/hyperparams/{algo}.yml")
        text = res.read_text("utf-8")
        where = f"agents/hyperparams/{algo}.yml"
    else:
        text = Path(path).read_text("utf-8")
        where = str(path)
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{where} is not valid YAML: {exc}") from None
    if full not in data:
        raise ValueError(f"{where} has no entry {full!r}; entries: {sorted(data)}")
    return copy.deepcopy(dict(data[full]))


@dataclass(frozen=True)
class TrainConfig:
    """Resolved configuration of one training run (saved as ``config.json``)."""

    algo: str
    env_key: str
    seed: int
    n_timesteps: int
    n_envs: int
    policy: str
    algo_kwargs: dict[str, Any]
    env_kwargs: dict[str, Any]
    randomize: dict[str, float]
    n_frames: int
    eval_freq: int
    checkpoint_freq: int
    eval_suite: str
    shaping: float = 0.0
    observer_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def variant(self) -> str:
        """Observation variant (``observer``, ``framestack`` or ``state``)."""
        return split_env_key(self.env_key)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        return dataclasses.asdict(self)

    def fingerprint(self) -> str:
        """Hash of everything that defines the run except its length and the frequencies
        (a resumed run must match it)."""
        d = self.as_dict()
        for k in ("n_timesteps", "eval_freq", "checkpoint_freq"):
            d.pop(k)
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or int(value) != value or int(value) < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def make_config(
    algo: str,
    key: str,
    *,
    seed: int = 0,
    n_timesteps: int | None = None,
    overrides: Mapping[str, Any] | None = None,
    hyperparams_path: str | Path | None = None,
) -> TrainConfig:
    """Resolve the hyperparameters of ``(algo, key)`` plus ``overrides`` into a config."""
    hp = load_hyperparams(algo, key, hyperparams_path)
    for k, v in dict(overrides or {}).items():
        if isinstance(v, Mapping) and isinstance(hp.get(k), Mapping):
            hp[k] = {**hp[k], **v}
        else:
            hp[k] = v
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    rnd = dict(hp.get("randomize") or {"low": 1.5, "high": 6.5, "p_rest": 0.5})
    unknown = set(rnd) - {"low", "high", "p_rest"}
    if unknown:
        raise ValueError(f"randomize has unknown keys {sorted(unknown)}")
    steps = n_timesteps if n_timesteps is not None else hp.get("n_timesteps", 100_000)
    return TrainConfig(
        algo=algo.lower(),
        env_key=env_key(split_env_key(key)),
        seed=int(seed),
        n_timesteps=_positive_int("n_timesteps", steps),
        n_envs=_positive_int("n_envs", hp.get("n_envs", 1)),
        policy=str(hp.get("policy", "MlpPolicy")),
        algo_kwargs={k: v for k, v in hp.items() if k not in _OWN_KEYS},
        env_kwargs=dict(hp.get("env_kwargs") or {}),
        randomize={k: float(v) for k, v in rnd.items()},
        n_frames=_positive_int("n_frames", hp.get("n_frames", 8)),
        eval_freq=_positive_int("eval_freq", hp.get("eval_freq", 50_000)),
        checkpoint_freq=_positive_int("checkpoint_freq", hp.get("checkpoint_freq", 20_000)),
        eval_suite=str(hp.get("eval_suite", "smoke-v1")),
        shaping=float(hp.get("shaping", 0.0)),
        observer_kwargs=dict(hp.get("observer_kwargs") or {}),
    )


def _policy_kwargs(raw: Mapping[str, Any] | None) -> dict[str, Any]:
    """YAML-friendly ``policy_kwargs``: ``activation_fn`` given by its ``torch.nn`` name."""
    import torch.nn as nn

    kw = dict(raw or {})
    act = kw.get("activation_fn")
    if isinstance(act, str):
        cls = getattr(nn, act, None)
        if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
            raise ValueError(f"policy_kwargs.activation_fn {act!r} is not a torch.nn module")
        kw["activation_fn"] = cls
    return kw


def _env_factory(config: TrainConfig, rank: int) -> Callable[[], gym.Env[Any, Any]]:
    def factory() -> gym.Env[Any, Any]:
        from stable_baselines3.common.monitor import Monitor

        r = config.randomize
        env = make_policy_env(
            config.variant,
            env_kwargs=config.env_kwargs,
            randomize=(r.get("low", 1.5), r.get("high", 6.5), r.get("p_rest", 0.5)),
            n_frames=config.n_frames,
            shaping=config.shaping,
            observer_kwargs=config.observer_kwargs,
        )
        return Monitor(env)

    return factory


def make_vec_env(config: TrainConfig) -> Any:
    """``DummyVecEnv`` of ``config.n_envs`` training envs (seeded by the model)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([_env_factory(config, i) for i in range(config.n_envs)])


@dataclass
class Agent:
    """A trained SB3 model with what the harness needs to run it.

    Callable ``obs -> action`` (deterministic), with ``variant`` and ``n_frames`` telling
    :func:`agents.evaluate` which observation to build.
    """

    model: Any
    variant: str
    n_frames: int = 8
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """Display name, e.g. ``PPO (observer)``."""
        return f"{type(self.model).__name__} ({self.variant})"

    @property
    def __name__(self) -> str:  # used by agents.policies.as_policy for labels
        return self.name

    def __call__(self, obs: NDArray[Any]) -> NDArray[np.float32]:
        """Deterministic action of the model."""
        action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.float32)

    def save(self, path: str | Path) -> Path:
        """Save ``model.zip`` and ``agent.json`` to the folder ``path`` (atomically)."""
        folder = Path(path)
        folder.mkdir(parents=True, exist_ok=True)
        with atomic_path(folder / "model.zip") as tmp:
            self.model.save(tmp)
        atomic_write_json(
            folder / "agent.json",
            {**self.meta, "variant": self.variant, "n_frames": self.n_frames},
        )
        return folder / "model.zip"


def load_agent(path: str | Path, device: str = "cpu") -> Agent:
    """Load an agent saved by :func:`train` / :meth:`Agent.save`.

    Parameters
    ----------
    path : path
        A run folder (loads ``final/``), an agent folder (with ``model.zip`` and
        ``agent.json``) or the ``model.zip`` itself (``agent.json`` beside it).

    Raises
    ------
    FileNotFoundError
        If nothing loadable is there.
    CorruptFileError
        If the zip or the JSON is damaged.
    ValueError
        If ``agent.json`` names an unknown algorithm or variant.
    """
    p = Path(path)
    if p.is_dir() and (p / "final").is_dir() and not (p / "model.zip").exists():
        p = p / "final"
    model_path = p if p.suffix == ".zip" else p / "model.zip"
    meta_path = model_path.parent / "agent.json"
    check_zip(model_path)
    if not meta_path.is_file():
        raise FileNotFoundError(f"no agent.json beside {model_path}")
    meta = read_json(meta_path)
    algo = str(meta.get("algo", "")).lower()
    variant = split_env_key(str(meta.get("variant", "")))
    cls = _algo_class(algo)
    try:
        model = cls.load(model_path, device=device)
    except (zipfile.BadZipFile, EOFError, pickle.UnpicklingError, KeyError) as exc:
        raise CorruptFileError(f"cannot load model {model_path}: {exc}") from None
    return Agent(model, variant, int(meta.get("n_frames", 8)), dict(meta))


@dataclass(frozen=True)
class TrainResult:
    """Outcome of :func:`train`."""

    out_dir: Path
    final_model: Path
    num_timesteps: int
    wall_time: float
    resumed_from: int | None
    history: list[dict[str, Any]]


# ---------------------------------------------------------------- checkpoints
def _rng_state() -> dict[str, Any]:
    """Global RNG states SB3 draws from (python, legacy numpy global, torch)."""
    import torch

    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),  # noqa: NPY002  (SB3 seeds the legacy global RNG)
        "torch": torch.get_rng_state(),
    }


def _set_rng_state(state: Mapping[str, Any]) -> None:
    import torch

    try:
        random.setstate(state["python"])
        np.random.set_state(state["numpy"])  # noqa: NPY002
        torch.set_rng_state(state["torch"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CorruptFileError(f"checkpoint RNG state is invalid: {exc}") from None


def _read_pickle(path: Path) -> Any:
    try:
        with open(path, "rb") as fh:
            return pickle.load(fh)
    except (pickle.UnpicklingError, EOFError, AttributeError, ValueError) as exc:
        raise CorruptFileError(f"{path} is corrupt or truncated: {exc}") from None


class _Checkpointer:
    """Writes and finds the checkpoints of a run folder."""

    def __init__(self, out_dir: Path, off_policy: bool) -> None:
        self.dir = out_dir / "checkpoints"
        self.off_policy = off_policy

    def save(self, model: Any, elapsed: float) -> dict[str, Any]:
        self.dir.mkdir(parents=True, exist_ok=True)
        n = int(model.num_timesteps)
        entry: dict[str, Any] = {"step": n, "elapsed": elapsed, "model": f"model_{n}.zip"}
        with atomic_path(self.dir / entry["model"]) as tmp:
            model.save(tmp)
        if self.off_policy:
            entry["replay_buffer"] = f"replay_{n}.pkl"
            with atomic_path(self.dir / entry["replay_buffer"]) as tmp:
                model.save_replay_buffer(tmp)
        entry["rng"] = f"rng_{n}.pkl"
        atomic_write_bytes(self.dir / entry["rng"], pickle.dumps(_rng_state()))
        atomic_write_json(self.dir / "latest.json", entry)  # the commit point
        self._prune(n)
        return entry

    def _prune(self, newest: int) -> None:
        steps = sorted({int(p.stem.split("_")[1]) for p in self.dir.glob("model_*.zip")})
        for s in steps[:-_KEEP_CHECKPOINTS]:
            if s == newest:
                continue
            for name in (f"model_{s}.zip", f"replay_{s}.pkl", f"rng_{s}.pkl"):
                (self.dir / name).unlink(missing_ok=True)

    def latest(self) -> dict[str, Any] | None:
        ptr = self.dir / "latest.json"
        if not ptr.is_file():
            return None
        entry = read_json(ptr)
        if not isinstance(entry, dict) or "model" not in entry or "step" not in entry:
            raise CorruptFileError(f"{ptr} does not describe a checkpoint: {entry!r}")
        check_zip(self.dir / entry["model"])
        return entry


def _score(agg: Mapping[str, float]) -> tuple[float, float, float]:
    """Ranking of periodic evaluations: settled count, then low stuck time, then return."""
    return (agg["n_settled"], -agg["stuck_fraction"], agg["episode_return"])


def train(
    algo: str,
    key: str,
    out_dir: str | Path,
    *,
    seed: int = 0,
    n_timesteps: int | None = None,
    overrides: Mapping[str, Any] | None = None,
    hyperparams_path: str | Path | None = None,
    resume: bool = False,
    progress_bar: bool = False,
    tensorboard: bool = True,
    evaluate_during_training: bool = True,
    verbose: int = 0,
) -> TrainResult:
    """Train ``algo`` on the env variant ``key`` and save the final agent.

    Parameters
    ----------
    algo : str
        ``"ppo"``, ``"sac"``, ``"td3"`` or ``"a2c"``.
    key : str
        ``"RotorFriction-v0-observer"`` / ``-framestack`` / ``-state`` (or the bare
        variant).
    out_dir : path
        Run folder (see the module docstring).
    seed : int
        Seed of the model, the envs and all RNGs.
    n_timesteps : int, optional
        Total environment steps (default: the hyperparameter file's ``n_timesteps``).
    overrides : mapping, optional
        Hyperparameters replacing the file's (mappings are merged one level deep).
    hyperparams_path : path, optional
        Another hyperparameter YAML file.
    resume : bool
        Continue from the last checkpoint in ``out_dir`` (the config must match).
    progress_bar : bool
        SB3's tqdm/rich progress bar.
    tensorboard : bool
        Write TensorBoard logs to ``out_dir/tb``.
    evaluate_during_training : bool
        Run the harness on ``eval_suite`` every ``eval_freq`` steps.
    verbose : int
        SB3 verbosity.

    Returns
    -------
    TrainResult

    Raises
    ------
    ValueError
        Bad arguments, or ``resume`` with a different configuration; also if ``out_dir``
        already holds a run and ``resume`` is false.
    CorruptFileError
        If the checkpoint to resume from is damaged.
    KeyboardInterrupt
        Re-raised after saving a checkpoint at the interruption.
    """
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    config = make_config(
        algo,
        key,
        seed=seed,
        n_timesteps=n_timesteps,
        overrides=overrides,
        hyperparams_path=hyperparams_path,
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg_path = out / "config.json"
    ckpt = _Checkpointer(out, config.algo in _OFF_POLICY)
    cls = _algo_class(config.algo)
    vec_env = make_vec_env(config)
    latest = None
    if cfg_path.exists():
        saved = read_json(cfg_path)
        if not resume:
            raise ValueError(
                f"{out} already holds a run (config.json); pass resume=True "
                "to continue it or choose a new folder"
            )
        if saved.get("fingerprint") != config.fingerprint():
            raise ValueError(
                f"cannot resume {out}: its configuration differs from the "
                f"requested one ({saved.get('config')} vs {config.as_dict()})"
            )
        latest = ckpt.latest()
    atomic_write_json(cfg_path, {"config": config.as_dict(), "fingerprint": config.fingerprint()})
    tb = str(out / "tb") if tensorboard else None
    elapsed0 = 0.0
    if latest is not None:
        model = cls.load(ckpt.dir / latest["model"], env=vec_env, device="cpu", tensorboard_log=tb)
        if "replay_buffer" in latest:
            model.load_replay_buffer(ckpt.dir / latest["replay_buffer"])
        elapsed0 = float(latest.get("elapsed", 0.0))
        rng = _read_pickle(ckpt.dir / latest["rng"])
        _set_rng_state(rng)
        # the episodes cut by the interruption restart, seeded from the step count
        vec_env.seed(config.seed + int(latest["step"]))
    else:
        kwargs = dict(config.algo_kwargs)
        kwargs["policy_kwargs"] = _policy_kwargs(kwargs.get("policy_kwargs"))
        model = cls(
            config.policy,
            vec_env,
            seed=config.seed,
            device="cpu",
            verbose=verbose,
            tensorboard_log=tb,
            **kwargs,
        )
    history_path = out / "evals" / "history.json"
    history: list[dict[str, Any]] = read_json(history_path) if history_path.exists() else []
    start = time.perf_counter()

    def elapsed() -> float:
        return elapsed0 + time.perf_counter() - start

    class _Callback(BaseCallback):
        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.last_ckpt = int(model.num_timesteps)
            self.last_eval = int(model.num_timesteps)
            self.best = max((_score(h["aggregate"]) for h in history), default=None)

        def _on_step(self) -> bool:
            n = self.num_timesteps
            if n - self.last_ckpt >= config.checkpoint_freq:
                ckpt.save(self.model, elapsed())
                self.last_ckpt = n
            if evaluate_during_training and n - self.last_eval >= config.eval_freq:
                self._evaluate()
                self.last_eval = n
            return True

        def _evaluate(self) -> None:
            from agents.evaluation import evaluate

            agent = Agent(
                self.model,
                config.variant,
                config.n_frames,
                {"algo": config.algo, "env_key": config.env_key},
            )
            res = evaluate(agent, config.eval_suite, record=False)
            agg = res.aggregate
            for k in (
                "stuck_fraction",
                "tracking_rms",
                "peak_to_peak",
                "effort_rms",
                "episode_return",
                "n_settled",
            ):
                self.logger.record(f"eval/{k}", agg[k])
            rec = {"step": int(self.num_timesteps), "elapsed": elapsed(), "aggregate": agg}
            history.append(rec)
            atomic_write_json(out / "evals" / f"step_{self.num_timesteps}.json", res.to_dict())
            atomic_write_json(history_path, history)
            if self.best is None or _score(agg) > self.best:
                self.best = _score(agg)
                agent.meta.update(_meta(config, int(self.num_timesteps), elapsed()))
                agent.save(out / "best")

    remaining = config.n_timesteps - int(model.num_timesteps)
    resumed_from = int(latest["step"]) if latest is not None else None
    try:
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=_Callback(),
                progress_bar=progress_bar,
                tb_log_name=config.algo.upper(),
                reset_num_timesteps=latest is None,
            )
    except KeyboardInterrupt:
        ckpt.save(model, elapsed())
        raise
    wall = elapsed()
    ckpt.save(model, wall)
    agent = Agent(
        model, config.variant, config.n_frames, _meta(config, int(model.num_timesteps), wall)
    )
    final = agent.save(out / "final")
    vec_env.close()
    return TrainResult(out, final, int(model.num_timesteps), wall, resumed_from, history)


def _meta(config: TrainConfig, steps: int, wall: float) -> dict[str, Any]:
    import stable_baselines3 as sb3
    import torch

    return {
        "algo": config.algo,
        "env_key": config.env_key,
        "variant": config.variant,
        "n_frames": config.n_frames,
        "seed": config.seed,
        "num_timesteps": steps,
        "train_wall_time_s": wall,
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "sb3_version": sb3.__version__,
        "config": config.as_dict(),
    }
