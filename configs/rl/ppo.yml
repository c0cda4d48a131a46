# PPO hyperparameters of the step-placement residual (learning/residual.py, `crunner train --algo ppo`).
# Layout of RL Baselines3 Zoo's hyperparams/ppo.yml: one block per env id; n_envs, n_timesteps,
# policy and normalize as in the Zoo, every other key a keyword of stable_baselines3.PPO.
# Unlike the Zoo, policy_kwargs and normalize are YAML mappings, not Python strings to eval.
CRunnerPush-v0: &residual
  n_envs: 2                     # a SubprocVecEnv: one process per core of this 2-core machine
  n_timesteps: 300000           # [estimate] ~60 min wall at ~85 env steps/s per env, 2 envs
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}   # VecNormalize; the statistics ship with the policy
  learning_rate: 3.0e-4
  n_steps: 512                  # per env: one rollout is n_steps * n_envs env steps
  batch_size: 128
  n_epochs: 5
  gamma: 0.98                   # 10 Hz control: a ~5 s horizon, longer than a push recovery
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  # std e^-3 = 0.05 -> 5 mm at max_residual_m 0.1: landing noise of 3.7 cm (e^-1) felled the
  # MPC walker within 1.5-6 s on every seed tried (round 1)
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}
CRunner-v0: *residual
