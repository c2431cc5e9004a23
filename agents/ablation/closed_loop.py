"""Closed-loop adapter: the LQI baseline fed by a cell's estimator, through the harness.

:class:`EstimatorFeedback` wraps the estimator and the measurement model of a condition
into a harness :class:`~agents.policies.Controller`, so that the closed loop of a cell is
one :func:`agents.evaluation.run_scenario` per seed with the harness's stick-slip metrics.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from agents.ablation.grid import effective_seeds
from agents.ablation.measurement import MeasurementChannel, noise_streams
from agents.ablation.metrics import CLOSED_LOOP_METRICS, aggregate, estimation_metrics
from agents.policies import ScenarioContext
from agents.scenarios import Scenario
from observers.rotor.estimator import Estimator
from rotor_gym import DEFAULT_PARAMS

__all__ = ["EstimatorFeedback", "run_closed_loop"]


class EstimatorFeedback:
    """A harness :class:`~agents.policies.Controller`: an estimator feeding a controller.

    At each step the raw env observation (the encoder triple, or the true state for the
    oracle) goes through a :class:`~agents.ablation.measurement.MeasurementChannel` into
    the estimator, whose ``x_hat`` the inner controller (e.g.
    :class:`agents.baselines.LQIController` on the nominal model) turns into the action.
    The applied voltage is fed back to the estimator at the next step. The estimates are
    recorded in :attr:`estimates`.

    Parameters
    ----------
    estimator : Estimator
        The state estimator.
    controller : Controller
        Consumer of ``x_hat`` (``reset(context)``, ``__call__(x_hat) -> action``).
    x0_hat : array_like, shape (3,)
        Initial estimate.
    encoder_noise_std : float
        Noise std per encoder angle [rad] (see :class:`MeasurementChannel`).
    delay : int
        Measurement delay [samples].
    seed : int
        Seed of the noise stream.
    """

    def __init__(
        self,
        estimator: Estimator,
        controller: Any,
        x0_hat: ArrayLike,
        *,
        encoder_noise_std: float = 0.0,
        delay: int = 0,
        seed: int = 0,
    ) -> None:
        self.estimator = estimator
        self.controller = controller
        self.x0_hat = np.asarray(x0_hat, dtype=np.float64).reshape(1, 3)
        self.encoder_noise_std = float(encoder_noise_std)
        self.delay = int(delay)
        self.seed = int(seed)
        self.observation = "state" if estimator.measurement == "state" else "y"
        self.estimates: list[NDArray[np.float64]] = []
        self._u = 0.0
        self._u_max = DEFAULT_PARAMS.u_max
        self._chan: MeasurementChannel | None = None

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """Extra env arguments it needs (the encoder observation)."""
        return {} if self.observation == "state" else {"observe_encoders": True}

    def reset(self, context: ScenarioContext) -> None:
        """Reset the controller and the measurement stream; the estimator starts at the
        first observation."""
        self.controller.reset(context)
        self._u_max = context.params.u_max
        self._chan = MeasurementChannel(
            self.estimator.measurement,
            self.encoder_noise_std,
            self.delay,
            noise_streams([self.seed], 1),
        )
        self.estimates = []

    def __call__(self, obs: NDArray[np.float64]) -> NDArray[np.float32]:
        """Estimate from the observation, then act on the estimate."""
        if self._chan is None:
            raise ValueError("EstimatorFeedback.reset(context) must be called first")
        o = np.asarray(obs, dtype=np.float64).reshape(1, -1)
        enc = o if o.shape[1] == 3 and self.observation == "y" else np.zeros((1, 3))
        state = o if self.observation == "state" else np.zeros((1, 3))
        if not self.estimates:
            x = self.estimator.reset(self.x0_hat, self._chan.reset(enc, state))
        else:
            u = np.array([[self._u]])
            x = self.estimator.update(u, self._chan(enc, state))
        x = np.asarray(x, dtype=np.float64).reshape(3)
        self.estimates.append(x)
        a = np.asarray(self.controller(x), dtype=np.float32).reshape(1)
        v = float(a[0])
        self._u = self._u_max * (1.0 if v > 1.0 else (-1.0 if v < -1.0 else v))
        return a


def run_closed_loop(spec: Mapping[str, Any], est: Estimator) -> dict[str, Any]:
    """Closed-loop part of a cell record: ``{"seeds", "aggregate"}``.

    Per seed, the LQI baseline on the nominal model, fed by ``est``, runs one scenario
    of the harness: its metrics plus the estimation metrics along the run.
    """
    from agents.baselines import LQIController
    from agents.evaluation import run_scenario

    run, cond, cl = spec["run"], spec["condition"], spec["run"]["closed_loop"]
    per_seed = []
    for s in effective_seeds(spec, "closed"):
        fb = EstimatorFeedback(
            est,
            LQIController(),
            cond["x0_hat"],
            encoder_noise_std=cond["encoder_noise_std"],
            delay=cond["delay"],
            seed=s,
        )
        sc = Scenario(
            name=f"{spec['observer']['name']}-s{s}",
            omega_ref=cl["omega_ref"],
            dt=run["dt"],
            horizon=run["horizon"],
            t_transient=run["t_transient"],
            seed=s,
            x0=None if cl["x0"] is None else tuple(cl["x0"]),
            x0_hat=tuple(cond["x0_hat"]),
            noise_std=0.0,  # the env's noise on y: off, the channel adds encoder noise
            quantization=cond["quantization"],
            plant_scale=dict(cond["plant_scale"]),
            settle_tol=cl["settle_tol"],
        )
        res = run_scenario(
            fb,
            sc,
            observation=fb.observation,
            nominal_params=DEFAULT_PARAMS,
            env_kwargs=fb.env_kwargs,
            record=True,
        )
        tr = res.trajectory
        if tr is None:  # pragma: no cover - record=True
            raise RuntimeError("run_scenario returned no trajectory")
        n = len(fb.estimates)
        m_est = estimation_metrics(
            tr.t[:n], tr.x[:n], np.stack(fb.estimates), run["t_transient"], run["tolerance"]
        )
        m = {k: float(res.metrics[k]) for k in CLOSED_LOOP_METRICS if k != "settled"}
        m["settled"] = 1.0 if res.settled else 0.0
        per_seed.append({"seed": s, **m_est, **m})
    return {"seeds": per_seed, "aggregate": aggregate(per_seed)}
