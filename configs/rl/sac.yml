# SAC hyperparameters of a residual policy over the planner (learning/training.py,
# `crunner train --algo sac`). Layout of RL Baselines3 Zoo's hyperparams/sac.yml (see ppo.yml beside it).
# A block may set action_cost (w: the training reward less w |a|^2 per env step; default 0).

# Per tick (10 Hz control): the env ids' own residuals (landing).
CRunnerPush-v2: &tick
  n_envs: 2
  n_timesteps: 300000           # estimate: ~60 min wall on this 2-core machine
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

# One decision per gait step (a semi-MDP; see ppo.yml); the env ids' own residuals (landing, timing).
CRunnerFootstep-v0: &footstep
  n_envs: 2
  n_timesteps: 100000           # estimate: ~60 min wall on this 2-core machine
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
CRunnerFootstepSeesaw-v0: *footstep
CRunnerFootstep-v1: *footstep
CRunnerFootstepSeesaw-v1: *footstep
CRunnerFootstep-v2: *footstep
CRunnerFootstep-v3: *footstep
CRunnerFootstepSeesaw-v2: *footstep
CRunnerFootstepSeesaw-v3: *footstep
# The shipped policy's recipe (learning/data/residual, `crunner train` with no arguments): the
# balancer's CoM damping ratio alone, once per gait step, trained as push-eval tests: one push per
# episode (why: ppo.yml's block of this id), here 6 s episodes (the push 2 s + ~0.5 s in, the
# trial's 4 s after it) and impulses of +-12 - 28 N s, the band where mpc-timing's success falls
# from 1 to ~0.25, so that most episodes turn on what the policy does; 15k env steps in one env
# (~53 min on this machine with the held-out evaluations of 30 episodes every 2500 steps).
CRunnerFootstepPush-v0: &push
  <<: *footstep
  n_envs: 1
  n_timesteps: 15000
  env_kwargs:
    residuals: [damping]
    episode_s: 6.0
    pushes: {interval_s: 0.5, start_after_s: 2.0, impulse_min_Ns: 12.0, impulse_max_Ns: 28.0,
             duration_s: 0.1, max_pushes: 1}
CRunnerFootstepPush-v1: *push
CRunnerFootstepPush-v2: *push
CRunnerFootstepPush-v3: *push
