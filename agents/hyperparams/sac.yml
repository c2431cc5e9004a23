# SAC hyperparameters for RotorFriction-v0, keyed by env variant (RL Zoo layout).
# See ppo.yml for the keys handled by agents.training.
RotorFriction-v0-observer: &observer
  n_timesteps: 50000
  policy: MlpPolicy
  n_envs: 1
  learning_rate: 0.001
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  tau: 0.02
  gamma: 0.99
  train_freq: 8
  gradient_steps: 8
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]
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
  eval_freq: 25000
  checkpoint_freq: 10000
  eval_suite: smoke-v1

RotorFriction-v0-framestack:
  <<: *observer
  n_frames: 16

RotorFriction-v0-state:
  <<: *observer

RotorFriction-v0-observer-integral:
  <<: *observer
