"""Train a PPO agent, score it on a scenario suite beside the LQI controller, and plot it.

The three steps of the project's RL workflow in Python: ``agents.train`` (Stable-
Baselines3 PPO with the shipped hyperparameters, crash-safe run folder),
``agents.evaluate`` (the versioned scenario suite and its stick-slip metrics) and
``agents.plotting`` (figures of the recorded trajectories).

    python examples/train_evaluate_plot.py                   # 4096 steps: seconds, a poor agent
    python examples/train_evaluate_plot.py --steps 1000000 --suite default-v1   # a real run

Writes the run folder <out>/run and the figures <out>/overview.png (the lower-disc speed
in every scenario) and <out>/scenario.png (speed, voltage and estimation error of the
first scenario). --out must not hold a run already. Needs the [agents] and [plots]
extras.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agents import LQIController, compare_table, evaluate, load_agent, train
from agents.plotting import plot_overview, plot_scenario, save_figure

ENV_ID = "RotorFrictionObservedIntegral-v0"  # what the agent sees: the SPR observer's estimate


def main(steps: int, out: Path, suite: str = "smoke-v1", seed: int = 0) -> list[Path]:
    # 1. train: hyperparameters from agents/hyperparams/ppo.yml, budget from --steps
    run = train(
        "ppo",
        ENV_ID,
        out / "run",
        seed=seed,
        n_timesteps=steps,
        evaluate_during_training=False,
        tensorboard=False,
    )
    print(f"trained {run.num_timesteps} steps in {run.wall_time:.1f} s")

    # 2. evaluate the saved agent (loaded back safely) and the model-based baseline
    agent = load_agent(run.out_dir)
    ppo = evaluate(agent, suite, name=f"PPO, {run.num_timesteps} steps")
    lqi = evaluate(LQIController(), suite, name="LQI on x_hat")
    print(ppo.table(), "", compare_table([lqi, ppo]), sep="\n")

    # 3. plot: every scenario's lower-disc speed, and one scenario in detail
    figures = [
        save_figure(plot_overview(ppo), out / "overview.png"),
        save_figure(plot_scenario(ppo.results[0], ppo.policy), out / "scenario.png"),
    ]
    print("wrote", *figures)
    return figures


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="Train, evaluate and plot a PPO agent.")
    parser.add_argument("--steps", type=int, default=4096, help="env steps (default: 4096)")
    parser.add_argument("--suite", default="smoke-v1", help="scenario suite (default: smoke-v1)")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/example-ppo"),
        help="output folder (default: results/example-ppo)",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    args = parser.parse_args()
    main(args.steps, args.out, args.suite, args.seed)
