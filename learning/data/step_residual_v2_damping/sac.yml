# SAC on CRunnerStepPush-v2 with the landing and timing residuals scaled to 1e-6 m / 1e-6 s:
# the decision is the CoM damping ratio alone (the experiment of 2026-12-22)
CRunnerStepPush-v2:
  n_envs: 2
  n_timesteps: 100000
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: false
  learning_rate: 0.0003
  buffer_size: 100000
  learning_starts: 500
  batch_size: 256
  tau: 0.005
  gamma: 0.8
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs:
    net_arch:
    - 64
    - 64
  env_kwargs:
    episode_s: 6.0
    pushes:
      interval_s: 0.5
      start_after_s: 2.0
      impulse_min_Ns: 12.0
      impulse_max_Ns: 28.0
      duration_s: 0.1
      max_pushes: 1
    max_residual_m: 1.0e-06
    max_timing_residual_s: 1.0e-06
