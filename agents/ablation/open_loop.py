"""Open-loop runner: the paper's experiment (constant ``u``), all seeds of a cell at once.

The seeds run side by side in the native vector env of ``RotorFriction-v0``
(``gym.make_vec(..., vectorization_mode="vector_entry_point")``) with one batched
estimator; errors of the env or the estimator surface as they are.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

import rotor_gym  # noqa: F401  (registers RotorFriction-v0)
from agents.ablation.grid import effective_seeds, plant_params
from agents.ablation.measurement import MeasurementChannel, noise_streams
from agents.ablation.metrics import aggregate, estimation_metrics
from agents.ablation.versions import ENV_ID
from observers.rotor.estimator import Estimator

__all__ = ["TRACE_EVERY", "run_open_loop"]

#: Decimation of the stored ``|e|(t)`` trace (first seed).
TRACE_EVERY = 4


def run_open_loop(spec: Mapping[str, Any], est: Estimator) -> dict[str, Any]:
    """Open-loop part of a cell record: ``{"seeds", "aggregate", "trace"}``.

    Parameters
    ----------
    spec : mapping
        The cell specification (``Cell.spec``).
    est : Estimator
        The cell's estimator (reset here, with the batch of the seeds).
    """
    run, cond = spec["run"], spec["condition"]
    seeds = effective_seeds(spec, "open")
    S = len(seeds)
    dt = run["dt"]
    n = round(run["horizon"] / dt)
    plant = plant_params(cond["plant_scale"])
    env = gym.make_vec(
        ENV_ID,
        num_envs=S,
        vectorization_mode="vector_entry_point",
        params=plant,
        dt=dt,
        horizon=run["horizon"],
        quantization=cond["quantization"],
        observe_encoders=True,
    )
    x0 = run["open_loop"]["x0"]
    try:
        options = None if x0 is None else {"state": x0}
        obs, info = env.reset(seed=list(seeds), options=options)  # type: ignore[arg-type]
        chan = MeasurementChannel(
            est.measurement, cond["encoder_noise_std"], cond["delay"], noise_streams(seeds, 0)
        )
        X = np.empty((S, n + 1, 3))
        Xh = np.empty((S, n + 1, 3))
        X[:, 0] = info["state"]
        x0_hat = np.broadcast_to(np.asarray(cond["x0_hat"]), (S, 3))
        Xh[:, 0] = est.reset(x0_hat, chan.reset(obs, info["state"]))
        a = np.full((S, 1), run["open_loop"]["u"] / plant.u_max, dtype=np.float32)
        for k in range(n):
            obs, _, _, _, info = env.step(a)
            X[:, k + 1] = info["state"]
            Xh[:, k + 1] = est.update(
                np.asarray(info["u"]).reshape(S, 1), chan(obs, info["state"])
            )
    finally:
        env.close()
    t = np.arange(n + 1) * dt
    per_seed = []
    for i, s in enumerate(seeds):
        m = estimation_metrics(t, X[i], Xh[i], run["t_transient"], run["tolerance"])
        per_seed.append({"seed": s, **m})
    err0 = np.linalg.norm(X[0] - Xh[0], axis=1)[::TRACE_EVERY]
    trace = {"t": t[::TRACE_EVERY].tolist(), "error_norm": err0.tolist()}
    return {"seeds": per_seed, "aggregate": aggregate(per_seed), "trace": trace}
