# Online walking: pattern generator, step planner, swing-foot adjustment (paper sec. IV-V, VIII).
# Provenance: [paper] Werner et al.;  [tuned] chosen here, measured with `crunner walk`.
target_speed_mps: 0.175       # [paper] experiment 1 (18 m at 0.175 m/s); Fig. 7 shows 0.31 m/s
step_planner: mpc             # mpc: eq. (15)-(16) at touchdown + eq. (17); heuristic: eq. (17) only; none: nominal steps;
                              # mpc-timing: the next step's length and duration together (a 2-D library)
start_step_length_m: 0.0      # walking starts from rest on the in-place primitive
max_step_change_m: 0.05       # [tuned] heuristic/none: step length approaches the nominal by this per step
anchor_blend_fraction: 1.0    # (0, 1]: the reference's x moves from the planned to the landed foothold over
                              # this fraction of the single support (1: with eq. (14)'s blend)
liftoff_blend_fraction: 0.5   # [tuned] [0, 1]: the swing foot's target starts at its measured pose at the lift-off and
                              # joins the primitive's over this fraction of the single support (0: the primitive's at
                              # once; profiles paper, v3): with the 0.2 m bound below, +5 N s forward for the planners
                              # (optimization/data/README.md, the fourth round)
adjustment:                   # eq. (17): swing-foot landing shifted by b0 dx_CoM + b1 dx_CoM-dot
  b0: 0.5                     # [tuned] [m/m]
  b1: 0.3                     # [tuned] [s] ~ sqrt(h / g), the capture-point time constant
  max_m: 0.20                 # [tuned] bound on the shift (profiles paper, v3: 0.10)
reach:                        # a foot planned down that feels no contact reaches lower (unmodelled step down)
  speed_mps: 0.3              # [tuned]
  max_m: 0.12                 # [tuned] more than the see-saw's 0.10 m
hold:                         # the double support held while the robot lags its reference (the pattern's clock slowed;
                              # crunner_gym.gait.walker.Hold); band_m 0: off (profiles paper, v3, v4)
  band_m: 0.03                # [tuned] capture-point lag over the dead band that stops the clock [m]
  dead_band_m: 0.03           # [tuned] lag ignored [m]: undisturbed walking never holds
fall:                         # the one fall criterion (rollouts, envs, every command)
  base_height_min_m: 0.55     # [tuned] hip axis below this: fallen (standing ~0.8 m, walking 0.75-0.8 m)
