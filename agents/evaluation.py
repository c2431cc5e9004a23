"""Evaluation harness: run any policy on a fixed, versioned scenario suite.

>>> from agents import evaluate, LQIController
>>> result = evaluate(LQIController(), "default-v1")      # doctest: +SKIP
>>> print(result.table())                                  # doctest: +SKIP
>>> result.save("runs/eval/lqi")                           # JSON + plots, atomically

A policy is a callable ``obs -> action``, a Stable-Baselines3 model (queried with
``predict(obs, deterministic=True)``) or a :class:`agents.policies.Controller`. What it
observes is either

* a *base* observation (``observation=``): ``"x_hat"`` (SPR observer estimate, 3),
  ``"y"`` (raw measurement, 1) or ``"state"`` (true state, 3); used by the model-based
  controllers, which also get the scenario context (set-point, nominal model) at reset;
* a *policy env* (``env_id=``): a registered id of :data:`agents.envs.POLICY_ENVS`
  (``"RotorFrictionObservedIntegral-v0"``, ..., or its alias, e.g. ``"observer"``):
  scaled, with the set-point features; used by RL agents.

If neither is given, the policy's own ``env_id`` or ``observation`` attribute is used.

Metrics per scenario (:mod:`agents.metrics`, window ``t >= t_transient``): fraction of
time stuck, RMS of ``x3 - omega_ref``, peak-to-peak ``x3``, RMS voltage over the whole
episode, max ``|u|`` and the episode return; plus ``stick_slip_free`` (no stuck sample
after the transient) and ``settled`` (stick-slip free and RMS <= the scenario's
``settle_tol``).
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents import metrics
from agents.envs import (
    POLICY_ENVS,
    base_observation,
    make_base_env,
    make_policy_env,
    policy_env_id,
)
from agents.envs.factory import ESTIMATOR_KEYS
from agents.io import atomic_write_json, atomic_write_text
from agents.policies import OBSERVATIONS, ScenarioContext, as_policy
from agents.progress import progress as progress_bar
from agents.scenarios import Scenario, Suite, load_suite, selection_label
from rotor_gym import DEFAULT_PARAMS, RotorParams
from rotor_gym.extras import requires_extra
from rotor_gym.validation import real_array

__all__ = [
    "METRIC_COLUMNS",
    "EvaluationResult",
    "ScenarioResult",
    "Trajectory",
    "compare_table",
    "evaluate",
    "run_scenario",
]

#: (key, header, format) of the metric table columns.
METRIC_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("stuck_fraction", "stuck [%]", "{:.1f}"),
    ("tracking_rms", "RMS err [rad/s]", "{:.4f}"),
    ("peak_to_peak", "p2p x3 [rad/s]", "{:.4f}"),
    ("effort_rms", "RMS u [V]", "{:.3f}"),
    ("max_abs_u", "max|u| [V]", "{:.2f}"),
    ("episode_return", "return", "{:.1f}"),
)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Sampled episode: ``t[k] = k dt`` (``N+1`` samples), ``x``/``x_hat`` at ``t[k]``,
    ``u[k]``/``rewards[k]`` for the step ``[t[k], t[k+1])`` (``N`` samples)."""

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    x_hat: NDArray[np.float64] | None
    u: NDArray[np.float64]
    rewards: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ScenarioResult:
    """Metrics (and optionally the trajectory) of one scenario."""

    scenario: Scenario
    metrics: dict[str, float]
    stick_slip_free: bool
    settled: bool
    wall_time: float
    trajectory: Trajectory | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly record (no trajectory)."""
        return {
            "scenario": self.scenario.as_dict(),
            "metrics": dict(self.metrics),
            "stick_slip_free": self.stick_slip_free,
            "settled": self.settled,
            "wall_time": self.wall_time,
        }


@dataclass(frozen=True, eq=False)
class EvaluationResult:
    """Results of :func:`evaluate` over a suite."""

    policy: str
    suite: str
    suite_version: int
    observation: str
    results: tuple[ScenarioResult, ...]
    wall_time: float
    meta: dict[str, Any] = field(default_factory=dict)
    #: What the policy itself uses (reports' "observes" column): the policy's
    #: ``observes`` attribute (e.g. ``"nothing"`` for an open loop, which runs on an
    #: env that computes ``x_hat`` but ignores it); default: ``observation``.
    observes: str = ""

    def __post_init__(self) -> None:
        if not self.observes:
            object.__setattr__(self, "observes", self.observation)

    def __getitem__(self, name: str) -> ScenarioResult:
        for r in self.results:
            if r.scenario.name == name:
                return r
        raise ValueError(
            f"no scenario {name!r} in this result; have {[r.scenario.name for r in self.results]}"
        )

    @property
    def aggregate(self) -> dict[str, float]:
        """Means (and worst cases) over the scenarios."""
        agg: dict[str, float] = {}
        for key, _, _ in METRIC_COLUMNS:
            vals = np.array([r.metrics[key] for r in self.results])
            agg[key] = float(np.mean(vals))
        agg["max_stuck_fraction"] = max(r.metrics["stuck_fraction"] for r in self.results)
        agg["max_tracking_rms"] = max(r.metrics["tracking_rms"] for r in self.results)
        agg["n_scenarios"] = float(len(self.results))
        agg["n_stick_slip_free"] = float(sum(r.stick_slip_free for r in self.results))
        agg["n_settled"] = float(sum(r.settled for r in self.results))
        return agg

    @property
    def scores(self) -> dict[str, Any]:
        """The headline figures of :attr:`aggregate`, as reports and the leaderboard give
        them: scenario counts (ints), mean and worst stuck fraction and RMS tracking error,
        mean return."""
        a = self.aggregate
        return {
            "n_scenarios": int(a["n_scenarios"]),
            "n_stick_slip_free": int(a["n_stick_slip_free"]),
            "stuck_fraction": a["stuck_fraction"],
            "max_stuck_fraction": a["max_stuck_fraction"],
            "tracking_rms": a["tracking_rms"],
            "max_tracking_rms": a["max_tracking_rms"],
            "episode_return": a["episode_return"],
        }

    @property
    def ran(self) -> str:
        """What ran: the suite and its scenarios (:func:`agents.scenarios.selection_label`)."""
        return selection_label(self.suite, [r.scenario.name for r in self.results])

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly record of everything but the trajectories."""
        return {
            "policy": self.policy,
            "suite": self.suite,
            "suite_version": self.suite_version,
            "observation": self.observation,
            "observes": self.observes,
            "wall_time": self.wall_time,
            "aggregate": self.aggregate,
            "scenarios": [r.as_dict() for r in self.results],
            "meta": self.meta,
        }

    def rows(self) -> list[list[str]]:
        """Table rows (header first, aggregate last) as strings."""
        head = ["scenario", *(h for _, h, _ in METRIC_COLUMNS), "settled"]
        out = [head]
        for r in self.results:
            cells = [r.scenario.name]
            for key, _, fmt in METRIC_COLUMNS:
                v = r.metrics[key] * (100.0 if key == "stuck_fraction" else 1.0)
                cells.append(fmt.format(v))
            cells.append("yes" if r.settled else "no")
            out.append(cells)
        agg = self.aggregate
        cells = ["**mean**"]
        for key, _, fmt in METRIC_COLUMNS:
            v = agg[key] * (100.0 if key == "stuck_fraction" else 1.0)
            cells.append(fmt.format(v))
        cells.append(f"{int(agg['n_settled'])}/{int(agg['n_scenarios'])}")
        out.append(cells)
        return out

    def table(self) -> str:
        """Markdown table of the per-scenario metrics and their means."""
        rows = self.rows()
        lines = ["| " + " | ".join(rows[0]) + " |", "|" + "|".join("---" for _ in rows[0]) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in rows[1:]]
        return "\n".join(lines)

    def rich_table(self) -> Any:
        """The same table as a :class:`rich.table.Table` (for consoles)."""
        with requires_extra("EvaluationResult.rich_table"):
            from rich.table import Table

        rows = self.rows()
        tab = Table(title=f"{self.policy} on {self.ran} (observes {self.observes})")
        for i, h in enumerate(rows[0]):
            tab.add_column(h, justify="left" if i == 0 else "right")
        for r in rows[1:]:
            tab.add_row(*r)
        return tab

    def save(self, out_dir: str | Path, *, plots: bool = True) -> Path:
        """Write ``results.json``, ``results.md`` and (if recorded) per-scenario plots
        ``<scenario>.png`` and ``overview.png`` to ``out_dir``, all atomically.
        Returns the JSON path."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        path = atomic_write_json(out / "results.json", self.to_dict())
        atomic_write_text(out / "results.md", self.table() + "\n")
        if plots and any(r.trajectory is not None for r in self.results):
            from agents.plotting import plot_overview, plot_scenario, save_figure

            for r in self.results:
                if r.trajectory is not None:
                    save_figure(plot_scenario(r, self.policy), out / f"{r.scenario.name}.png")
            save_figure(plot_overview(self), out / "overview.png")
        return path


def _finite_action(raw: Any, where: str) -> NDArray[np.float32]:
    try:
        arr = real_array("action", raw, finite=False)
    except ValueError as exc:
        raise ValueError(
            f"{where}: policy returned a non-numeric action {raw!r} ({exc})"
        ) from None
    if arr.shape not in ((1,), ()):
        raise ValueError(
            f"{where}: policy returned an action of shape {arr.shape}; "
            "expected (1,) (the normalised voltage)"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: policy returned a non-finite action {arr.tolist()!r}")
    return arr.reshape(1).astype(np.float32)


def _resolve_observation(
    policy: Any, env_id: str | None, observation: str | None
) -> tuple[str, str]:
    """``("policy_env"|"base", name)`` of what the policy observes."""
    if env_id is not None and observation is not None:
        raise ValueError("give either env_id= (RL features) or observation= (base), not both")
    if env_id is None and observation is None:
        env_id = getattr(policy, "env_id", None)
        observation = getattr(policy, "observation", None) if env_id is None else None
    if env_id is not None:
        return "policy_env", policy_env_id(env_id)
    if observation is not None:
        if observation not in OBSERVATIONS:
            raise ValueError(
                f"unknown observation {observation!r}; choose one of "
                f"{OBSERVATIONS} (or env_id= one of {list(POLICY_ENVS)})"
            )
        return "base", observation
    raise ValueError(
        "cannot tell what the policy observes: pass env_id= (one of "
        f"{list(POLICY_ENVS)}) or observation= (one of {OBSERVATIONS})"
    )


def run_scenario(
    policy: Any,
    scenario: Scenario,
    *,
    env_id: str | None = None,
    observation: str | None = None,
    nominal_params: RotorParams = DEFAULT_PARAMS,
    env_kwargs: dict[str, Any] | None = None,
    observer_kwargs: dict[str, Any] | None = None,
    n_frames: int = 8,
    feedforward: bool = False,
    record: bool = True,
) -> ScenarioResult:
    """Run one episode of ``scenario`` and compute its metrics (see :func:`evaluate`)."""
    adapter = as_policy(policy)
    kind, what = _resolve_observation(policy, env_id, observation)
    kwargs = {**scenario.env_kwargs(nominal_params), **dict(env_kwargs or {})}
    okw = dict(observer_kwargs or {})
    if scenario.x0_hat is not None:
        okw.setdefault("x0_hat", scenario.x0_hat)
    start = time.perf_counter()
    if kind == "policy_env":
        env = make_policy_env(
            what,
            env_kwargs=kwargs,
            nominal_params=nominal_params,
            observer_kwargs=okw,
            n_frames=n_frames,
            feedforward=feedforward,
        )
        has_observer = base_observation(what) == "x_hat"
    else:
        env = make_base_env(
            what, env_kwargs=kwargs, nominal_params=nominal_params, observer_kwargs=okw
        )
        has_observer = what == "x_hat"
    try:
        obs, info = env.reset(seed=scenario.seed, options=scenario.reset_options())
        base: Any = env.unwrapped
        adapter.reset(ScenarioContext(scenario.name, scenario.omega_ref, base.dt, nominal_params))
        n = base.max_steps
        t = np.arange(n + 1) * base.dt
        x = np.empty((n + 1, 3))
        xh = np.empty((n + 1, 3)) if has_observer else None
        u = np.empty(n)
        rew = np.empty(n)
        x[0] = info["state"]
        if xh is not None:
            xh[0] = info["x_hat"]
        k = 0
        truncated = terminated = False
        while not (truncated or terminated):
            if k >= n:
                raise RuntimeError(
                    f"scenario {scenario.name!r}: env did not truncate after {n} steps"
                )
            a = _finite_action(adapter.act(obs), f"scenario {scenario.name!r}, step {k}")
            obs, r, terminated, truncated, info = env.step(a)
            x[k + 1] = info["state"]
            if xh is not None:
                xh[k + 1] = info["x_hat"]
            u[k] = info["u"]
            rew[k] = float(r)
            k += 1
        if k < n:  # pragma: no cover - the env has no termination
            t, x, u, rew = t[: k + 1], x[: k + 1], u[:k], rew[:k]
            xh = None if xh is None else xh[: k + 1]
        u_max = base.params.u_max
    finally:
        env.close()
    tt = scenario.t_transient
    x3 = x[:, 2]
    m = {
        "stuck_fraction": metrics.stuck_fraction(t, x3, tt),
        "tracking_rms": metrics.tracking_rms(t, x3, scenario.omega_ref, tt),
        "peak_to_peak": metrics.peak_to_peak(t, x3, tt),
        "effort_rms": metrics.effort_rms(u),
        "max_abs_u": float(np.max(np.abs(u))),
        "episode_return": metrics.episode_return(rew),
    }
    if xh is not None:
        err = np.linalg.norm(x - xh, axis=1)
        m["final_estimation_error"] = float(err[-1])
    free = m["stuck_fraction"] == 0.0
    settled = free and m["tracking_rms"] <= scenario.settle_tol and m["max_abs_u"] <= u_max
    traj = Trajectory(t, x, xh, u, rew) if record else None
    return ScenarioResult(scenario, m, free, bool(settled), time.perf_counter() - start, traj)


# ------------------------------------------------------------------ parallel execution
_WORKER: dict[str, Any] = {}


def _init_worker(policy: Any, options: dict[str, Any]) -> None:
    # one torch thread per worker, if the policy uses torch (imported by the parent then);
    # a worker never imports it for a controller that does not (seconds per worker)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
    _WORKER["policy"] = policy
    _WORKER["options"] = options


def _run_in_worker(scenario: Scenario) -> ScenarioResult:
    return run_scenario(_WORKER["policy"], scenario, **_WORKER["options"])


#: The ``observer_kwargs`` entries that choose the estimator (recorded in the result's
#: meta): an estimator's, or the SPR wrapper's ``measurement``.
_LOOP_KEYS = (*ESTIMATOR_KEYS, "measurement")


def _observer_kwargs(policy: Any, given: dict[str, Any] | None) -> dict[str, Any] | None:
    """The policy's own ``observer_kwargs`` (its estimator) with ``given`` on top; a
    ``given`` that names an estimator (or the SPR wrapper's ``measurement``) replaces the
    policy's estimator entries."""
    own = getattr(policy, "observer_kwargs", None)
    if own is not None and not isinstance(own, dict):
        raise TypeError(f"the policy's observer_kwargs must be a dict, got {own!r}")
    if not own:
        return given
    base = dict(own)
    if given and ("estimator" in given or "measurement" in given):
        base = {k: v for k, v in base.items() if k not in ESTIMATOR_KEYS}
    return {**base, **(given or {})}


def evaluate(
    policy: Any,
    suite: str | Path | Suite = "default-v1",
    *,
    scenarios: Sequence[str] | None = None,
    env_id: str | None = None,
    observation: str | None = None,
    nominal_params: RotorParams = DEFAULT_PARAMS,
    env_kwargs: dict[str, Any] | None = None,
    observer_kwargs: dict[str, Any] | None = None,
    n_frames: int | None = None,
    n_jobs: int = 1,
    record: bool = True,
    name: str | None = None,
    progress: bool | None = False,
) -> EvaluationResult:
    """Evaluate ``policy`` on every scenario of ``suite``.

    Parameters
    ----------
    policy : callable, SB3 model or Controller
        See :func:`agents.policies.as_policy`.
    suite : str, path or Suite
        A shipped suite name (``"default-v1"``, ``"smoke-v1"``), a JSON path or a
        :class:`~agents.scenarios.Suite`.
    scenarios : sequence of str, optional
        Only these scenarios (unknown names raise ``ValueError``).
    env_id, observation : str, optional
        What the policy observes (see the module docstring).
    nominal_params : RotorParams
        Model of the controller/observer; plants are derived from it per scenario.
    env_kwargs : dict, optional
        Extra ``gym.make`` arguments overriding the scenario's (e.g. reward shape).
    observer_kwargs : dict, optional
        Extra ``ObserverWrapper`` arguments (``x0_hat`` comes from the scenario), or the
        estimator in the loop (``{"estimator": "encoder"}``). They add to the policy's own
        ``observer_kwargs`` (a trained :class:`agents.Agent` has the estimator it was
        trained with); one that names an ``estimator`` or a ``measurement`` replaces the
        policy's.
    n_frames : int, optional
        History length of ``RotorFrictionFrameStack-v0`` (default: the policy's ``n_frames``
        attribute, else 8).
    n_jobs : int
        Worker processes (``fork``); 1 runs in-process.
    record : bool
        Keep the trajectories (needed for plots).
    name : str, optional
        Display name of the policy.
    progress : bool or None
        A bar over the scenarios on standard error (:func:`agents.progress.progress`):
        ``True`` always, ``None`` only on a terminal, ``False`` (default) never. With
        worker processes it counts the scenarios finished, in this process.

    Returns
    -------
    EvaluationResult
        ``observes`` is the policy's ``observes`` attribute where it has one (a
        controller that ignores its observation says so), else what it is given.

    Raises
    ------
    ValueError
        Unknown suite/scenario/policy env, or a policy action that is NaN/inf or of the wrong
        shape (the message names the scenario and step).
    TypeError
        ``progress`` neither a bool nor ``None``, or a policy's ``observes`` not a string.
    """
    s = load_suite(suite)
    if scenarios is not None:
        s = s.select(scenarios)
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs < 1:
        raise ValueError(f"n_jobs must be a positive integer, got {n_jobs!r}")
    if progress is not None and not isinstance(progress, bool):
        raise TypeError(f"progress must be True, False or None, got {progress!r}")
    kind, what = _resolve_observation(policy, env_id, observation)
    observes = getattr(policy, "observes", None)
    if observes is not None and not isinstance(observes, str):
        raise TypeError(f"the policy's observes must be a string, got {observes!r}")
    adapter = as_policy(policy, name)
    frames = n_frames if n_frames is not None else int(getattr(policy, "n_frames", 8))
    # a policy acts around the feed-forward only if it says so (agents.Agent.feedforward)
    feedforward = bool(getattr(policy, "feedforward", False))
    observer_kwargs = _observer_kwargs(policy, observer_kwargs)
    options: dict[str, Any] = {
        "env_id" if kind == "policy_env" else "observation": what,
        "nominal_params": nominal_params,
        "env_kwargs": env_kwargs,
        "observer_kwargs": observer_kwargs,
        "n_frames": frames,
        "feedforward": feedforward,
        "record": record,
    }
    start = time.perf_counter()
    desc = f"{adapter.name} on {selection_label(s.name, s.names)}"
    total = len(s.scenarios)
    if n_jobs == 1 or total == 1 or "fork" not in mp.get_all_start_methods():
        results: list[ScenarioResult] = []
        with progress_bar(total, desc, unit="scenario", enabled=progress) as bar:
            for sc in s.scenarios:
                results.append(run_scenario(adapter, sc, **options))
                bar.update()
    else:
        ctx = mp.get_context("fork")
        workers = min(int(n_jobs), total)
        with ProcessPoolExecutor(
            workers, mp_context=ctx, initializer=_init_worker, initargs=(adapter, options)
        ) as pool:
            futures: dict[Future[ScenarioResult], int] = {
                pool.submit(_run_in_worker, sc): i for i, sc in enumerate(s.scenarios)
            }
            slots: list[ScenarioResult | None] = [None] * total
            # the bar after the workers are forked; it counts results as they come back
            with progress_bar(total, desc, unit="scenario", enabled=progress) as bar:
                try:
                    for fut in as_completed(futures):
                        slots[futures[fut]] = fut.result()
                        bar.update()
                except BaseException:
                    for fut in futures:  # a failed scenario: do not start the rest
                        fut.cancel()
                    raise
        results = [r for r in slots if r is not None]
    # the estimator in the loop, where it is not the SPR observer (JSON: names only)
    loop = {k: v for k, v in (observer_kwargs or {}).items() if k in _LOOP_KEYS}
    return EvaluationResult(
        adapter.name, s.name, s.version, what, tuple(results), time.perf_counter() - start,
        meta={"estimator": loop} if loop else {}, observes=observes or "",
    )  # fmt: skip


def compare_table(results: Iterable[EvaluationResult], extra: dict[str, str] | None = None) -> str:
    """Markdown table with one row per policy: the aggregate metrics over the suite."""
    head = [
        "policy",
        "observes",
        "stuck [%] mean/max",
        "RMS err mean/max [rad/s]",
        "p2p x3 [rad/s]",
        "RMS u [V]",
        "return",
        "settled",
    ]
    extra = dict(extra or {})
    if extra:
        head.append("training")
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r in results:
        a = r.aggregate
        cells = [
            r.policy,
            r.observes,
            f"{100 * a['stuck_fraction']:.1f} / {100 * a['max_stuck_fraction']:.1f}",
            f"{a['tracking_rms']:.4f} / {a['max_tracking_rms']:.4f}",
            f"{a['peak_to_peak']:.4f}",
            f"{a['effort_rms']:.3f}",
            f"{a['episode_return']:.1f}",
            f"{int(a['n_settled'])}/{int(a['n_scenarios'])}",
        ]
        if extra:
            cells.append(extra.get(r.policy, ""))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
