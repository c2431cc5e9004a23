#!/usr/bin/env python
"""How low can any LQI go on ``mismatch-v1``'s noise-torque scenario?

``torque-both-noise`` (filtered noise torques on both discs) dominates the mean RMS of
every policy on ``mismatch-v1``: it adds ``RMS / 46`` to the mean. This script measures
the LQI over a sweep of its weights ``(Q, R)`` in two forms:

* on the *true state* (``LQIController(observation="state")``, through the harness);
* on the encoder observer with **disturbance feed-forward**: the observer's estimates of
  the torques on both discs, ``(d_u, d_l)``, shift the LQI's equilibrium
  (``LQIController(x_hat, torques=(d_u, d_l))``), with the observer's default tuning and
  with the faster torque estimate of the torque-feature policy id
  (:data:`agents.envs.TORQUE_ESTIMATOR`).

It prints the tracking RMS on that scenario and the floor it puts under the suite's mean.
See docs/agents.md (result on mismatch-v1).

Usage::

    python scripts/noise_torque_floor.py [--scenario torque-both-noise]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: (Q, R) of the sweep: the default weights, then heavier ones on the speed and integral.
SWEEP: tuple[tuple[tuple[float, float, float, float], float], ...] = (
    ((1.0, 0.1, 10.0, 10.0), 1.0),
    ((1.0, 0.1, 10.0, 10.0), 0.1),
    ((1.0, 0.1, 100.0, 100.0), 1.0),
    ((1.0, 0.1, 100.0, 100.0), 0.1),
    ((1.0, 0.1, 1000.0, 1000.0), 1.0),
    ((1.0, 0.1, 1000.0, 1000.0), 0.1),
    ((1.0, 0.1, 10.0, 10.0), 0.01),
    ((1.0, 0.1, 20.0, 20.0), 0.01),
    ((1.0, 0.1, 30.0, 30.0), 0.01),
)


def feedforward_rms(
    scenario: Any, Q: Any, R: float, tuning: dict[str, float] | None = None
) -> float:
    """Tracking RMS (t >= t_transient) of the LQI on the encoder observer (``tuning``:
    overrides of its default tuning) with the observer's torque estimates fed forward,
    on ``scenario`` (Table I model)."""
    import gymnasium as gym
    import numpy as np

    from agents import metrics
    from agents.baselines import LQIController
    from agents.policies import ScenarioContext
    from observers.rotor.encoders import EncoderObserver
    from rotor_gym import DEFAULT_PARAMS

    params = DEFAULT_PARAMS
    env = gym.make("RotorFriction-v0", **{**scenario.env_kwargs(params), "observe_encoders": True})
    obs, info = env.reset(seed=scenario.seed, options=scenario.reset_options())
    base: Any = env.unwrapped
    lqi = LQIController(Q=Q, R=R)
    lqi.reset(ScenarioContext(scenario.name, scenario.omega_ref, base.dt, params))
    est = EncoderObserver(params, base.dt, tuning=tuning)
    x0 = scenario.x0_hat if scenario.x0_hat is not None else (3.0, 3.0, 3.0)
    x_hat = est.reset(np.asarray(x0, dtype=np.float64), np.asarray(obs, dtype=np.float64))
    x3 = [float(info["state"][2])]
    for _ in range(base.max_steps):
        action = lqi(x_hat, torques=est.disturbance)
        obs, _, terminated, truncated, info = env.step(action)
        x_hat = est.update(np.array([info["u"]]), np.asarray(obs, dtype=np.float64))
        x3.append(float(info["state"][2]))
        if terminated or truncated:
            break
    env.close()
    t = np.arange(len(x3)) * base.dt  # the harness's window and metric
    return metrics.tracking_rms(t, np.asarray(x3), scenario.omega_ref, scenario.t_transient)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the sweep; the exit status."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--scenario", default="torque-both-noise", help="a mismatch-v1 scenario")
    parser.add_argument(
        "--suite",
        action="store_true",
        help="instead of the sweep: the whole of mismatch-v1 for the built-in lqi-torques "
        "(the LQI with torque feed-forward of the residual policy id, agents.envs.residual: "
        "Q = (1, 0.1, 20, 20), R = 0.01, on the faster torque estimate), by the harness",
    )
    args = parser.parse_args(argv)

    from agents.baselines import LQIController
    from agents.envs import TORQUE_ESTIMATOR
    from agents.evaluation import run_scenario
    from agents.scenarios import load_suite

    fast: Any = TORQUE_ESTIMATOR["estimator_options"]

    suite = load_suite("mismatch-v1")
    by_name = {s.name: s for s in suite.scenarios}
    if args.scenario not in by_name:
        parser.error(f"unknown scenario {args.scenario!r}; mismatch-v1 has {sorted(by_name)}")
    sc = by_name[args.scenario]
    n = len(suite.scenarios)
    if args.suite:  # the built-in lqi-torques, through the harness
        from agents.baselines import builtin_policy
        from agents.envs.residual import RESIDUAL_LQI_Q, RESIDUAL_LQI_R
        from agents.evaluation import evaluate

        Q, R = RESIDUAL_LQI_Q, RESIDUAL_LQI_R
        ctrl, _, kwargs = builtin_policy("lqi-torques")
        result = evaluate(ctrl, suite, record=False, **kwargs)
        rms = {r.scenario.name: r.metrics["tracking_rms"] for r in result.results}
        rest = [v for k, v in rms.items() if k != sc.name]
        worst = max((k for k in rms if k != sc.name), key=rms.__getitem__)
        print(
            f"mismatch-v1, LQI Q = {Q}, R = {R} with torque feed-forward, observer tuning "
            f"{fast['tuning']}: mean RMS {sum(rms.values()) / n:.4g} rad/s over {n} "
            f"scenarios; {sc.name} {rms[sc.name]:.4g}; the other {n - 1}: mean "
            f"{sum(rest) / len(rest):.3g}, worst {worst} {rms[worst]:.3g}"
        )
        return 0
    print(f"{sc.name}: tracking RMS [rad/s] (and RMS/{n}, its share of the suite's mean)")
    print(
        "| Q | R | LQI, true state | LQI, encoder observer + torque feed-forward "
        f"| the same, observer tuning {fast['tuning']} |"
    )
    print("|---|---|---|---|---|")
    for Q, R in SWEEP:
        lqi = LQIController(Q=Q, R=R, observation="state")
        state = run_scenario(lqi, sc, observation="state", record=False).metrics["tracking_rms"]
        cells = [state, feedforward_rms(sc, Q, R), feedforward_rms(sc, Q, R, fast["tuning"])]
        print(f"| {Q} | {R} | " + " | ".join(f"{v:.4g} ({v / n:.2g})" for v in cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
