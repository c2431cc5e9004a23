"""PPO in plain PyTorch, CleanRL style, on the rotor's batched env (no Stable-Baselines3).

A Gaussian actor and a critic (two tanh MLPs), rollouts from
``gym.make_vec(..., vectorization_mode="vector_entry_point")`` with the registered
defaults (10 s episodes, random set-points, the set-point feed-forward), generalized
advantage estimation, the clipped surrogate objective and a value loss. Actions are
Gaussian samples clipped to the action box [-1, 1]; observations are used as the env
gives them.

The env restarts a finished sub-env on the *next* step (Gymnasium's NEXT_STEP autoreset):
that step's transition is left out of the loss, and a truncated episode bootstraps from
the value of its last observation. One iteration is one whole episode of every sub-env.

    python examples/cleanrl_ppo.py                  # one iteration: a smoke run, seconds
    python examples/cleanrl_ppo.py --steps 1000000  # a real run

Needs the [agents] extra (torch).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

import rotor_gym  # noqa: F401  (registers the envs)

ENV_ID = "RotorFrictionObservedIntegral-v0"  # SPR observer's estimate + set-point + integral
torch.distributions.Distribution.set_default_validate_args(False)  # no checks per step


def mlp(n_in: int, n_out: int, out_gain: float) -> nn.Sequential:
    """64-64 tanh MLP with CleanRL's orthogonal initialisation."""
    net = nn.Sequential(
        nn.Linear(n_in, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, n_out)
    )
    for layer, gain in zip(net[::2], (math.sqrt(2), math.sqrt(2), out_gain), strict=True):
        nn.init.orthogonal_(layer.weight, gain)
        nn.init.zeros_(layer.bias)
    return net


class Agent(nn.Module):
    """Actor (mean of a diagonal Gaussian, state-independent log std) and critic."""

    def __init__(self, n_obs: int, n_act: int, log_std_init: float) -> None:
        super().__init__()
        self.actor, self.critic = mlp(n_obs, n_act, 0.01), mlp(n_obs, 1, 1.0)
        self.log_std = nn.Parameter(torch.full((n_act,), log_std_init))

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)

    def act(self, obs: torch.Tensor, action: torch.Tensor | None = None) -> tuple[Any, ...]:
        """A sampled (or the given) action, its log-probability, entropy and the value."""
        dist = torch.distributions.Normal(self.actor(obs), self.log_std.exp())
        action = dist.sample() if action is None else action
        return action, dist.log_prob(action).sum(-1), dist.entropy().sum(-1), self.value(obs)


def episode_return(env: gym.vector.VectorEnv, policy: Callable, seed: int) -> tuple[float, int]:
    """Mean return of one episode of every sub-env under ``policy(obs)``, and its length."""
    obs, _ = env.reset(seed=seed)
    total, done, steps = np.zeros(env.num_envs), np.zeros(env.num_envs, bool), 0
    while not done.all():
        obs, reward, term, trunc, _ = env.step(policy(obs))
        total += np.where(done, 0.0, reward)
        done |= term | trunc
        steps += 1
    return float(total.mean()), steps


def train(
    env_id: str = ENV_ID,
    total_steps: int = 8_000,
    seed: int = 0,
    *,
    num_envs: int = 4,
    epochs: int = 10,
    minibatch: int = 250,
    lr: float = 3e-4,
    gamma: float = 0.99,
    gae_lambda: float = 0.95,
    clip: float = 0.2,
    vf_coef: float = 0.5,
    ent_coef: float = 0.0,
    max_grad_norm: float = 0.5,
    log_std_init: float = -0.5,
    env_kwargs: dict[str, Any] | None = None,
    verbose: bool = True,
) -> dict[str, Any]:
    """Train PPO for about ``total_steps`` env steps (whole iterations, at least one).

    ``env_kwargs`` go to ``gym.make_vec`` (default: the registered settings). Returns
    ``iteration_returns`` (the mean episode return of each iteration), ``stuck_return``
    (the rest policy, ``u = 0``, on the same set-points as the first iteration),
    ``zero_return`` (action 0: the set-point's feed-forward alone where the id acts
    around it), ``steps``, ``episode_steps`` and the trained ``agent``.
    """
    torch.manual_seed(seed)
    kwargs = dict(env_kwargs or {})
    env = gym.make_vec(
        env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )
    n_obs, n_act = env.single_observation_space.shape[0], env.single_action_space.shape[0]
    rest = np.zeros((num_envs, n_act), dtype=np.float32)
    zero_return, episode_steps = episode_return(env, lambda obs: rest, seed)
    raw = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                       **{**kwargs, "feedforward": False})  # fmt: skip
    stuck_return, _ = episode_return(raw, lambda obs: rest, seed)  # u = 0: the disc stays stuck
    raw.close()
    T = episode_steps + 1  # one episode per sub-env and iteration, plus the reset step
    iterations = max(1, math.ceil(total_steps / (T * num_envs)))
    agent = Agent(n_obs, n_act, log_std_init)
    opt = torch.optim.Adam(agent.parameters(), lr=lr, eps=1e-5)
    obs_b = torch.zeros((T, num_envs, n_obs))
    act_b = torch.zeros((T, num_envs, n_act))
    logp_b, val_b, rew_b, term_b, done_b, valid_b = (torch.zeros((T, num_envs)) for _ in range(6))
    obs, _ = env.reset(seed=seed)  # the rest policy's set-points again
    next_obs, next_valid = torch.as_tensor(obs), torch.ones(num_envs)
    running, history = np.zeros(num_envs), []
    for it in range(iterations):
        finished: list[float] = []
        for t in range(T):  # rollout
            obs_b[t], valid_b[t] = next_obs, next_valid
            with torch.no_grad():
                action, logp_b[t], _, val_b[t] = agent.act(next_obs)
            act_b[t] = action
            obs, reward, term, trunc, _ = env.step(action.clamp(-1.0, 1.0).numpy())
            done = term | trunc
            rew_b[t], term_b[t], done_b[t] = (
                torch.as_tensor(a, dtype=torch.float32) for a in (reward, term, done)
            )
            running += reward * next_valid.numpy()
            finished += [float(running[i]) for i in np.flatnonzero(done)]
            running[done] = 0.0
            next_obs = torch.as_tensor(obs)
            next_valid = torch.as_tensor(~done, dtype=torch.float32)  # next step: a reset?
        with torch.no_grad():  # GAE: A_t = delta_t + gamma lambda A_{t+1} within an episode
            adv, last = torch.zeros_like(rew_b), torch.zeros(num_envs)
            next_value = agent.value(next_obs)
            for t in reversed(range(T)):
                # after a truncation, obs[t + 1] is the episode's last observation
                v_next = next_value if t == T - 1 else val_b[t + 1]
                delta = rew_b[t] + gamma * v_next * (1.0 - term_b[t]) - val_b[t]
                last = (delta + gamma * gae_lambda * (1.0 - done_b[t]) * last) * valid_b[t]
                adv[t] = last
            ret = adv + val_b
        keep = torch.nonzero(valid_b.flatten()).squeeze(1)  # reset steps left out
        o, a, lp = obs_b.flatten(0, 1), act_b.flatten(0, 1), logp_b.flatten()
        A, R = adv.flatten(), ret.flatten()
        for _ in range(epochs):
            perm = keep[torch.randperm(len(keep))]
            for mb in perm.split(minibatch):
                _, logp, entropy, value = agent.act(o[mb], a[mb])
                ratio = (logp - lp[mb]).exp()
                adv_mb = (A[mb] - A[mb].mean()) / (A[mb].std() + 1e-8)
                pg_loss = torch.max(
                    -adv_mb * ratio, -adv_mb * ratio.clamp(1 - clip, 1 + clip)
                ).mean()
                v_loss = 0.5 * ((value - R[mb]) ** 2).mean()
                loss = pg_loss + vf_coef * v_loss - ent_coef * entropy.mean()
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), max_grad_norm)
                opt.step()
        history.append(float(np.mean(finished)) if finished else float("nan"))
        if verbose:
            print(
                f"iteration {it + 1}/{iterations}: mean episode return {history[-1]:.1f} "
                f"(rest policy: {stuck_return:.1f}, action 0: {zero_return:.1f})",
                flush=True,
            )
    env.close()
    return {
        "iteration_returns": history,
        "stuck_return": stuck_return,
        "zero_return": zero_return,
        "steps": iterations * T * num_envs,
        "episode_steps": episode_steps,
        "agent": agent,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="CleanRL-style PPO on the rotor env.")
    parser.add_argument("--steps", type=int, default=8_000, help="env steps (default: 8000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("--num-envs", type=int, default=4, help="sub-envs (default: 4)")
    parser.add_argument("--env", default=ENV_ID, help=f"policy env id (default: {ENV_ID})")
    parser.add_argument(
        "--horizon",
        type=float,
        default=None,
        help="episode length in seconds (default: the registered 10 s)",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)  # small networks: one thread is the fastest on a CPU
    kwargs = {} if args.horizon is None else {"horizon": args.horizon}
    out = train(args.env, args.steps, args.seed, num_envs=args.num_envs, env_kwargs=kwargs)
    print(
        f"{out['steps']} steps: last iteration {out['iteration_returns'][-1]:.1f}, "
        f"rest policy {out['stuck_return']:.1f}"
    )
