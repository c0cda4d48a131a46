# ppo_gated.yml pushed when push-eval pushes (steps 5 - 6 of the walk, 4 - 5.6 s): one push of
# +-10 - 40 N s 4 s + an exponential gap of mean 0.8 s in, 10 s episodes; ppo_gated.yml's 2 s + 0.5 s
# pushes meet the walk still accelerating from rest (its CoM velocity error -0.09 - -0.03 m/s at 1.6 - 2.4 s)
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
    residual_gate_mps: 0.25
    episode_s: 10.0
    pushes: {interval_s: 0.8, start_after_s: 4.0, impulse_min_Ns: 10.0, impulse_max_Ns: 40.0,
             duration_s: 0.1, max_pushes: 1}
