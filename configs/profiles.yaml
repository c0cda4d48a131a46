# Named configurations of the walking system (crunner_gym/profiles.py): changes to
# controller.yaml and walking.yaml under a name. "default" (reserved) is the files as they are.
# Select one with WalkingSystem(profile=...), gym.make(..., profile=...) or a command's --profile.

paper:                        # the paper's inner loop, as this benchmark's first releases walked it
  controller:                 # (the CRunner-v2 / CRunnerFootstep*-v0 envs and the figures measured on them)
    balancer:
      com_damping_ratio: 0.3  # [paper] xi of eq. (29)
    sea:
      speed_command_fraction: 1.0   # [paper] eq. (30)'s velocity command clipped at the drive's limit
  walking:
    anchor_blend_fraction: 1.0      # the reference re-anchored with eq. (14)'s blend over the single support
    adjustment:
      max_m: 0.10                   # eq. (17)'s bound
