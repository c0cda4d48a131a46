# PPO hyperparameters of a residual policy over the planner (learning/training.py,
# `crunner train --algo ppo`). Layout of RL Baselines3 Zoo's hyperparams/ppo.yml: one block per
# env id; n_envs, n_timesteps, policy, normalize and env_kwargs (gym.make keywords of the
# training and held-out envs) as in the Zoo, action_cost (w: the training reward less w |a|^2 per
# env step, learning.training.ActionCost; default 0), every other key a keyword of stable_baselines3.PPO.
# Unlike the Zoo, policy_kwargs and normalize are YAML mappings, not Python strings to eval,
# env_kwargs.pushes a mapping of crunner_gym.pushes.RandomPushes fields and env_kwargs.residuals
# a list of the env's residuals ("landing", "timing", "damping").

# Per tick (10 Hz control): the env ids' own residuals (landing).
CRunnerPush-v2: &tick
  n_envs: 2                     # a SubprocVecEnv: one process per core of this 2-core machine
  n_timesteps: 300000           # estimate: ~60 min wall at ~85 env steps/s per env, 2 envs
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
  # MPC walker within 1.5-6 s on every seed tried (learning/data/README.md)
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}
CRunner-v2: *tick
CRunnerSeesaw-v2: *tick
CRunner-v3: *tick              # the successors (configs/profiles.yaml's v3 and default): the same hyperparameters
CRunnerPush-v3: *tick
CRunnerSeesaw-v3: *tick
CRunner-v4: *tick
CRunner-v5: *tick
CRunnerPush-v4: *tick
CRunnerPush-v5: *tick
CRunnerSeesaw-v4: *tick
CRunnerSeesaw-v5: *tick

# One decision per gait step (a semi-MDP): an env step is one gait step of ~0.6 - 1.07 s (or
# the rest of one after a push), ~25 per 20 s episode; the env ids' own residuals (landing, timing).
CRunnerFootstep-v0: &footstep
  n_envs: 2
  n_timesteps: 100000           # estimate: ~60 min wall at ~15 env steps/s per env, 2 envs
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 3.0e-4
  n_steps: 256                  # per env: ~10 episodes; one rollout is 512 env steps with 2 envs
  batch_size: 64
  n_epochs: 10
  gamma: 0.8                    # per gait step: a ~5-step (~4 s) horizon, the span of a push recovery
  gae_lambda: 0.9
  clip_range: 0.2
  ent_coef: 0.0
  # std e^-1.5 = 0.22 -> 2.2 cm of landing and 22 ms of single support per step, once per
  # step (not every 0.1 s as the per-tick envs' noise, which felled the walker at 3.7 cm)
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}
CRunnerFootstepSeesaw-v0: *footstep
CRunnerFootstep-v1: *footstep
CRunnerFootstepSeesaw-v1: *footstep
CRunnerFootstep-v2: *footstep
CRunnerFootstep-v3: *footstep
CRunnerFootstepSeesaw-v2: *footstep
CRunnerFootstepSeesaw-v3: *footstep
# Trained as push-eval tests (a trial: one 0.1 s push, not fallen 4 s later): 8 s episodes with
# one push 2 - ~4 s in (2 s + an exponential gap of mean 0.5 s: a random gait phase; 2 % after
# 3.9 s), +-10 - 35 N s, straddling what the planners recover alone (~10-15 N s forward, ~15-20
# N s backward). The env id's own 20 s with a push every ~3 s (5 - 30 N s) felled the planner in
# 8 of 10 episodes and its fall penalty swamped the return: no learning in 20k steps.
CRunnerFootstepPush-v0: &push
  <<: *footstep
  env_kwargs:
    episode_s: 8.0
    pushes: {interval_s: 0.5, start_after_s: 2.0, impulse_min_Ns: 10.0, impulse_max_Ns: 35.0,
             duration_s: 0.1, max_pushes: 1}
CRunnerFootstepPush-v1: *push
CRunnerFootstepPush-v2: *push
CRunnerFootstepPush-v3: *push
