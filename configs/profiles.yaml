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
    liftoff_blend_fraction: 0.0     # the swing foot's target the primitive's from the lift-off on
    adjustment:
      max_m: 0.10                   # eq. (17)'s bound
    hold:
      band_m: 0.0                   # the double support as the primitive times it

v3:                           # the default of the CRunner*-v3 / CRunnerFootstep*-v1 envs (2026-12-24) and of the
  controller:                 # figures measured on them: the swing planned from the primitive alone
    balancer:
      com_damping_ratio: 0.7
    sea:
      speed_command_fraction: 0.95
  walking:
    anchor_blend_fraction: 1.0
    liftoff_blend_fraction: 0.0
    adjustment:
      max_m: 0.10
    hold:
      band_m: 0.0

v4:                           # the default of the CRunner*-v4 / CRunnerFootstep*-v2 envs (2026-12-24, night) and of
  walking:                    # the figures measured on them: the double support as the primitive times it
    hold:
      band_m: 0.0
