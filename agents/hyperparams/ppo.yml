# PPO hyperparameters for RotorFriction-v0, keyed by env variant (RL Zoo layout).
# Keys understood by agents.training (everything else goes to the PPO constructor):
#   n_timesteps, n_envs, policy, env_kwargs (gym.make), randomize (set-point range and
#   probability of the paper's start x(0) = 0), n_frames (framestack only),
#   eval_freq / checkpoint_freq (in env steps), eval_suite, shaping (weight of the
#   training-only dense term -|x3 - omega_ref|/speed, see agents.envs.TrackingShaping).
# policy_kwargs: net_arch, log_std_init, ortho_init, activation_fn (name in torch.nn).
RotorFriction-v0-observer: &observer
  n_timesteps: 500000
  policy: MlpPolicy
  n_envs: 4
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -0.5
    activation_fn: Tanh
  env_kwargs:
    horizon: 10.0
    reward_width: 0.5
  randomize:
    low: 1.5
    high: 6.5
    p_rest: 0.5
  shaping: 1.0
  observer_kwargs:
    substeps: 2   # training only: 4x faster observer, estimate within ~2e-5 of substeps=10
  eval_freq: 100000
  checkpoint_freq: 50000
  eval_suite: smoke-v1

RotorFriction-v0-framestack:
  <<: *observer
  n_frames: 16

RotorFriction-v0-state:
  <<: *observer

# observer features + the integral of the estimated speed error (agents.envs.
# IntegralErrorFeature), with a sharper training reward than the observer entry's: with
# reward_width 0.5 the Gaussian is flat within ~0.05 rad/s of the set-point, so a small
# offset costs almost nothing (measured on default-v1, same seed, 1M steps: mean RMS
# 0.0310 with width 0.5, 0.0226 with 0.15, 0.0212 with 0.05). Evaluation always uses the
# scenario's own reward. The shipped agent (agents/pretrained/ppo-observer-integral) is
# best/ of this entry at seed 0: 1M steps, then --resume -n 1500000; best at 1.1M steps.
RotorFriction-v0-observer-integral:
  <<: *observer
  n_timesteps: 1500000
  env_kwargs:
    horizon: 10.0
    reward_width: 0.15
