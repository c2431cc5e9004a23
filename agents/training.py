"""Training of Stable-Baselines3 agents on the rotor, crash-safe and resumable.

Layout of a run folder ``out_dir``::

    .lock                       held while a process writes here (agents.locks)
    config.json                 algorithm, policy env id, seed, resolved hyperparameters
    tb/                         TensorBoard logs (SB3 logger + eval/* scalars)
    checkpoints/latest.json     pointer to the newest complete checkpoint (written last)
    checkpoints/model_<n>.zip   model at step n              } one set per checkpoint
    checkpoints/replay_<n>.npz  SAC/TD3 replay buffer        } (agents.checkpoints),
    checkpoints/state_<n>.json  RNG states, elapsed time     } the two newest are kept
    evals/step_<n>.json         periodic harness evaluation; evals/history.json
    best/model.zip              best periodic evaluation (+ agent.json)
    final/model.zip             final model (+ agent.json), loadable by load_agent

Every file is written atomically (:mod:`agents.io`), so ``kill -9`` at any time leaves
the last complete checkpoint usable; ``train(..., resume=True)`` continues from it and
loses at most one checkpoint interval (a damaged newest checkpoint: from the one before,
with a warning). Episodes running at the interruption are restarted (a resumed run is
not bit-identical to an uninterrupted one, but it is deterministic given the
checkpoint). Nothing read back runs code (:mod:`agents.safe_load`).

The steps of :func:`train`, each its own function (as in RL-Zoo's ``ExperimentManager``):
:func:`make_config` (setup), :func:`make_training_env` (env creation),
:func:`setup_model` (new or resumed model), :func:`make_callbacks` and ``model.learn``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import numbers
import os
import shutil
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from agents import zoo
from agents.artifacts import Agent, list_pretrained, load_agent
from agents.checkpoints import (
    Checkpoint,
    Checkpointer,
    load_replay_buffer,
    restore_episode_stats,
    set_rng_state,
)
from agents.envs import make_policy_env, policy_env_id
from agents.envs.factory import estimator_kwargs, feedforward_of, with_default_estimator
from agents.envs.setpoints import (
    RANDOMIZE_KEYS,
    TRAINING_RANDOMIZE,
    check_randomize,
    randomize_tuple,
)
from agents.io import CorruptFileError, atomic_write_json, read_json, remove_stale_temporaries
from agents.locks import folder_lock
from agents.safe_load import load_sb3_model
from agents.scenarios import load_suite
from agents.zoo import ALGOS, algo_class, resolve_policy_kwargs
from rotor_gym.extras import require, requires_extra

with requires_extra("agents.training (training and loading SB3 agents)"):
    import yaml  # noqa: F401  (read by agents.zoo: fail here, naming the extra)
# torch and SB3 are imported where used (slow imports); check up front that they exist
require("agents.training (training and loading SB3 agents)", "torch", "stable_baselines3")

__all__ = [
    "ALGOS",
    "MAX_N_ENVS",
    "Agent",
    "TrainConfig",
    "TrainResult",
    "list_pretrained",
    "load_agent",
    "make_callbacks",
    "make_config",
    "make_training_env",
    "make_vec_env",
    "setup_model",
    "train",
]

_OFF_POLICY = ("sac", "td3")
_OWN_KEYS = (
    "n_timesteps", "n_envs", "policy", "env_kwargs", "randomize", "n_frames",
    "eval_freq", "checkpoint_freq", "eval_suite", "shaping", "observer_kwargs",
    "parity_suite", "parity_ratio", "parity_freq", "feedforward",
)  # fmt: skip


@dataclass(frozen=True)
class TrainConfig:
    """Resolved configuration of one training run (saved as ``config.json``)."""

    algo: str
    env_id: str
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
    #: suite of the stop-at-parity check (:mod:`agents.parity`); ``None``: train the budget
    parity_suite: str | None = None
    parity_ratio: float = 1.05
    parity_freq: int = 50_000
    #: the policy acts around the set-point's steady-state input (agents.envs.SetpointFeedforward)
    feedforward: bool = False

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        return dataclasses.asdict(self)

    def fingerprint(self) -> str:
        """Hash of everything that defines the run except its length and the frequencies
        (a resumed run must match it)."""
        d = self.as_dict()
        for k in ("n_timesteps", "eval_freq", "checkpoint_freq", "parity_freq"):
            d.pop(k)
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


#: Most sub-envs of one run (the largest batch docs/vector.md measures); more would take
#: the memory of the machine before the first step.
MAX_N_ENVS = 8192


def _real(value: Any) -> bool:
    """Whether ``value`` is a real number (Python or numpy; not a bool)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _positive_int(name: str, value: Any, most: int | None = None) -> int:
    if not _real(value) or not math.isfinite(value) or int(value) != value or int(value) < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if most is not None and value > most:
        raise ValueError(f"{name} must be at most {most}, got {value!r}")
    return int(value)


def _mapping(name: str, value: Any) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ValueError(f"{name} must be a mapping, got {value!r}")
    return dict(value)


def make_config(
    algo: str,
    env_id: str,
    *,
    seed: int = 0,
    n_timesteps: int | None = None,
    overrides: Mapping[str, Any] | None = None,
    hyperparams_path: str | Path | None = None,
) -> TrainConfig:
    """Resolve the hyperparameters of ``(algo, env_id)`` plus ``overrides`` into a config.

    ``env_id`` is a registered policy env id (or its alias, :func:`agents.envs.policy_env_id`);
    the hyperparameters are its entry of ``agents/hyperparams/<algo>.yml``
    (:func:`agents.zoo.load_hyperparams`) or of ``hyperparams_path``. A
    ``policy_kwargs`` override may be RL-Zoo's string ``"dict(net_arch=[8])"``.

    Everything is checked here, before a run folder exists: the trainer's keys (positive
    integers, ``n_envs <= MAX_N_ENVS``, mappings, the set-point distribution) and the
    algorithm's arguments against its SB3 constructor
    (:func:`agents.zoo.check_algo_kwargs`: names, types, ranges, ``policy_kwargs``).

    Raises
    ------
    ValueError
        Naming the first bad argument.
    """
    hp = zoo.load_hyperparams(algo, env_id, hyperparams_path)
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ValueError(f"overrides must be a mapping, got {overrides!r}")
    overrides = dict(overrides or {})
    for k, v in overrides.items():
        if not isinstance(k, str):
            raise ValueError(f"override names must be strings, got {k!r}")
        if k == "policy_kwargs" and isinstance(v, str):  # RL-Zoo's "dict(net_arch=[8])"
            v = zoo.parse_policy_kwargs(v)
        if isinstance(v, Mapping) and isinstance(hp.get(k), Mapping):
            hp[k] = {**hp[k], **v}
        else:
            hp[k] = v
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    # the policy env's own keyword arguments (agents.envs.policy_env) live in env_kwargs
    ekw = _mapping("env_kwargs", hp.get("env_kwargs"))
    for k in ("randomize", "n_frames", "shaping", "observer_kwargs", "feedforward"):
        if k in ekw:
            value = ekw.pop(k)
            if k not in overrides:  # a top-level override wins over the file's env_kwargs
                hp[k] = value
    hp["env_kwargs"] = ekw
    rnd = _mapping("randomize", hp.get("randomize") or TRAINING_RANDOMIZE)
    try:
        check_randomize(*(randomize_tuple(rnd) or ()))
    except ValueError as exc:
        raise ValueError(f"randomize {rnd}: {exc}") from None
    shaping = hp.get("shaping", 0.0)
    if not _real(shaping) or not (math.isfinite(shaping) and shaping >= 0.0):
        raise ValueError(f"shaping must be a finite number >= 0, got {shaping!r}")
    eval_suite = hp.get("eval_suite", "smoke-v1")
    if not isinstance(eval_suite, str):
        raise ValueError(f"eval_suite must be a suite name or JSON path, got {eval_suite!r}")
    parity_suite = hp.get("parity_suite")
    if parity_suite is not None and not isinstance(parity_suite, str):
        raise ValueError(
            f"parity_suite must be a suite name, a JSON path or null, got {parity_suite!r}"
        )
    parity_ratio = hp.get("parity_ratio", 1.05)
    if not _real(parity_ratio) or not (math.isfinite(parity_ratio) and parity_ratio > 0.0):
        raise ValueError(f"parity_ratio must be a finite number > 0, got {parity_ratio!r}")
    steps = n_timesteps if n_timesteps is not None else hp.get("n_timesteps", 100_000)
    n_envs = _positive_int("n_envs", hp.get("n_envs", 1), MAX_N_ENVS)
    policy = hp.get("policy", "MlpPolicy")
    algo_kwargs = {k: v for k, v in hp.items() if k not in _OWN_KEYS}
    # the algorithm's arguments against its constructor: names, types, ranges
    zoo.check_algo_kwargs(algo.lower(), policy, algo_kwargs, n_envs=n_envs, trainer_keys=_OWN_KEYS)
    return TrainConfig(
        algo=algo.lower(),
        env_id=policy_env_id(env_id),
        seed=int(seed),
        n_timesteps=_positive_int("n_timesteps", steps),
        n_envs=n_envs,
        policy=policy,
        algo_kwargs=algo_kwargs,
        env_kwargs=ekw,
        randomize=dict(zip(RANDOMIZE_KEYS, randomize_tuple(rnd) or (), strict=True)),
        n_frames=_positive_int("n_frames", hp.get("n_frames", 8)),
        eval_freq=_positive_int("eval_freq", hp.get("eval_freq", 50_000)),
        checkpoint_freq=_positive_int("checkpoint_freq", hp.get("checkpoint_freq", 20_000)),
        eval_suite=eval_suite,
        shaping=float(shaping),
        # the id's default estimator written out (torque features: the encoder observer),
        # so that the parity target, agent.json and the evaluation all name it
        observer_kwargs=with_default_estimator(
            env_id, _mapping("observer_kwargs", hp.get("observer_kwargs"))
        )
        or {},
        parity_suite=parity_suite,
        parity_ratio=float(parity_ratio),
        parity_freq=_positive_int("parity_freq", hp.get("parity_freq", 50_000)),
        feedforward=feedforward_of(env_id, hp.get("feedforward")),
    )


# ------------------------------------------------------------------ env creation
def _env_factory(config: TrainConfig, rank: int) -> Callable[[], gym.Env[Any, Any]]:
    def factory() -> gym.Env[Any, Any]:
        from stable_baselines3.common.monitor import Monitor

        r = config.randomize
        env = make_policy_env(
            config.env_id,
            env_kwargs=config.env_kwargs,
            randomize=randomize_tuple(r),
            n_frames=config.n_frames,
            shaping=config.shaping,
            observer_kwargs=config.observer_kwargs,
            feedforward=config.feedforward,
        )
        return Monitor(env)

    return factory


def make_training_env(config: TrainConfig, *, batched: bool = True) -> Any:
    """The training ``VecEnv``: ``config.n_envs`` policy envs (seeded by the model).

    The one place :func:`train` creates envs. ``batched`` (default): the policy env's
    vector entry point (:class:`agents.vector_envs.PolicyVectorEnv`: all plants and
    observers stepped together, the full 10-sub-step observer unless ``observer_kwargs``
    says otherwise) behind :class:`agents.vec_env.SB3VecEnv` and ``VecMonitor``;
    otherwise a ``DummyVecEnv`` of ``Monitor``-ed single envs, which gives the same
    observations, rewards and episodes. Both log ``rollout/ep_*``.
    """
    if not batched:
        from stable_baselines3.common.vec_env import DummyVecEnv

        return DummyVecEnv([_env_factory(config, i) for i in range(config.n_envs)])
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.vec_env import SB3VecEnv

    vector_env = gym.make_vec(
        config.env_id,
        num_envs=config.n_envs,
        vectorization_mode="vector_entry_point",
        randomize=dict(config.randomize),
        shaping=config.shaping,
        n_frames=config.n_frames,
        observer_kwargs=dict(config.observer_kwargs),
        feedforward=config.feedforward,
        **config.env_kwargs,
    )
    return VecMonitor(SB3VecEnv(vector_env))


def make_vec_env(config: TrainConfig) -> Any:
    """``DummyVecEnv`` of ``config.n_envs`` training envs (alias of :func:`make_training_env`)."""
    return make_training_env(config)


# ------------------------------------------------------------------------- model
def _algo_kwargs(config: TrainConfig) -> dict[str, Any]:
    """What the saved model must agree with (for :func:`agents.safe_load.load_sb3_model`)."""
    return {**config.algo_kwargs, "policy": config.policy}


def setup_model(
    config: TrainConfig,
    vec_env: Any,
    checkpointer: Checkpointer,
    *,
    resume: bool,
    tensorboard_log: str | None = None,
    verbose: int = 0,
) -> tuple[Any, Checkpoint | None]:
    """A new model, or with ``resume`` the model of the newest usable checkpoint.

    Resuming restores the model, the replay buffer (SAC/TD3), the RNG states and SB3's
    episode statistics, and reseeds the envs from the step count (the episodes cut by
    the interruption restart). A damaged checkpoint is skipped with a warning; with no
    checkpoint at all the run starts from scratch.

    Returns
    -------
    (model, checkpoint)
        ``checkpoint`` is the one resumed from, or None for a new model.

    Raises
    ------
    CorruptFileError
        If checkpoints exist but none is usable.
    """

    def restore(ckpt: Checkpoint, state: dict[str, Any]) -> Any:
        model = load_sb3_model(
            ckpt.model,
            config.algo,
            algo_kwargs=_algo_kwargs(config),
            env=vec_env,
            device="cpu",
            tensorboard_log=tensorboard_log,
        )
        fill = load_replay_buffer(model, ckpt.replay_buffer) if ckpt.replay_buffer else None
        set_rng_state(state["rng"], source=str(ckpt.state))  # validates, then sets
        if fill is not None:
            fill()
        restore_episode_stats(model, state)
        return model

    found = checkpointer.resume(restore) if resume else None
    if found is not None:
        ckpt, model = found
        # the episodes cut by the interruption restart, seeded from the step count
        vec_env.seed(config.seed + ckpt.step)
        return model, ckpt
    kwargs = zoo.resolve_schedules(config.algo_kwargs)  # RL-Zoo's "lin_<x>"
    kwargs["policy_kwargs"] = resolve_policy_kwargs(kwargs.get("policy_kwargs"))
    try:
        model = algo_class(config.algo)(
            config.policy,
            vec_env,
            seed=config.seed,
            device="cpu",
            verbose=verbose,
            tensorboard_log=tensorboard_log,
            **kwargs,
        )
    except (AssertionError, TypeError, ValueError) as exc:
        # what make_config's checks do not foresee: SB3's own message, on one line
        message = " ".join(str(exc).split())
        raise ValueError(
            f"{config.algo.upper()} rejects the hyperparameters {kwargs}: {message}"
        ) from exc
    return model, None


# --------------------------------------------------------------------- callbacks
def make_callbacks(
    config: TrainConfig,
    out_dir: Path,
    checkpointer: Checkpointer,
    clock: Any,
    history: list[dict[str, Any]],
    *,
    evaluate_during_training: bool = True,
) -> list[Any]:
    """The callbacks of a run: checkpoints, then (optionally) the periodic evaluation."""
    from agents.callbacks import CheckpointCallback, EvalCallback

    callbacks: list[Any] = [CheckpointCallback(checkpointer, config.checkpoint_freq, clock)]
    if evaluate_during_training:
        callbacks.append(
            EvalCallback(
                out_dir,
                config.eval_freq,
                config.eval_suite,
                config.env_id,
                config.n_frames,
                history,
                lambda steps, wall: _meta(config, steps, wall),
                clock,
                {"algo": config.algo, "env_id": config.env_id, "feedforward": config.feedforward},
                observer_kwargs=config.observer_kwargs,
            )
        )
    return callbacks


@dataclass(frozen=True)
class TrainResult:
    """Outcome of :func:`train`."""

    out_dir: Path
    final_model: Path
    num_timesteps: int
    wall_time: float
    resumed_from: int | None
    history: list[dict[str, Any]]
    #: ``parity.json`` of the run (:class:`agents.callbacks.ParityCallback`), or ``None``
    parity: dict[str, Any] | None = None

    @property
    def parity_reached(self) -> dict[str, Any] | None:
        """``{"step", "elapsed"}`` of the evaluation that reached parity, or ``None``."""
        return None if self.parity is None else self.parity.get("reached")


def make_parity_callback(config: TrainConfig, out_dir: Path, clock: Any) -> Any:
    """The stop-at-parity callback of a run (:class:`agents.callbacks.ParityCallback`), or
    ``None`` when ``config.parity_suite`` is ``None``. The LQI's figure on the suite
    (:func:`agents.parity.parity_target`, a second or two) is measured at the first
    evaluation."""
    if config.parity_suite is None:
        return None
    from agents.callbacks import ParityCallback
    from agents.parity import parity_target

    suite = config.parity_suite

    def target() -> Any:
        return parity_target(
            suite, observer_kwargs=config.observer_kwargs, ratio=config.parity_ratio
        )

    saved = out_dir / "parity.json"
    earlier: list[dict[str, Any]] = []
    if saved.exists():
        try:
            record = read_json(saved)
            if isinstance(record, dict) and isinstance(record.get("history"), list):
                earlier = [h for h in record["history"] if isinstance(h, dict)]
        except CorruptFileError as exc:
            warnings.warn(f"{saved}: {exc}; starting a new parity history", stacklevel=3)
    return ParityCallback(
        out_dir, config.parity_freq, target, config.env_id, config.n_frames, clock,
        observer_kwargs=config.observer_kwargs, history=earlier,
        feedforward=config.feedforward,
    )  # fmt: skip


def _check_run_folder(out: Path, config: TrainConfig, resume: bool) -> bool:
    """Whether ``out`` holds this run already (``resume``); refuse anything else."""
    cfg_path = out / "config.json"
    if not cfg_path.exists():
        return False
    saved = read_json(cfg_path)
    if not resume:
        raise ValueError(
            f"{out} already holds a run (config.json); resume it (--resume on the "
            "command line, resume=True in Python) or choose a new folder"
        )
    if not isinstance(saved, dict) or saved.get("fingerprint") != config.fingerprint():
        got = saved.get("config") if isinstance(saved, dict) else saved
        raise ValueError(
            f"cannot resume {out}: its configuration differs from the "
            f"requested one ({got} vs {config.as_dict()})"
        )
    return True


def _saved_budget(out: Path) -> int | None:
    """``n_timesteps`` of the run in ``out`` (its ``config.json``), or ``None`` where there
    is no readable one (then :func:`_check_run_folder` decides)."""
    try:
        saved = read_json(out / "config.json")
    except (OSError, CorruptFileError):
        return None
    config = saved.get("config") if isinstance(saved, dict) else None
    n = config.get("n_timesteps") if isinstance(config, dict) else None
    return n if isinstance(n, int) and not isinstance(n, bool) and n > 0 else None


def _read_history(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    history = read_json(path)
    if not isinstance(history, list) or not all(
        isinstance(h, dict) and isinstance(h.get("aggregate"), dict) for h in history
    ):
        warnings.warn(f"{path} is not a list of evaluations; starting a new history", stacklevel=3)
        return []
    return history


def train(
    algo: str,
    env_id: str,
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
    stop_at_parity: bool = True,
    verbose: int = 0,
) -> TrainResult:
    """Train ``algo`` on the policy env ``env_id`` and save the final agent.

    Parameters
    ----------
    algo : str
        ``"ppo"``, ``"sac"``, ``"td3"`` or ``"a2c"``.
    env_id : str
        A registered policy env id (:data:`agents.envs.POLICY_ENVS`, e.g.
        ``"RotorFrictionObservedIntegral-v0"``) or its alias.
    out_dir : path
        Run folder (see the module docstring).
    seed : int
        Seed of the model, the envs and all RNGs.
    n_timesteps : int, optional
        Total environment steps (default: the hyperparameter file's ``n_timesteps``; with
        ``resume``, the run's own budget from its ``config.json``).
    overrides : mapping, optional
        Hyperparameters replacing the file's (mappings are merged one level deep).
    hyperparams_path : path, optional
        Another hyperparameter YAML file.
    resume : bool
        Continue from the last usable checkpoint in ``out_dir`` (the config must match).
    progress_bar : bool
        SB3's tqdm/rich progress bar.
    tensorboard : bool
        Write TensorBoard logs to ``out_dir/tb``.
    evaluate_during_training : bool
        Run the harness on ``eval_suite`` every ``eval_freq`` steps.
    stop_at_parity : bool
        Stop at the first quick evaluation (every ``parity_freq`` steps, on
        ``parity_suite``) at parity with the LQI (:mod:`agents.parity`); the final agent
        is then that model, and ``parity.json`` records the step and the wall time to
        parity. Needs ``parity_suite`` in the configuration (``None`` disables it).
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
        If checkpoints exist but none can be resumed from.
    agents.locks.FolderInUseError
        If another process writes into ``out_dir`` (each run folder has one writer).
    KeyboardInterrupt
        Re-raised after saving a checkpoint at the interruption.

    A call that fails before training starts removes the folder if it created it.
    """
    import torch

    torch.set_num_threads(1)
    # setup
    if resume and n_timesteps is None:
        n_timesteps = _saved_budget(Path(out_dir))  # a resumed run keeps its own budget
    config = make_config(
        algo,
        env_id,
        seed=seed,
        n_timesteps=n_timesteps,
        overrides=overrides,
        hyperparams_path=hyperparams_path,
    )
    if evaluate_during_training:
        load_suite(config.eval_suite)  # an unknown suite fails now, not at the first evaluation
    if stop_at_parity and config.parity_suite is not None:
        load_suite(config.parity_suite)
    out = Path(out_dir)
    with folder_lock(out) as lock:  # one writer per run folder (FolderInUseError)
        try:
            checkpointer = Checkpointer(out, config.algo in _OFF_POLICY)
            resuming = _check_run_folder(out, config, resume)
            # env creation
            vec_env = make_training_env(config)
            for folder in (out, checkpointer.dir, out / "evals", out / "best", out / "final"):
                remove_stale_temporaries(folder)  # left by a kill during a write
            # model
            tb = str(out / "tb") if tensorboard else None
            model, ckpt = setup_model(
                config, vec_env, checkpointer, resume=resuming, tensorboard_log=tb,
                verbose=verbose,
            )  # fmt: skip
            atomic_write_json(
                out / "config.json",
                {"config": config.as_dict(), "fingerprint": config.fingerprint()},
            )
        except BaseException:
            if lock.created:  # nothing of a run is in it yet: leave no empty folder behind
                shutil.rmtree(out, ignore_errors=True)
            raise
        return _learn(
            config, out, model, vec_env, checkpointer, ckpt,
            progress_bar=progress_bar, evaluate_during_training=evaluate_during_training,
            stop_at_parity=stop_at_parity,
        )  # fmt: skip


def _learn(
    config: TrainConfig,
    out: Path,
    model: Any,
    vec_env: Any,
    checkpointer: Checkpointer,
    ckpt: Checkpoint | None,
    *,
    progress_bar: bool,
    evaluate_during_training: bool,
    stop_at_parity: bool = True,
) -> TrainResult:
    """The callbacks and ``model.learn`` of :func:`train`, then the final agent."""
    from stable_baselines3.common.callbacks import CallbackList

    from agents.callbacks import RunClock

    # callbacks
    history = _read_history(out / "evals" / "history.json")
    clock = RunClock(ckpt.elapsed if ckpt is not None else 0.0)
    callbacks = make_callbacks(
        config,
        out,
        checkpointer,
        clock,
        history,
        evaluate_during_training=evaluate_during_training,
    )
    parity = make_parity_callback(config, out, clock) if stop_at_parity else None
    if parity is not None:
        callbacks.append(parity)
    # learning
    remaining = config.n_timesteps - int(model.num_timesteps)
    try:
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=CallbackList(callbacks),
                progress_bar=progress_bar,
                tb_log_name=config.algo.upper(),
                reset_num_timesteps=ckpt is None,
            )
    except KeyboardInterrupt:
        checkpointer.save(model, clock.elapsed())
        raise
    wall = clock.elapsed()
    checkpointer.save(model, wall)
    meta = _meta(config, int(model.num_timesteps), wall)
    record = parity.record() if parity is not None else None
    if record is not None:
        meta["parity"] = {**record["target"], "reached": record["reached"]}
    agent = Agent(
        model, config.env_id, config.n_frames, meta, config.feedforward,
        estimator_kwargs(config.observer_kwargs),
    )  # fmt: skip
    final = agent.save(out / "final")
    vec_env.close()
    resumed_from = ckpt.step if ckpt is not None else None
    return TrainResult(out, final, int(model.num_timesteps), wall, resumed_from, history, record)


def _meta(config: TrainConfig, steps: int, wall: float) -> dict[str, Any]:
    import stable_baselines3 as sb3
    import torch

    return {
        "algo": config.algo,
        "env_id": config.env_id,
        "n_frames": config.n_frames,
        "feedforward": config.feedforward,
        "seed": config.seed,
        "num_timesteps": steps,
        "train_wall_time_s": wall,
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "sb3_version": sb3.__version__,
        "config": config.as_dict(),
    }
