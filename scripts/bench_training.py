#!/usr/bin/env python
"""PPO training throughput on the observed rotor env against PPO on ``CartPole-v1``.

Measures SB3 PPO training steps per second (``model.learn`` wall time, rollouts and
gradient updates together) with the shipped hyperparameters of
``agents/hyperparams/ppo.yml`` for a policy env (default
``RotorFrictionObservedIntegral-v0``: the SPR observer in the loop with its full 10
sub-steps, the env :func:`agents.training.make_training_env` builds), beside PPO on
``CartPole-v1`` with the same network (``policy_kwargs``), ``n_envs``, ``n_steps``,
``batch_size`` and ``n_epochs`` (SB3's ``make_vec_env``: a ``DummyVecEnv`` of
``Monitor``-ed envs, the usual way to train it). The runs alternate in one process, so
that both see the same machine load, and the table gives the median of the repeats and
the ratio ``rotor steps/s / CartPole steps/s`` of each repeat (median and range over the
repeats, each pair measured back to back): about 1 means the learner, not the env,
bounds training. The same ratio by CPU time of the process (``time.process_time``) is
printed beside it: on shared cores it is less sensitive to the other processes' load.
``--dummy`` adds the rotor env as a ``DummyVecEnv`` of single envs (the path before the
batched env and the SB3 adapter). Torch runs on one thread, as in :func:`agents.train`.

Usage::

    python scripts/bench_training.py                      # 3 PPO iterations x 3 repeats
    python scripts/bench_training.py --quick --dummy --out bench_training.json
    python scripts/bench_training.py --env RotorFrictionObservedTracking-v0
    python scripts/bench_training.py -p n_envs:16 -p n_steps:128   # same rollout size
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.cli.train import add_override_argument


def _setups(
    env_id: str, dummy: bool, overrides: dict[str, Any]
) -> tuple[dict[str, Any], list[tuple[str, Any]]]:
    """PPO keyword arguments shared by all runs, and (label, env factory) pairs."""
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    from agents.training import make_config, make_training_env
    from agents.zoo import resolve_policy_kwargs

    cfg = make_config("ppo", env_id, overrides=overrides)
    kw = dict(cfg.algo_kwargs)
    kw["policy_kwargs"] = resolve_policy_kwargs(kw.get("policy_kwargs"))
    runs: list[tuple[str, Any]] = [
        (f"{cfg.env_id} (batched + SB3VecEnv)", lambda: make_training_env(cfg)),
        ("CartPole-v1 (DummyVecEnv)", lambda: make_vec_env(gym.make, cfg.n_envs,
                                                           env_kwargs={"id": "CartPole-v1"})),
    ]  # fmt: skip
    if dummy:
        runs.insert(
            1, (f"{cfg.env_id} (DummyVecEnv)", lambda: make_training_env(cfg, batched=False))
        )
    return {"n_envs": cfg.n_envs, "policy": cfg.policy, **kw}, runs


def _steps_per_s(
    make_env: Any, ppo_kwargs: dict[str, Any], iterations: int, seed: int
) -> tuple[float, float]:
    """Training steps per wall second and per CPU second of this process."""
    from stable_baselines3 import PPO

    kw = dict(ppo_kwargs)
    kw.pop("n_envs")
    policy = kw.pop("policy")
    env = make_env()
    model = PPO(policy, env, seed=seed, device="cpu", verbose=0, **kw)
    model.learn(kw["n_steps"] * env.num_envs)  # warm-up: first rollout and update
    steps = iterations * kw["n_steps"] * env.num_envs
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(steps, reset_num_timesteps=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    return steps / wall, steps / cpu


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0] if __doc__ else None,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--env",
        default="RotorFrictionObservedIntegral-v0",
        help="policy env id (its entry of agents/hyperparams/ppo.yml)",
    )
    parser.add_argument(
        "--iterations", type=int, default=3, help="PPO iterations (rollout + update) timed per run"
    )
    parser.add_argument("--repeats", type=int, default=3, help="alternating repeats")
    parser.add_argument("--quick", action="store_true", help="1 iteration, 2 repeats")
    parser.add_argument(
        "--dummy", action="store_true", help="also the rotor env as a DummyVecEnv of single envs"
    )
    add_override_argument(
        parser, "override a hyperparameter of both runs (YAML value), e.g. n_envs:16"
    )
    parser.add_argument("--out", type=Path, default=None, help="write the numbers as JSON")
    args = parser.parse_args(argv)  # fmt: skip
    if args.quick:
        args.iterations, args.repeats = 1, 2
    for name in ("iterations", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1")
    import torch

    import rotor_gym  # noqa: F401  (registers the ids)

    torch.set_num_threads(1)
    try:
        ppo_kwargs, runs = _setups(args.env, args.dummy, dict(args.param))
    except ValueError as exc:
        parser.error(str(exc))
    rates: dict[str, list[float]] = {label: [] for label, _ in runs}
    cpu_rates: dict[str, list[float]] = {label: [] for label, _ in runs}
    for rep in range(args.repeats):
        for label, make_env in runs:
            wall, cpu = _steps_per_s(make_env, ppo_kwargs, args.iterations, seed=rep)
            rates[label].append(wall)
            cpu_rates[label].append(cpu)
            print(
                f"  repeat {rep + 1}: {label}: {wall:.0f} steps/s ({cpu:.0f} per CPU-s)",
                flush=True,
            )
    net = ppo_kwargs["policy_kwargs"].get("net_arch")
    act = getattr(ppo_kwargs["policy_kwargs"].get("activation_fn"), "__name__", "Tanh")
    print(
        f"\nPPO, n_envs={ppo_kwargs['n_envs']}, n_steps={ppo_kwargs['n_steps']}, "
        f"batch_size={ppo_kwargs['batch_size']}, n_epochs={ppo_kwargs['n_epochs']}, "
        f"net_arch={net} ({act}), torch threads 1, {args.iterations} iterations x "
        f"{args.repeats} repeats, {os.cpu_count()} CPUs\n"
    )
    print(
        "| env | PPO training steps/s (median) | ratio to CartPole-v1 (median of the "
        "repeats' ratios, range) | CPU-time ratio (same) |"
    )
    print("|---|---|---|---|")
    table = {}
    peer_label = runs[-1][0]
    for label, _ in runs:
        med = statistics.median(rates[label])
        ratios = [a / b for a, b in zip(rates[label], rates[peer_label], strict=True)]
        cpu_ratios = [a / b for a, b in zip(cpu_rates[label], cpu_rates[peer_label], strict=True)]
        table[label] = {
            "steps_per_s": rates[label], "median": med, "ratios": ratios,
            "ratio": statistics.median(ratios), "steps_per_cpu_s": cpu_rates[label],
            "cpu_ratios": cpu_ratios, "cpu_ratio": statistics.median(cpu_ratios),
        }  # fmt: skip
        print(
            f"| {label} | {med:.0f} | {statistics.median(ratios):.2f} "
            f"({min(ratios):.2f}-{max(ratios):.2f}) | {statistics.median(cpu_ratios):.2f} "
            f"({min(cpu_ratios):.2f}-{max(cpu_ratios):.2f}) |"
        )
    if args.out is not None:
        args.out.write_text(json.dumps({
            "ppo": {k: v for k, v in ppo_kwargs.items() if k != "policy_kwargs"},
            "net_arch": net, "iterations": args.iterations, "repeats": args.repeats,
            "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
            "runs": table,
        }, indent=2))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
