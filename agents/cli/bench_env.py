"""``rotor-gym bench env``: single-env speed beside Pendulum-v1, and accuracy.

Steps RotorFriction-v0, RotorFrictionObserved-v0 (the SPR observer in the loop),
RotorFriction-v0 with randomised physics and disturbance torques, and Gymnasium's
Pendulum-v1, each made by gym.make, with random actions, interleaved over several rounds
in one process. Prints each env's median steps per second and its ratio to Pendulum-v1:
absolute rates vary with the machine and its load, the ratio compares. Then prints the
simulator's largest state error over the paper's 20 s stick-slip run (u = 2 V from rest,
dt = 0.01 s) against a high-accuracy reference (scipy's DOP853, rtol 1e-12).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from agents.cli._common import BENCH_RANDOMISED, describe, positive_int

#: The envs measured beside Pendulum-v1: label -> (id, keyword arguments of ``gym.make``).
#: Every case is stepped in the same rounds (interleaved with Pendulum) and gets its own
#: ratio.
CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "RotorFriction-v0": ("RotorFriction-v0", {}),
    # the SPR observer in the loop, 10 sub-steps (required ratio >= 0.3 to Pendulum-v1, goal >= 1)
    "RotorFrictionObserved-v0": ("RotorFrictionObserved-v0", {}),
    # randomised physics and noise torques on both discs (agents.cli._common)
    "RotorFriction-v0, randomised physics + torques": ("RotorFriction-v0", BENCH_RANDOMISED),
}

HELP = "single-env steps per second as a ratio to Pendulum-v1, and accuracy"
DESCRIPTION = describe(__doc__)
EPILOG = """examples:
  rotor-gym bench env                  # 5 rounds of 20000 steps per env
  rotor-gym bench env --quick          # 2 rounds of 2000 steps (a few seconds)
  rotor-gym bench env --json bench_env.json
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``bench env``."""
    p.add_argument(
        "--steps", type=positive_int, default=20000, metavar="N", help="steps per env per round"
    )
    p.add_argument(
        "--rounds", type=positive_int, default=5, metavar="N", help="interleaved rounds"
    )
    p.add_argument("--quick", action="store_true", help="2 rounds of 2000 steps")
    p.add_argument(
        "--json", type=Path, default=None, metavar="FILE", help="also write the numbers here"
    )


def steps_per_second(env_id: str, n: int, seed: int = 0, **kwargs: Any) -> float:
    """Random-action steps per second of ``gym.make(env_id)`` over ``n`` steps."""
    import gymnasium as gym

    import rotor_gym  # noqa: F401  (registers RotorFriction-v0)

    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(256)]
    step = env.step
    t0 = time.perf_counter()
    for i in range(n):
        _, _, term, trunc, _ = step(actions[i & 255])
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t0)


def run(args: argparse.Namespace) -> int:
    """Run ``bench env``; returns the exit status."""
    import numpy as np

    from agents.progress import progress
    from rotor_gym.simulation import simulate, simulate_reference

    steps, rounds = (2000, 2) if args.quick else (args.steps, args.rounds)
    rates: dict[str, list[float]] = {name: [] for name in CASES}
    pend = []
    # one bar step per measurement (between the timed loops, never inside one)
    total = len(CASES) + rounds * (len(CASES) + 1) + 1
    with progress(total, "bench env", unit="run") as bar:
        for env_id, kwargs in CASES.values():  # warm-up: compiled kernels load (or compile)
            steps_per_second(env_id, 10, **kwargs)
            bar.update()
        for _ in range(rounds):
            for name, (env_id, kwargs) in CASES.items():
                rates[name].append(steps_per_second(env_id, steps, **kwargs))
                bar.update()
            pend.append(steps_per_second("Pendulum-v1", steps))
            bar.update()
        # accuracy at the default settings: the paper's 20 s stick-slip run, every instant
        bar.describe("bench env: accuracy")
        u = np.full(2000, 2.0)
        X = simulate(np.zeros(3), u, 0.01)
        R = simulate_reference(np.zeros(3), u, 0.01, rtol=1e-12, atol=1e-13)
        err = float(np.abs(X - R).max())
        bar.update()
    med = {name: float(np.median(v)) for name, v in rates.items()}
    r, p = med["RotorFriction-v0"], float(np.median(pend))

    out: dict[str, Any] = {
        "rotor_steps_per_s": r,
        "pendulum_steps_per_s": p,
        "ratio": r / p,
        "cases": {name: {"steps_per_s": v, "ratio": v / p} for name, v in med.items()},
        "max_state_error_paper_run": err,
        "rounds": rounds,
        "steps": steps,
    }
    print("| env (gym.make, 1 env) | steps/s (median) |")
    print("|---|---|")
    for name, v in med.items():
        print(f"| {name} | {v:,.0f} |")
    print(f"| Pendulum-v1 | {p:,.0f} |")
    print(f"\nratio RotorFriction-v0 / Pendulum-v1 = {r / p:.2f}  (required >= 1, goal >= 3)")
    for name, v in med.items():
        if name != "RotorFriction-v0":
            print(f"ratio {name} / Pendulum-v1 = {v / p:.2f}")
    print(f"max state error vs DOP853 reference, paper run, 2000 instants = {err:.2e}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0
