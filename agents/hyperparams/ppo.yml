# PPO hyperparameters in the RL-Baselines3-Zoo layout: one entry per registered policy env
# (agents.envs.POLICY_ENVS), read as they are by
#   python -m rl_zoo3.train --algo ppo --env RotorFrictionObservedIntegral-v0 \
#       --gym-packages rotor_gym -conf agents/hyperparams/ppo.yml
# and by agents.training (scripts/train.py) through agents.zoo.load_hyperparams.
# env_kwargs go to gym.make(<id>, ...) (agents.envs.policy_env): the plant's (horizon,
# reward_width, ...) and the policy env's: randomize (set-point range and probability of
# the paper's start x(0) = 0), shaping (weight of the training-only dense term
# -|x3 - omega_ref|/speed, agents.envs.TrackingShaping), n_frames, observer_kwargs.
# RL-Zoo builds its evaluation env (--eval-freq, --optimize) from --eval-env-kwargs only,
# else from the id's defaults (shaping included): pass the entry's env_kwargs with
# shaping 0, agents.zoo.zoo_eval_env_args("ppo", <id>) (docs/agents.md). RL-Zoo reads no
# eval_env_kwargs key from this file (it would reach PPO() and fail).
RotorFrictionObservedTracking-v0: &observer
  n_timesteps: 500000
  policy: MlpPolicy
  n_envs: 4
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  # a 5 s horizon: the stick-slip mode's period is 4.2 s (docs/agents.md); with 0.99
  # (1 s) the value cannot credit its damping and the policy drifts to full voltage
  gamma: 0.998
  gae_lambda: 0.98
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5, activation_fn=nn.Tanh)"
  env_kwargs: &env
    horizon: 10.0
    reward_width: 0.5
    # half the episodes from the paper's rest, a quarter at the set-point's slip
    # equilibrium (moving starts: the feedback matters from the first step), a quarter
    # from the plant's random pre-twisted rest (docs/agents.md)
    randomize: {low: 1.5, high: 6.5, p_rest: 0.5, p_slip: 0.25}
    shaping: 1.0

RotorFrictionFrameStack-v0:
  <<: *observer
  env_kwargs:
    <<: *env
    n_frames: 16

RotorFrictionState-v0:
  <<: *observer

# observer features + the integral of the estimated speed error (agents.envs.
# IntegralErrorFeature). Its training reward is sharper than the observer entry's: with
# reward_width 0.5 the Gaussian is flat within ~0.05 rad/s of the set-point, so a small
# offset costs almost nothing (measured on default-v1, same seed, 1M steps: mean RMS
# 0.0310 with width 0.5, 0.0226 with 0.15, 0.0212 with 0.05). Evaluation always uses the
# scenario's own reward. The learning rate falls linearly to 0 over the budget (RL-Zoo's
# lin_<x>): with it all of seeds 0-4 reach parity; with a constant 3e-4, seed 0 plateaus
# at 1.08-1.3 x the LQI (docs/agents.md, training to parity). The shipped agent
# (agents/pretrained/ppo-observer-integral) records its own configuration in agent.json.
RotorFrictionObservedIntegral-v0: &integral
  <<: *observer
  n_timesteps: 1500000
  learning_rate: lin_3e-4
  env_kwargs:
    <<: *env
    reward_width: 0.15

# the same task with the LQI's anti-windup (the integral holds only while the voltage
# saturates), with the integral entry's configuration
RotorFrictionObservedCondIntegral-v0:
  <<: *integral

# the conditional-integration features plus the estimated disc torques (d_u, d_l) of the
# encoder observer (agents.envs.ids.TORQUE_ESTIMATOR unless observer_kwargs names one)
RotorFrictionObservedTorqueIntegral-v0:
  <<: *integral

# the torque entry's features; the action corrects the LQI's (agents.envs.residual), so
# the policy starts at the baseline: a smaller learning rate, exploration noise of std
# 0.018 u_max (with 0.08 one run of two lost a corner plant of mismatch-v1,
# docs/agents.md), and a sharper Gaussian (0.05), whose slope is where the LQI's errors
# are (0.01-0.1 rad/s under noise torques). Train it with --no-stop: the parity stop
# scores precision on undisturbed plants against the LQI with the default weights, where
# the heavier weights of this LQI are behind on 2000-count encoders.
RotorFrictionObservedResidual-v0:
  <<: *integral
  learning_rate: lin_1e-4
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-4.0, activation_fn=nn.Tanh)"
  env_kwargs:
    <<: *env
    reward_width: 0.05

# Read by agents.training only (RL-Zoo reads just the entry of the env it trains):
# periodic harness evaluation on a scenario suite, and crash-safe checkpoints (env steps).
agents.training:
  eval_freq: 100000
  checkpoint_freq: 50000
  eval_suite: smoke-v1
  # stop at the first quick evaluation at parity with the LQI (agents.parity): stick-slip
  # free on every scenario of parity-v1 and mean RMS <= parity_ratio x the LQI's there
  parity_suite: parity-v1
  parity_ratio: 1.05
  parity_freq: 50000
