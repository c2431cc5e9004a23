"""SB3 callbacks of :func:`agents.train`, in the style of SB3's ``CheckpointCallback`` and
``EvalCallback``, with what those lack: RNG state and kill-safe files in the checkpoints,
and the project's harness (:func:`agents.evaluate`) as the evaluation.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from agents.artifacts import Agent
from agents.checkpoints import Checkpointer
from agents.envs.factory import estimator_kwargs
from agents.io import atomic_write_json
from rotor_gym.extras import requires_extra

with requires_extra("agents.callbacks (training SB3 agents)"):
    from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["CheckpointCallback", "EvalCallback", "ParityCallback", "RunClock", "score"]

#: Aggregates of the periodic evaluation that go to TensorBoard as ``eval/<name>``.
_LOGGED = (
    "stuck_fraction", "tracking_rms", "peak_to_peak", "effort_rms", "episode_return", "n_settled",
)  # fmt: skip


class RunClock:
    """Training wall time, carried over a resume (``offset`` = time before it)."""

    def __init__(self, offset: float = 0.0) -> None:
        self.offset = float(offset)
        self._start = time.perf_counter()

    def elapsed(self) -> float:
        """Seconds of training so far, resumed parts included."""
        return self.offset + time.perf_counter() - self._start


def score(aggregate: Mapping[str, float]) -> tuple[float, float, float]:
    """Ranking of periodic evaluations: settled count, then low stuck time, then return."""
    return (aggregate["n_settled"], -aggregate["stuck_fraction"], aggregate["episode_return"])


class CheckpointCallback(BaseCallback):
    """Every ``save_freq`` env steps, write a checkpoint with :class:`Checkpointer`
    (model, replay buffer, RNG states; atomic, so a kill leaves the previous one).

    Parameters
    ----------
    checkpointer : Checkpointer
        Where and how to write.
    save_freq : int
        Interval in env steps (all envs together, like ``num_timesteps``).
    clock : RunClock
        Elapsed time recorded with each checkpoint.
    """

    def __init__(self, checkpointer: Checkpointer, save_freq: int, clock: RunClock) -> None:
        super().__init__(verbose=0)
        self.checkpointer = checkpointer
        self.save_freq = int(save_freq)
        self.clock = clock
        self.last = 0

    def _init_callback(self) -> None:
        self.last = int(self.model.num_timesteps)

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.save_freq:
            self.checkpointer.save(self.model, self.clock.elapsed())
            self.last = self.num_timesteps
        return True


class EvalCallback(BaseCallback):
    """Every ``eval_freq`` env steps, run the harness on ``suite`` and keep the best model.

    Writes ``<out>/evals/step_<n>.json`` and ``<out>/evals/history.json``, logs
    ``eval/*`` to TensorBoard, and saves the best model so far (by :func:`score`) to
    ``<out>/best`` as an agent folder.

    Parameters
    ----------
    out_dir : path
        The run folder.
    eval_freq : int
        Interval in env steps.
    suite : str
        Scenario suite of the evaluation.
    env_id, n_frames : str, int
        What the policy observes: the policy env id and the frame count (for
        :class:`Agent`).
    history : list of dict
        Earlier evaluations of the run (appended to; the best of them is the bar).
    meta : callable
        ``meta(steps, elapsed)`` -> the ``agent.json`` record of the best model.
    clock : RunClock
        Elapsed time recorded with each evaluation.
    agent_meta : mapping
        ``meta`` of the evaluated :class:`Agent` (algorithm and policy env id).
    observer_kwargs : mapping, optional
        The training env's ``observer_kwargs``: its ``estimator`` (and
        ``estimator_options``) is put in the loop of the evaluation too.
    """

    def __init__(
        self,
        out_dir: str | Path,
        eval_freq: int,
        suite: str,
        env_id: str,
        n_frames: int,
        history: list[dict[str, Any]],
        meta: Callable[[int, float], dict[str, Any]],
        clock: RunClock,
        agent_meta: Mapping[str, Any],
        *,
        observer_kwargs: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(verbose=0)
        self.observer_kwargs = estimator_kwargs(observer_kwargs)
        self.out = Path(out_dir)
        self.eval_freq = int(eval_freq)
        self.suite = suite
        self.env_id = env_id
        self.n_frames = int(n_frames)
        self.history = history
        self.meta = meta
        self.clock = clock
        self.agent_meta = dict(agent_meta)
        self.best = max((score(h["aggregate"]) for h in history), default=None)
        self.last = 0

    def _init_callback(self) -> None:
        self.last = int(self.model.num_timesteps)

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.eval_freq:
            self.evaluate()
            self.last = self.num_timesteps
        return True

    def evaluate(self) -> None:
        """One evaluation of the current model (see the class docstring)."""
        from agents.evaluation import evaluate

        agent = Agent(
            self.model, self.env_id, self.n_frames, dict(self.agent_meta),
            bool(self.agent_meta.get("feedforward", False)), self.observer_kwargs,
        )  # fmt: skip
        res = evaluate(agent, self.suite, record=False)  # on the agent's own estimator
        agg = res.aggregate
        for k in _LOGGED:
            self.logger.record(f"eval/{k}", agg[k])
        n = int(self.num_timesteps)
        self.history.append({"step": n, "elapsed": self.clock.elapsed(), "aggregate": agg})
        atomic_write_json(self.out / "evals" / f"step_{n}.json", res.to_dict())
        atomic_write_json(self.out / "evals" / "history.json", self.history)
        if self.best is None or score(agg) > self.best:
            self.best = score(agg)
            agent.meta.update(self.meta(n, self.clock.elapsed()))
            agent.save(self.out / "best")


class ParityCallback(BaseCallback):
    """Stop training when the agent reaches parity with the LQI on a quick evaluation.

    SB3's ``StopTrainingOnRewardThreshold`` over the project's harness: every
    ``eval_freq`` env steps the current model is evaluated (deterministic, numpy actor)
    on the target's suite, the result appended to ``<out>/parity.json``, and training
    stops at the first evaluation that :meth:`agents.parity.ParityTarget.check` accepts.
    ``reached`` then holds the step and the training wall time to parity.

    Parameters
    ----------
    out_dir : path
        The run folder (``parity.json`` is written there, atomically).
    eval_freq : int
        Interval in env steps (all envs together).
    target : ParityTarget or callable
        The suite and the LQI's figure to reach, or a function giving it (called at the
        first evaluation, so a run shorter than ``eval_freq`` never evaluates the LQI).
    env_id, n_frames : str, int
        What the agent observes (the training config's).
    clock : RunClock
        Training wall time (resumed parts included).
    observer_kwargs : mapping, optional
        The training env's estimator (``estimator``/``estimator_options``), put in the
        loop of the evaluation too.
    history : list, optional
        Earlier evaluations of a resumed run.
    """

    def __init__(
        self,
        out_dir: str | Path,
        eval_freq: int,
        target: Any,
        env_id: str,
        n_frames: int,
        clock: RunClock,
        *,
        observer_kwargs: Mapping[str, Any] | None = None,
        history: list[dict[str, Any]] | None = None,
        feedforward: bool = False,
    ) -> None:
        super().__init__(verbose=0)
        self.feedforward = bool(feedforward)
        self.observer_kwargs = estimator_kwargs(observer_kwargs)
        self.out = Path(out_dir)
        self.eval_freq = int(eval_freq)
        self._target = target
        self.env_id = env_id
        self.n_frames = int(n_frames)
        self.clock = clock
        self.history: list[dict[str, Any]] = list(history or [])
        self.reached: dict[str, Any] | None = None
        self.last = 0

    @property
    def target(self) -> Any:
        """The :class:`~agents.parity.ParityTarget` (measured on first use)."""
        if callable(self._target):
            self._target = self._target()
        return self._target

    def _init_callback(self) -> None:
        self.last = int(self.model.num_timesteps)

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last < self.eval_freq:
            return True
        self.last = self.num_timesteps
        return not self.evaluate()

    def evaluate(self) -> bool:
        """One quick evaluation; ``True`` when it is at parity."""
        from agents.evaluation import evaluate

        agent = Agent(
            self.model, self.env_id, self.n_frames, {}, self.feedforward, self.observer_kwargs
        )
        res = evaluate(agent, self.target.suite, record=False)  # on the agent's own estimator
        agg = res.aggregate
        at = self.target.check(agg)
        n = int(self.num_timesteps)
        elapsed = self.clock.elapsed()
        self.logger.record("parity/tracking_rms_ratio", agg["tracking_rms"] / self.target.lqi_rms)
        self.logger.record("parity/n_stick_slip_free", agg["n_stick_slip_free"])
        self.history.append(
            {
                "step": n,
                "elapsed": elapsed,
                "tracking_rms": agg["tracking_rms"],
                "n_stick_slip_free": agg["n_stick_slip_free"],
                "n_scenarios": agg["n_scenarios"],
                "at_parity": at,
            }
        )
        if at:
            self.reached = {"step": n, "elapsed": elapsed}
        atomic_write_json(self.out / "parity.json", self.record())
        return at

    def record(self) -> dict[str, Any]:
        """What ``parity.json`` holds: the target, every evaluation, and ``reached``."""
        return {"target": self.target.as_dict(), "history": self.history, "reached": self.reached}
