# SAC hyperparameters of the step-placement residual (learning/residual.py, `crunner train --algo sac`).
# Layout of RL Baselines3 Zoo's hyperparams/sac.yml (see ppo.yml beside it).
CRunnerPush-v0: &residual
  n_envs: 2
  n_timesteps: 300000           # [estimate] ~60 min wall on this 2-core machine
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 3.0e-4
  buffer_size: 300000
  learning_starts: 2000         # env steps of uniform random actions before the first update
  batch_size: 256
  tau: 0.005
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: {net_arch: [64, 64]}
CRunner-v0: *residual
# One decision per gait step (CRunnerStep*-v1, a semi-MDP; see ppo.yml).
CRunnerStep-v1: &step
  n_envs: 2
  n_timesteps: 100000           # [estimate] ~60 min wall on this 2-core machine
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 3.0e-4
  buffer_size: 100000
  learning_starts: 500          # env steps (~20 episodes) of uniform random actions before the first update
  batch_size: 256
  tau: 0.005
  gamma: 0.8                    # per gait step: a ~5-step (~4 s) horizon
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: {net_arch: [64, 64]}
# Trained as push-eval tests: one push per episode (why: ppo.yml's block of this id), here 6 s
# episodes (the push 2 s + ~0.5 s in, the trial's 4 s after it) and impulses of +-12 - 28 N s, the band
# where mpc-timing's success falls from 1 to ~0.25 (push-eval on the 2026-12-20 2-D library: 0.75 at
# 15, 0.25 at 25 N s), so that most episodes turn on what the policy does
CRunnerStepPush-v1: &step_push
  <<: *step
  env_kwargs:
    episode_s: 6.0
    pushes: {interval_s: 0.5, start_after_s: 2.0, impulse_min_Ns: 12.0, impulse_max_Ns: 28.0,
             duration_s: 0.1, max_pushes: 1}
# The same with the balancer's CoM damping in the decision (crunner_gym/envs/walk_step_v2.py)
CRunnerStep-v2: *step
CRunnerStepPush-v2: *step_push
