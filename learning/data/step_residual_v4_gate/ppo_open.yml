# PPO on the MPC over the 1-D library (the protocol's best controller): landing + CoM damping
# (the 1-D library has one duration: a timing residual would be a dead dimension), 8 s episodes
# with one push of +-10 - 40 N s (what the MPC holds, <= 25 N s, and its boundary above)
CRunnerFootstepPush-v3:
  n_envs: 1
  n_timesteps: 16000
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 3.0e-4
  n_steps: 512
  batch_size: 64
  n_epochs: 10
  gamma: 0.8
  gae_lambda: 0.9
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}
  env_kwargs:
    step_planner: mpc
    library: optimization/data/primitives.npz
    residuals: [landing, damping]
    episode_s: 8.0
    pushes: {interval_s: 0.5, start_after_s: 2.0, impulse_min_Ns: 10.0, impulse_max_Ns: 40.0,
             duration_s: 0.1, max_pushes: 1}
