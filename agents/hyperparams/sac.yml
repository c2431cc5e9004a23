# SAC hyperparameters in the RL-Baselines3-Zoo layout (see ppo.yml for the keys and for
# RL-Zoo's evaluation env: --eval-env-kwargs, agents.zoo.zoo_eval_env_args("sac", <id>)).
# Not yet shown to reach parity (docs/agents.md, "SAC"): the budget is an upper bound,
# training stops at parity with the LQI (agents.training: parity_*). 16 batched envs with
# 2 gradient steps per 16 env steps: about 10 x the env steps per second of one env with
# one gradient step per step (680 against 85 steps/s, two runs sharing the 2 cores), and
# on the integral task closer to the LQI (best 1.5 x on default-v1 in 700k steps). gamma
# 0.998 for the same reason as PPO's: a 5 s horizon against the 4.2 s stick-slip mode.
RotorFrictionObservedTracking-v0: &observer
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 16
  learning_rate: 0.001
  buffer_size: 1000000
  learning_starts: 10000
  batch_size: 256
  tau: 0.02
  gamma: 0.998
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[64, 64])"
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

RotorFrictionObservedIntegral-v0: &integral
  <<: *observer
  env_kwargs:
    <<: *env
    reward_width: 0.15

RotorFrictionObservedCondIntegral-v0:
  <<: *integral

# the conditional-integration features plus the estimated disc torques (d_u, d_l) of the
# encoder observer (agents.envs.ids.TORQUE_ESTIMATOR unless observer_kwargs names one)
RotorFrictionObservedTorqueIntegral-v0:
  <<: *integral

# the action corrects the LQI's (agents.envs.residual); the Gaussian as ppo.yml's entry
RotorFrictionObservedResidual-v0:
  <<: *integral
  env_kwargs:
    <<: *env
    reward_width: 0.05

agents.training:
  eval_freq: 100000
  checkpoint_freq: 100000
  eval_suite: smoke-v1
  parity_suite: parity-v1
  parity_ratio: 1.05
  parity_freq: 50000
