"""RL observer ablation: the same PPO config trained on each estimator, evaluated on
``default-v1``. How much does the observer matter to a learning controller?

Each *run* is one estimator (:data:`RL_ESTIMATORS`: the SPR observer, the observer
ablation's Luenberger, encoder differentiation, EKF and encoder observer with the options
of its default grid, the true state, and raw ``y`` as a frame stack) and one seed. A run
trains PPO with the ``RotorFrictionObservedTracking-v0`` entry of
``agents/hyperparams/ppo.yml`` (``RotorFrictionState-v0`` / ``RotorFrictionFrameStack-v0``
for the last two; the same PPO arguments) through :func:`agents.train`, so on the batched
env, and evaluates the final agent on the suite with the run's estimator in the loop
(:func:`agents.evaluate`, ``observer_kwargs={"estimator": ...}``).

Layout of ``out_dir``::

    runs/<estimator>/seed<k>/train/     the agents.train run folder (resumable)
    runs/<estimator>/seed<k>/result.json   evaluation + wall time (written last)
    results.json, results.md            every run and the table per estimator

A run whose ``result.json`` matches its spec is skipped; a run interrupted while training
resumes from its last checkpoint (:func:`agents.train` with ``resume=True``). Runs go one
after the other locally (``jobs`` processes at once) or as Ray tasks
(``backend="ray"``, :class:`agents.ablation.backends.RayOptions`).

Command line: ``scripts/rl_ablation.py``.
"""

from __future__ import annotations

import hashlib
import json
import statistics
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.io import atomic_write_json, read_json
from agents.locks import folder_lock

__all__ = ["RL_ESTIMATORS", "RLAblationResult", "rl_estimator_spec", "run_one", "run_rl_ablation"]

_OBSERVED = "RotorFrictionObservedTracking-v0"

#: Estimator label -> (policy env id, estimator type of observers.rotor.factory.ESTIMATORS,
#: or None for the policy env's own).
RL_ESTIMATORS: dict[str, tuple[str, str | None]] = {
    "spr": (_OBSERVED, None),  # the SPR observer of the policy env (ObserverWrapper)
    "luenberger": (_OBSERVED, "luenberger"),
    "numdiff": (_OBSERVED, "numdiff"),
    "ekf": (_OBSERVED, "ekf"),
    "encoder": (_OBSERVED, "encoder"),
    "state": ("RotorFrictionState-v0", None),  # true state: the upper bound
    "framestack": ("RotorFrictionFrameStack-v0", None),  # raw y, no estimator
}

_METRICS = ("stuck_fraction", "tracking_rms", "episode_return", "n_settled")


def _grid_options(name: str) -> dict[str, Any]:
    """The options the observer ablation's default grid gives estimator ``name``."""
    from importlib import resources

    grid = json.loads(
        (resources.files("agents") / "data" / "ablation" / "default-v1.json").read_text("utf-8")
    )
    return dict(grid["observers"].get(name) or {})


def rl_estimator_spec(
    estimator: str,
    seed: int,
    *,
    n_timesteps: int | None = None,
    suite: str = "default-v1",
    overrides: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The JSON spec of one run (what :func:`run_one` needs; its hash keys the result).

    Raises
    ------
    ValueError
        Unknown estimator, bad seed or budget.
    """
    if estimator not in RL_ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}; choose from {list(RL_ESTIMATORS)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if n_timesteps is not None and (
        isinstance(n_timesteps, bool) or not isinstance(n_timesteps, int) or n_timesteps < 1
    ):
        raise ValueError(f"n_timesteps must be a positive integer, got {n_timesteps!r}")
    env_id, name = RL_ESTIMATORS[estimator]
    okw: dict[str, Any] = {}
    if name is not None:
        okw = {"estimator": name}
        options = _grid_options(name)
        if options:
            okw["estimator_options"] = options
    ov = json.loads(json.dumps(dict(overrides or {})))  # JSON-friendly copy
    env_ov = dict(ov.pop("env_kwargs", None) or {})
    if okw:
        env_ov["observer_kwargs"] = okw
    if env_ov:
        ov["env_kwargs"] = env_ov
    return {
        "estimator": estimator,
        "env_id": env_id,
        "seed": seed,
        "n_timesteps": n_timesteps,
        "suite": suite,
        "overrides": ov,
        "observer_kwargs": okw,
    }


def _spec_key(spec: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]


def run_one(spec: Mapping[str, Any], run_dir: str | Path) -> dict[str, Any]:
    """Train (or resume) and evaluate one run; write and return its ``result.json``."""
    from agents.evaluation import evaluate
    from agents.training import load_agent, train

    folder = Path(run_dir)
    train_dir = folder / "train"
    res = train(
        "ppo",
        spec["env_id"],
        train_dir,
        seed=int(spec["seed"]),
        n_timesteps=spec["n_timesteps"],
        overrides=spec["overrides"],
        resume=(train_dir / "config.json").is_file(),
        tensorboard=False,
        # the run is judged once, at the end, with its own estimator (no periodic
        # evaluations: they would cost a tenth of the training time)
        evaluate_during_training=False,
    )
    agent = load_agent(train_dir)
    okw = dict(spec["observer_kwargs"])
    ev = evaluate(agent, spec["suite"], observer_kwargs=okw or None, record=False)
    result = {
        "key": _spec_key(spec),
        "spec": dict(spec),
        "num_timesteps": int(res.num_timesteps),
        "train_wall_s": float(res.wall_time),
        "aggregate": {k: float(ev.aggregate[k]) for k in _METRICS},
    }
    atomic_write_json(folder / "result.json", result)
    return result


def _run_entry(args: tuple[dict[str, Any], str]) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    return run_one(*args)


@dataclass(frozen=True)
class RLAblationResult:
    """Every run's result and the table per estimator."""

    runs: list[dict[str, Any]]
    out_dir: Path

    def table(self) -> list[dict[str, Any]]:
        """Per estimator: mean and spread (sample std; None for one seed) over seeds, and
        the median RMS (``rms_median``: the outcomes are often bimodal, a run learns to
        break away or it does not)."""
        rows = []
        for est in RL_ESTIMATORS:
            runs = [r for r in self.runs if r["spec"]["estimator"] == est]
            if not runs:
                continue
            row: dict[str, Any] = {"estimator": est, "seeds": len(runs)}
            values = {
                "stuck_pct": [100.0 * r["aggregate"]["stuck_fraction"] for r in runs],
                "rms": [r["aggregate"]["tracking_rms"] for r in runs],
                "return": [r["aggregate"]["episode_return"] for r in runs],
                "settled": [r["aggregate"]["n_settled"] for r in runs],
                "wall_s": [r["train_wall_s"] for r in runs],
                "steps": [float(r["num_timesteps"]) for r in runs],
            }
            for k, v in values.items():
                row[k] = statistics.fmean(v)
                row[k + "_std"] = statistics.stdev(v) if len(v) > 1 else None
            row["rms_median"] = statistics.median(values["rms"])
            rows.append(row)
        return rows

    def markdown(self) -> str:
        """The table as markdown (mean ± sample std over the seeds)."""

        def pm(row: Mapping[str, Any], k: str, fmt: str) -> str:
            s = row[k + "_std"]
            return f"{row[k]:{fmt}}" + ("" if s is None else f" ± {s:{fmt}}")

        lines = [
            "| estimator | seeds | steps | stuck % | RMS [rad/s] | median RMS | return "
            "| settled (of suite) | wall time [s] |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in self.table():
            lines.append(
                f"| {r['estimator']} | {r['seeds']} | {r['steps']:.0f} "
                f"| {pm(r, 'stuck_pct', '.1f')} | {pm(r, 'rms', '.4f')} | {r['rms_median']:.4f} "
                f"| {pm(r, 'return', '.1f')} | {pm(r, 'settled', '.1f')} "
                f"| {pm(r, 'wall_s', '.0f')} |"
            )
        return "\n".join(lines)


def run_rl_ablation(
    out_dir: str | Path,
    *,
    estimators: Iterable[str] | None = None,
    seeds: Sequence[int] = (0, 1, 2),
    n_timesteps: int | None = None,
    suite: str = "default-v1",
    overrides: Mapping[str, Any] | None = None,
    backend: str = "local",
    jobs: int = 1,
    ray_options: Any = None,
    progress: Any = None,
) -> RLAblationResult:
    """Run (or resume) the RL ablation and write ``results.json`` / ``results.md``.

    Parameters
    ----------
    out_dir : path
        Output folder (see the module docstring).
    estimators : iterable of str, optional
        Labels of :data:`RL_ESTIMATORS` (default: all).
    seeds : sequence of int
        Seeds per estimator.
    n_timesteps : int, optional
        Training budget per run (default: the hyperparameter file's).
    suite : str
        Evaluation suite.
    overrides : mapping, optional
        PPO/env overrides for every run (as :func:`agents.train`'s).
    backend : {"local", "ray"}
        Where the runs go.
    jobs : int
        Runs at once (local: processes; Ray: tasks in flight).
    ray_options : agents.ablation.backends.RayOptions, optional
        Ray address and per-task resources, retries, runtime_env.
    progress : callable, optional
        Called with each finished run's result.

    Raises
    ------
    ValueError
        Bad arguments (nothing run).
    agents.locks.FolderInUseError
        Another process writes into ``out_dir`` (nothing run). Each run's ``train``
        folder has its own lock (:func:`agents.train`).
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    labels = list(RL_ESTIMATORS) if estimators is None else list(estimators)
    seeds = list(seeds)
    if not labels or not seeds or len(set(seeds)) != len(seeds):
        raise ValueError("need at least one estimator and distinct seeds")
    specs = [
        rl_estimator_spec(e, s, n_timesteps=n_timesteps, suite=suite, overrides=overrides)
        for e in labels
        for s in seeds
    ]
    out = Path(out_dir)
    with folder_lock(out):  # one writer per output folder (FolderInUseError)
        return _run_locked(specs, out, backend, jobs, ray_options, progress)


def _run_locked(
    specs: list[dict[str, Any]],
    out: Path,
    backend: str,
    jobs: int,
    ray_options: Any,
    progress: Any,
) -> RLAblationResult:
    """The work of :func:`run_rl_ablation` (validated arguments, ``out`` locked)."""
    done: list[dict[str, Any]] = []
    todo: list[tuple[dict[str, Any], str]] = []
    for spec in specs:
        folder = out / "runs" / spec["estimator"] / f"seed{spec['seed']}"
        res_path = folder / "result.json"
        if res_path.is_file():
            old = read_json(res_path)
            if isinstance(old, dict) and old.get("key") == _spec_key(spec):
                done.append(old)
                continue
            raise ValueError(
                f"{res_path} holds another configuration's result; choose a new out_dir"
            )
        todo.append((spec, str(folder)))

    def sink(run: dict[str, Any]) -> None:
        result = run
        spec = result["spec"]
        path = out / "runs" / spec["estimator"] / f"seed{spec['seed']}" / "result.json"
        if not path.is_file():  # a Ray worker on another node wrote it there
            atomic_write_json(path, result)
        done.append(result)
        if progress is not None:
            progress(result)

    if backend == "ray":
        _execute_ray(todo, jobs, ray_options, sink)
    elif jobs == 1:
        for item in todo:
            sink(_run_entry(item))
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for result in pool.map(_run_entry, todo):
                sink(result)
    order = {(s["estimator"], s["seed"]): i for i, s in enumerate(specs)}
    done.sort(key=lambda r: order[(r["spec"]["estimator"], r["spec"]["seed"])])
    summary = RLAblationResult(done, out)
    atomic_write_json(out / "results.json", {"runs": done, "table": summary.table()})
    (out / "results.md").write_text(summary.markdown() + "\n", encoding="utf-8")
    return summary


def _execute_ray(
    todo: list[tuple[dict[str, Any], str]], jobs: int, options: Any, sink: Any
) -> None:
    """The runs as Ray tasks (``options``: RayOptions), at most ``jobs`` in flight."""
    from agents.ablation.backends import RayOptions, ray_module
    from agents.ablation.backends import _connect as connect

    opts = options if options is not None else RayOptions()
    ray = ray_module()
    started = False
    if not ray.is_initialized():
        if opts.address is None:
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
        else:
            connect(ray, opts)
        started = True
    try:
        remote = ray.remote(_run_entry).options(**opts.task_options())
        queue = list(todo)
        refs: list[Any] = []
        while queue or refs:
            while queue and len(refs) < jobs:
                refs.append(remote.remote(queue.pop(0)))
            ready, refs = ray.wait(refs, num_returns=1)
            for r in ready:
                sink(ray.get(r))
    finally:
        if started:
            ray.shutdown()
