"""Single-env throughput of RotorFriction-v0 beside gymnasium's Pendulum-v1, and the
simulator's accuracy at the same settings.

Both envs are made with ``gym.make`` (same wrapper stack) and stepped in the same process,
interleaved over several rounds; the ratio of the medians is printed (machines are noisy,
absolute numbers are not comparable across runs, the ratio is).

    python scripts/bench_env.py [--steps 20000] [--rounds 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import rotor_gym  # noqa: F401  (registers RotorFriction-v0)
from rotor_gym.simulation import simulate, simulate_reference

#: The envs measured beside Pendulum-v1: id -> keyword arguments of ``gym.make``. Every
#: case is stepped in the same rounds (interleaved with Pendulum) and gets its own ratio.
CASES: dict[str, dict[str, object]] = {
    "RotorFriction-v0": {},
    # the SPR observer in the loop, 10 sub-steps (issue 9: required >= 0.3, goal >= 1)
    "RotorFrictionObserved-v0": {},
}


def steps_per_second(env_id: str, n: int, seed: int = 0, **kwargs: object) -> float:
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    rates: dict[str, list[float]] = {name: [] for name in CASES}
    pend = []
    for _ in range(args.rounds):
        for name, kwargs in CASES.items():
            rates[name].append(steps_per_second(name, args.steps, **kwargs))
        pend.append(steps_per_second("Pendulum-v1", args.steps))
    med = {name: float(np.median(v)) for name, v in rates.items()}
    r, p = med["RotorFriction-v0"], float(np.median(pend))

    # accuracy at the default settings: the paper's 20 s stick-slip run, every instant
    u = np.full(2000, 2.0)
    X = simulate(np.zeros(3), u, 0.01)
    R = simulate_reference(np.zeros(3), u, 0.01, rtol=1e-12, atol=1e-13)
    err = float(np.abs(X - R).max())

    out = {
        "rotor_steps_per_s": r,
        "pendulum_steps_per_s": p,
        "ratio": r / p,
        "cases": {name: {"steps_per_s": v, "ratio": v / p} for name, v in med.items()},
        "max_state_error_paper_run": err,
        "rounds": args.rounds,
        "steps": args.steps,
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


if __name__ == "__main__":
    main()
