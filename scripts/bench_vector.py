"""Throughput of the native vector env ``RotorFriction-v0`` against ``Pendulum-v1``.

Measures env-steps per second of :class:`rotor_gym.envs.vector.RotorFrictionVectorEnv`
(``gym.make_vec(..., vectorization_mode="vector_entry_point")``) for several batch sizes N
and two action workloads, beside single-env ``Pendulum-v1`` steps per second (``gym.make``,
default wrappers) measured in the same run, interleaved with the vector-env measurements so
that both see the same machine load. Prints a markdown table of the ratios
``vector env-steps/s / Pendulum steps/s``; ``--out`` writes the numbers as JSON.

Workloads:

* ``random``: i.i.d. uniform actions in ``[-1, 1]`` each step (the rotors mostly stick,
  with frequent breakaways: the event path is exercised every step);
* ``stick-slip``: the paper's constant ``u = 2 V`` (``a = 0.4``): the lower discs slip
  with periodic stops, so the RK4 slip path dominates.

Usage::

    python scripts/bench_vector.py                 # N = 1, 64, 1024, 8192
    python scripts/bench_vector.py --quick --out bench_vector.json
    python scripts/bench_vector.py --sync          # also SyncVectorEnv of single envs, N = 64
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import rotor_gym  # noqa: F401  (registers RotorFriction-v0)

WORKLOADS = ("random", "stick-slip")


def _pendulum_rate(seconds: float) -> float:
    """Single-env ``Pendulum-v1`` steps/s (``gym.make``: default wrappers, resets)."""
    env = gym.make("Pendulum-v1")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-2.0, 2.0, (256, 1)).astype(np.float32)
    for i in range(200):  # warm-up
        env.step(actions[i % 256])
    n = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for i in range(500):
            _, _, term, trunc, _ = env.step(actions[i % 256])
            if term or trunc:
                env.reset()
        n += 500
        t = time.perf_counter()
        if t >= deadline:
            break
    env.close()
    return n / (t - t0)


def _actions(workload: str, num_envs: int) -> list[np.ndarray]:
    if workload == "random":
        rng = np.random.default_rng(1)
        return [rng.uniform(-1.0, 1.0, (num_envs, 1)).astype(np.float32) for _ in range(64)]
    return [np.full((num_envs, 1), 0.4, dtype=np.float32)]


def _vector_rate(
    env: gym.vector.VectorEnv, actions: list[np.ndarray], seconds: float
) -> tuple[float, int]:
    """Env-steps/s of a (warm) vector env over about ``seconds``."""
    k = len(actions)
    n = 0
    batch = max(1, min(200, int(2e5 // env.num_envs)))
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for i in range(batch):
            env.step(actions[(n + i) % k])
        n += batch
        t = time.perf_counter()
        if t >= deadline:
            break
    return n * env.num_envs / (t - t0), n


def _make(num_envs: int, mode: str) -> gym.vector.VectorEnv:
    return gym.make_vec("RotorFriction-v0", num_envs=num_envs, vectorization_mode=mode)


def run(sizes: list[int], seconds: float, repeats: int, sync: bool) -> dict[str, Any]:
    """All measurements; best of ``repeats`` for each (vector and Pendulum interleaved)."""
    rows: list[dict[str, Any]] = []
    pend_all: list[float] = []
    for workload in WORKLOADS:
        for n_env in sizes:
            env = _make(n_env, "vector_entry_point")
            env.reset(seed=0)
            acts = _actions(workload, n_env)
            for i in range(100):  # warm-up: leave the reset transient
                env.step(acts[i % len(acts)])
            best_v, best_p, steps = 0.0, 0.0, 0
            for _ in range(repeats):
                p = _pendulum_rate(seconds)
                v, s = _vector_rate(env, acts, seconds)
                pend_all.append(p)
                best_p, best_v, steps = max(best_p, p), max(best_v, v), steps + s
            stuck = float(np.mean(env.unwrapped.states[:, 2] == 0.0))
            env.close()
            rows.append(
                {
                    "impl": "native vector env",
                    "workload": workload,
                    "num_envs": n_env,
                    "env_steps_per_s": best_v,
                    "pendulum_steps_per_s": best_p,
                    "ratio_vs_pendulum": best_v / best_p,
                    "vector_steps_timed": steps,
                    "stuck_fraction_at_end": stuck,
                }
            )
            print(
                f"  {workload:10s} N={n_env:5d}: {best_v:12.4g} env-steps/s "
                f"({best_v / best_p:7.1f}x Pendulum {best_p:.4g}/s)",
                flush=True,
            )
    if sync:
        n_env = 64
        env = _make(n_env, "sync")
        env.reset(seed=0)
        acts = _actions("random", n_env)
        for i in range(20):
            env.step(acts[i % len(acts)])
        p = _pendulum_rate(seconds)
        v, s = _vector_rate(env, acts, seconds)
        env.close()
        rows.append(
            {
                "impl": "SyncVectorEnv(RotorFrictionEnv)",
                "workload": "random",
                "num_envs": n_env,
                "env_steps_per_s": v,
                "pendulum_steps_per_s": p,
                "ratio_vs_pendulum": v / p,
                "vector_steps_timed": s,
                "stuck_fraction_at_end": float("nan"),
            }
        )
        print(f"  sync       N={n_env:5d}: {v:12.4g} env-steps/s ({v / p:7.1f}x)", flush=True)
    return {
        "rows": rows,
        "pendulum_steps_per_s_median": float(np.median(pend_all)),
        "seconds_per_measurement": seconds,
        "repeats": repeats,
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "gymnasium": gym.__version__,
            "cpu": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "loadavg": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        },
    }


def markdown(result: dict[str, Any]) -> str:
    """Markdown table of ``result`` (rows of :func:`run`)."""
    lines = [
        "| implementation | workload | N | env-steps/s | Pendulum-v1 steps/s | ratio |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['impl']} | {r['workload']} | {r['num_envs']} | "
            f"{r['env_steps_per_s']:,.0f} | {r['pendulum_steps_per_s']:,.0f} | "
            f"{r['ratio_vs_pendulum']:.1f}x |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 8192])
    ap.add_argument("--seconds", type=float, default=0.5, help="per measurement")
    ap.add_argument("--repeats", type=int, default=3, help="best of (interleaved)")
    ap.add_argument("--quick", action="store_true", help="0.2 s x 2 repeats")
    ap.add_argument("--sync", action="store_true", help="also SyncVectorEnv, N = 64")
    ap.add_argument("--out", type=Path, default=None, help="write JSON here")
    args = ap.parse_args(argv)
    if any(n < 1 for n in args.sizes):
        ap.error("sizes must be >= 1")
    seconds, repeats = (0.2, 2) if args.quick else (args.seconds, args.repeats)
    if seconds <= 0 or repeats < 1:
        ap.error("--seconds must be > 0 and --repeats >= 1")
    print(f"RotorFriction-v0 vector env vs Pendulum-v1 (best of {repeats} x {seconds} s)")
    result = run(args.sizes, seconds, repeats, args.sync)
    print()
    print(markdown(result))
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
