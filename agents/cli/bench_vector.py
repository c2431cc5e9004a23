"""``rotor-gym bench vector``: vector-env speed for several batch sizes, beside Pendulum-v1.

Steps the native vector env of RotorFriction-v0 and the observed vector env of
RotorFrictionObserved-v0 (N plants and N SPR observers), both made by gym.make_vec with
vectorization_mode="vector_entry_point", for each batch size N under two workloads:

* random: uniform random actions in [-1, 1] (the rotors mostly stick, with frequent
  breakaways, so every step handles stick/slip events);
* stick-slip: the paper's constant u = 2 V (the lower discs mostly slip, with periodic
  stops).

Single-env Pendulum-v1 (gym.make) is stepped in between, so that both see the same
machine load. Prints env-steps per second and the ratio to Pendulum-v1 for each row,
then a markdown table; --out writes the numbers as JSON. The observed vector env is
measured twice: with its default observer threads and with the observers split over
every CPU whatever N.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

import rotor_gym  # noqa: F401  (registers RotorFriction-v0)
from agents.cli._common import BENCH_RANDOMISED, describe, positive_float, positive_int

if TYPE_CHECKING:
    from agents.progress import ProgressBar

HELP = "vector-env steps per second for several batch sizes, as ratios to Pendulum-v1"
DESCRIPTION = describe(__doc__)
EPILOG = """examples:
  rotor-gym bench vector               # N = 1, 64, 1024, 8192
  rotor-gym bench vector --quick --out bench_vector.json
  rotor-gym bench vector --sync        # also a SyncVectorEnv of 64 single envs
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``bench vector``."""
    p.add_argument(
        "--sizes",
        type=positive_int,
        nargs="+",
        default=[1, 64, 1024, 8192],
        metavar="N",
        help="batch sizes (default: 1 64 1024 8192)",
    )
    p.add_argument(
        "--window",
        type=positive_float,
        default=0.03,
        metavar="SECONDS",
        help="length of one timed window",
    )
    p.add_argument(
        "--windows", type=positive_int, default=15, metavar="N", help="interleaved window pairs"
    )
    p.add_argument("--quick", action="store_true", help="6 window pairs")
    p.add_argument(
        "--sync", action="store_true", help="also Gymnasium's SyncVectorEnv of 64 single envs"
    )
    p.add_argument(
        "--out", type=Path, default=None, metavar="FILE", help="write the numbers as JSON here"
    )


WORKLOADS = ("random", "stick-slip")


class _Pendulum:
    """Single-env ``Pendulum-v1`` (``gym.make``: default wrappers), stepped in windows."""

    def __init__(self) -> None:
        self.env = gym.make("Pendulum-v1")
        self.env.reset(seed=0)
        rng = np.random.default_rng(0)
        self.actions = rng.uniform(-2.0, 2.0, (256, 1)).astype(np.float32)
        self.k = 0
        self.window(500)  # warm-up

    def window(self, steps: int) -> float:
        """Seconds for ``steps`` steps (resets at episode ends included)."""
        env, acts = self.env, self.actions
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(acts[self.k & 255])
            self.k += 1
            if term or trunc:
                env.reset()
        return time.perf_counter() - t0


def _actions(workload: str, num_envs: int) -> list[np.ndarray]:
    if workload == "random":
        rng = np.random.default_rng(1)
        return [rng.uniform(-1.0, 1.0, (num_envs, 1)).astype(np.float32) for _ in range(64)]
    return [np.full((num_envs, 1), 0.4, dtype=np.float32)]


def _make(num_envs: int, mode: str) -> gym.vector.VectorEnv:
    return gym.make_vec("RotorFriction-v0", num_envs=num_envs, vectorization_mode=mode)


#: The batched implementations measured for every workload and N: row label -> factory
#: ``num_envs -> VectorEnv`` (stepped with ``(N, 1)`` actions in ``[-1, 1]``).
IMPLEMENTATIONS: dict[str, Any] = {
    "native vector env": lambda n: _make(n, "vector_entry_point"),
    "native vector env, randomised physics + torques": lambda n: gym.make_vec(
        "RotorFriction-v0", num_envs=n, vectorization_mode="vector_entry_point", **BENCH_RANDOMISED
    ),
    # N plants + N SPR observers (10 sub-steps, compiled kernel; goal: ratio >= 30 at N = 1024),
    # with the default observer_threads (blocks of >= 2048 on worker threads), then with
    # the observers split over every CPU whatever N
    "observed vector env": lambda n: gym.make_vec(
        "RotorFrictionObserved-v0", num_envs=n, vectorization_mode="vector_entry_point"
    ),
    "observed vector env, one block per CPU": lambda n: gym.make_vec(
        "RotorFrictionObserved-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        observer_threads=os.cpu_count() or 1,
    ),
}


def _measure(
    env: gym.vector.VectorEnv,
    acts: list[np.ndarray],
    pend: _Pendulum,
    window_s: float,
    windows: int,
) -> dict[str, float]:
    """Interleaved windows of vector-env and Pendulum steps (same machine load for both).

    Returns the best (fastest-window) rates, the ratio of the best rates and the median of
    the per-window-pair ratios; the best is the least disturbed by other processes on a
    shared machine, windows are long enough to contain the (bursty) stick/slip events.
    """
    n_env, k = env.num_envs, len(acts)
    t0 = time.perf_counter()
    for i in range(20):
        env.step(acts[i % k])
    per_step = (time.perf_counter() - t0) / 20
    steps = max(20, int(window_s / per_step))
    p_steps = 2000
    best_v = best_p = 0.0
    ratios = []
    count = 0
    for _ in range(windows):
        t0 = time.perf_counter()
        for i in range(steps):
            env.step(acts[(count + i) % k])
        v = steps * n_env / (time.perf_counter() - t0)
        count += steps
        p = p_steps / pend.window(p_steps)
        best_v, best_p = max(best_v, v), max(best_p, p)
        ratios.append(v / p)
    return {
        "env_steps_per_s": best_v,
        "pendulum_steps_per_s": best_p,
        "ratio_vs_pendulum": best_v / best_p,
        "ratio_median_of_windows": float(np.median(ratios)),
        "vector_steps_timed": count,
        "steps_per_window": steps,
    }


def _row(
    impl: str,
    env: gym.vector.VectorEnv,
    workload: str,
    n_env: int,
    pend: _Pendulum,
    window_s: float,
    windows: int,
    bar: ProgressBar,
) -> dict[str, Any]:
    """One table row: ``env`` (``n_env`` sub-envs) under ``workload``, then closed.

    Its line is printed through ``bar`` (a progress bar stays below it).
    """
    env.reset(seed=0)
    acts = _actions(workload, n_env)
    for i in range(100):  # warm-up: leave the reset transient
        env.step(acts[i % len(acts)])
    m = _measure(env, acts, pend, window_s, windows)
    states = getattr(env.unwrapped, "states", None)
    stuck = float(np.mean(states[:, 2] == 0.0)) if states is not None else float("nan")
    env.close()
    bar.echo(
        f"  {workload:10s} N={n_env:5d}: {m['env_steps_per_s']:12.4g} env-steps/s "
        f"({m['ratio_vs_pendulum']:7.1f}x Pendulum {m['pendulum_steps_per_s']:.4g}/s;"
        f" median {m['ratio_median_of_windows']:.1f}x)  [{impl}]"
    )
    bar.update()
    return {
        "impl": impl,
        "workload": workload,
        "num_envs": n_env,
        **m,
        "stuck_fraction_at_end": stuck,
    }


def run_bench(
    sizes: list[int],
    window_s: float,
    windows: int,
    sync: bool,
    progress: bool | None = False,
) -> dict[str, Any]:
    """All measurements (see :func:`_measure`), a line printed per row.

    ``progress``: a bar over the rows on stderr (:func:`agents.progress.progress`:
    ``True`` always, ``None`` only on a terminal, ``False`` never).
    """
    from agents.progress import progress as progress_bar

    rows: list[dict[str, Any]] = []
    total = len(IMPLEMENTATIONS) * len(WORKLOADS) * len(sizes) + int(sync)
    with progress_bar(total, "bench vector", unit="row", enabled=progress) as bar:
        pend = _Pendulum()
        for impl, factory in IMPLEMENTATIONS.items():
            for workload in WORKLOADS:
                for n_env in sizes:
                    env = factory(n_env)
                    rows.append(_row(impl, env, workload, n_env, pend, window_s, windows, bar))
        if sync:
            rows.append(_sync_row(pend, window_s, windows, bar))
        pend.env.close()
    return {
        "rows": rows,
        "window_seconds": window_s,
        "windows": windows,
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "gymnasium": gym.__version__,
            "cpu": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "loadavg": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        },
    }


def _sync_row(pend: _Pendulum, window_s: float, windows: int, bar: ProgressBar) -> dict[str, Any]:
    """The row of Gymnasium's ``SyncVectorEnv`` of 64 single envs, random actions."""
    n_env = 64
    env = _make(n_env, "sync")
    env.reset(seed=0)
    acts = _actions("random", n_env)
    for i in range(20):
        env.step(acts[i % len(acts)])
    m = _measure(env, acts, pend, window_s, max(2, windows // 3))
    env.close()
    bar.echo(
        f"  sync       N={n_env:5d}: {m['env_steps_per_s']:12.4g} env-steps/s "
        f"({m['ratio_vs_pendulum']:7.1f}x)"
    )
    bar.update()
    return {
        "impl": "SyncVectorEnv(RotorFrictionEnv)",
        "workload": "random",
        "num_envs": n_env,
        **m,
        "stuck_fraction_at_end": float("nan"),
    }


def markdown(result: dict[str, Any]) -> str:
    """Markdown table of ``result`` (rows of :func:`run_bench`)."""
    lines = [
        "| implementation | workload | N | env-steps/s | Pendulum-v1 steps/s | ratio "
        "| median ratio |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['impl']} | {r['workload']} | {r['num_envs']} | "
            f"{r['env_steps_per_s']:,.0f} | {r['pendulum_steps_per_s']:,.0f} | "
            f"{r['ratio_vs_pendulum']:.1f}x | {r['ratio_median_of_windows']:.1f}x |"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``bench vector``; returns the exit status."""
    windows = 6 if args.quick else args.windows
    print(
        f"RotorFriction-v0 vector env vs Pendulum-v1 (fastest of {windows} interleaved "
        f"windows of ~{args.window} s)"
    )
    result = run_bench(args.sizes, args.window, windows, args.sync, progress=None)
    print()
    print(markdown(result))
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
        print(f"\nwrote {args.out}")
    return 0
