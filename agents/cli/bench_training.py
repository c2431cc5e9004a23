"""``rotor-gym bench training``: wall time to parity with the LQI, beside two peers.

For each seed, in one process and alternating so that all see the same machine load:

1. rotor-gym's training (agents.train) with the shipped configuration of --algo on
   --env, stopping at the first quick evaluation at parity with the LQI controller
   (stick-slip free on every scenario of the parity-v1 suite, mean tracking error at
   most 1.05 times the LQI's); the time is the run's training clock at that evaluation,
   evaluations included;
2. PPO on Gymnasium's CartPole-v1 with RL-Zoo's tuned hyperparameters until a mean
   return of 475 over 10 evaluation episodes (evaluated every 2000 steps);
3. the LQI controller's design (linearisation and discrete Riccati equation) and its
   own evaluation on parity-v1.

Prints each time per seed, the medians, and the ratio of the medians (time to parity
over CartPole's time to 475). A run that does not reach parity within --max-steps is
reported as such (its time is a lower bound).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from agents.cli._common import describe, positive_int

HELP = "wall time to parity with the LQI over seeds, beside PPO on CartPole-v1 and the LQI"
DESCRIPTION = describe(__doc__)
EPILOG = """examples:
  rotor-gym bench training                         # PPO, 3 seeds
  rotor-gym bench training --algo sac --seeds 0 1 2 --json bench_training.json
  rotor-gym bench training --max-steps 20000 --no-cartpole   # a quick smoke run
"""

#: RL-Zoo's tuned PPO for CartPole-v1 (hyperparams/ppo.yml), linear schedules included.
CARTPOLE_PPO: dict[str, Any] = {
    "n_envs": 8, "n_steps": 32, "batch_size": 256, "gae_lambda": 0.8, "gamma": 0.98,
    "n_epochs": 20, "ent_coef": 0.0, "learning_rate": 0.001, "clip_range": 0.2,
}  # fmt: skip
#: The return CartPole-v1 is solved at (its ``spec.reward_threshold``).
CARTPOLE_THRESHOLD = 475.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``bench training``."""
    p.add_argument("--algo", choices=("ppo", "sac"), default="ppo", help="algorithm")
    p.add_argument(
        "--env",
        default="RotorFrictionObservedIntegral-v0",
        metavar="ID",
        help="policy env id: what the agent observes",
    )
    p.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=[0, 1, 2],
        metavar="SEED",
        help="seeds (default: 0 1 2)",
    )
    p.add_argument(
        "--max-steps",
        type=positive_int,
        default=None,
        metavar="STEPS",
        help="budget per run (default: the configuration's n_timesteps)",
    )
    p.add_argument("--no-cartpole", action="store_true", help="skip the CartPole-v1 peer")
    p.add_argument(
        "--json", type=Path, default=None, metavar="FILE", help="also write the numbers here"
    )


def _linear(start: float) -> Any:
    return lambda progress: progress * start


def cartpole_time_to_threshold(seed: int, max_steps: int = 500_000) -> dict[str, Any]:
    """Wall time of RL-Zoo's PPO on ``CartPole-v1`` until a mean eval return >= 475."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import EvalCallback, StopTrainingOnRewardThreshold
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    kw = dict(CARTPOLE_PPO)
    n_envs = kw.pop("n_envs")
    kw["learning_rate"] = _linear(kw["learning_rate"])
    kw["clip_range"] = _linear(kw["clip_range"])
    env = make_vec_env("CartPole-v1", n_envs=n_envs, seed=seed)
    eval_env = make_vec_env("CartPole-v1", n_envs=1, seed=seed + 10_000)
    stop = StopTrainingOnRewardThreshold(reward_threshold=CARTPOLE_THRESHOLD, verbose=0)
    cb = EvalCallback(
        eval_env, callback_on_new_best=stop, eval_freq=max(2000 // n_envs, 1),
        n_eval_episodes=10, verbose=0,
    )  # fmt: skip
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kw)
    t0 = time.perf_counter()
    model.learn(max_steps, callback=cb)
    wall = time.perf_counter() - t0
    reached = bool(cb.best_mean_reward >= CARTPOLE_THRESHOLD)
    return {"seed": seed, "steps": int(model.num_timesteps), "wall_s": wall, "reached": reached}


def time_to_parity(
    algo: str, env_id: str, seed: int, max_steps: int | None, folder: Path
) -> dict[str, Any]:
    """One ``agents.train`` run that stops at parity; its steps and training wall time."""
    from agents.training import train

    t0 = time.perf_counter()
    res = train(
        algo, env_id, folder / f"{algo}-{seed}", seed=seed, n_timesteps=max_steps,
        tensorboard=False, evaluate_during_training=False,
    )  # fmt: skip
    total = time.perf_counter() - t0
    reached = res.parity_reached
    return {
        "seed": seed,
        "reached": reached is not None,
        "steps": int(reached["step"] if reached else res.num_timesteps),
        "wall_s": float(reached["elapsed"] if reached else res.wall_time),
        "process_s": total,
    }


def lqi_time(suite: str = "parity-v1") -> dict[str, Any]:
    """Design time of the LQI, and the time of its evaluation on ``suite``."""
    from agents.baselines import LQIController, design_lqi
    from agents.evaluation import evaluate
    from rotor_gym import RotorParams

    t0 = time.perf_counter()
    design_lqi(RotorParams(), 3.5, 0.01)
    design = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = evaluate(LQIController(), suite, record=False)
    return {
        "design_s": design,
        "evaluation_s": time.perf_counter() - t0,
        "tracking_rms": res.aggregate["tracking_rms"],
    }


def _median(rows: list[dict[str, Any]]) -> float:
    return float(statistics.median(r["wall_s"] for r in rows)) if rows else float("nan")


def run(args: argparse.Namespace) -> int:
    """Run ``bench training``; returns the exit status."""
    from agents.envs import policy_env_id
    from agents.progress import progress

    env_id = policy_env_id(args.env)
    rotor: list[dict[str, Any]] = []
    cart: list[dict[str, Any]] = []
    lqi: list[dict[str, Any]] = []
    stages = 2 if args.no_cartpole else 3
    with (
        tempfile.TemporaryDirectory(prefix="bench-training-") as tmp,
        progress(len(args.seeds) * stages, "bench training", unit="run") as bar,
    ):  # one bar step per timed run, between the runs
        for seed in args.seeds:
            bar.describe(f"bench training: {args.algo} to parity, seed {seed}")
            rotor.append(time_to_parity(args.algo, env_id, seed, args.max_steps, Path(tmp)))
            bar.update()
            if not args.no_cartpole:
                bar.describe(f"bench training: CartPole-v1, seed {seed}")
                cart.append(cartpole_time_to_threshold(seed))
                bar.update()
            bar.describe("bench training: LQI")
            lqi.append(lqi_time())
            bar.update()
    print(f"| seed | {args.algo.upper()} {env_id}: to parity [s] | steps | "
          "CartPole-v1 PPO to 475 [s] | steps | LQI design [s] |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for i, r in enumerate(rotor):
        c = cart[i] if cart else None
        mark = "" if r["reached"] else " (not reached)"
        ctext = f"{c['wall_s']:.1f}{'' if c['reached'] else ' (not reached)'}" if c else "-"
        csteps = str(c["steps"]) if c else "-"
        print(f"| {r['seed']} | {r['wall_s']:.1f}{mark} | {r['steps']} | {ctext} | {csteps} | "
              f"{lqi[i]['design_s']:.4f} |")  # fmt: skip
    med_r, med_c = _median(rotor), _median(cart)
    med_lqi = statistics.median(x["design_s"] for x in lqi)
    reached = sum(r["reached"] for r in rotor)
    print(f"\nmedian time to parity: {med_r:.1f} s ({reached}/{len(rotor)} seeds reached parity)")
    if cart:
        print(f"median CartPole-v1 PPO time to 475: {med_c:.1f} s; ratio {med_r / med_c:.2f}")
    print(f"median LQI design time: {med_lqi:.4f} s (its evaluation on parity-v1: "
          f"{statistics.median(x['evaluation_s'] for x in lqi):.1f} s)")  # fmt: skip
    if args.json:
        out = {"algo": args.algo, "env_id": env_id, "rotor": rotor, "cartpole": cart,
               "lqi": lqi, "median_time_to_parity_s": med_r,
               "median_cartpole_time_s": med_c, "median_lqi_design_s": med_lqi}  # fmt: skip
        args.json.write_text(json.dumps(out, indent=2))
    return 0
