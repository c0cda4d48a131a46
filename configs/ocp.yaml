# Walking OCP of the cyclic primitives (paper sec. IV and VIII), optimization/ocp.py.
timing:
  ssp_s: 0.6                  # [paper] single support
  dsp_s: 0.2                  # [paper] double support
spline:
  knot_interval_s: 0.05       # base and swing-foot B-spline knots; must divide ssp_s and the step
  degree: 5                   # >= 5: q in C^4, so tau-ddot and the motor torque (eq. (10)) are continuous
  alpha_intervals: 6          # load-sharing weight alpha(t) of eq. (9) on the double support
  alpha_degree: 3             # >= 3: alpha-ddot continuous
grid:
  solve_dt_s: 0.005           # constraints and cost (trapezoid) evaluated every solve_dt_s
  check_refinement: 10        # the fine re-check runs on a grid this many times finer
  check_tol: 1.0e-6           # fine-grid violation accepted, in each constraint's unit (N, N m, rad, rad/s, m)
margins:
  cop_fraction: 0.6           # [paper] only 60 % of the CoP range
  friction_fraction: 0.8      # [estimate] planning friction cone 80 % of the foot's mu
  motor_speed_fraction: 0.6   # [paper] only 60 % of the motor speed limit
  link_torque_fraction: 0.95  # [estimate] share of the link-torque limit the plan may use (1.0 = the paper's
                              # bound): the upright gait tracked its 196 N m knee plan with 201.5 N m peaks
  solve_backoff: 0.98         # the solve uses this fraction of every bound, so the fine grid stays inside
  backoff_retries: 3          # fine-grid violation: re-solve with a wider margin (0.97, 0.955, 0.9325)
  backoff_growth: 1.5         # each re-solve multiplies the margin 1 - backoff by this (doubling cost the
                              # 0.175 m entry 5 % against its 0.98 neighbours)
swing:
  clearance_m: 0.02           # [paper] lift the swing foot by at least 20 mm during the swing
  clearance_window: [0.15, 0.85]   # part of the single support (fractions) that counts as the swing
knee_min_rad: 0.1             # knee flexion kept off the stretched-leg singularity of the leg IK
guess:
  hip_height_m: 0.80
  hip_ahead_m: 0.03           # hip ahead of the stance ankle at mid step
  pitch_rad: 0.05
  lift_m: 0.05
ipopt:
  max_iter: 400
  tol: 1.0e-7
  max_wall_time_s: 1200.0     # 300 s ran out on two shared cores (a feasible solve reported infeasible)
  print_level: 0
  hessian_approximation: exact   # or limited-memory (L-BFGS: quicker to build, more iterations)
cost_scale: 1.0e-4            # IPOPT sees cost_scale * Gamma (eq. (5), [N^2 m^2 s])
shaping:                      # optional posture/energy shaping beyond the paper; 0 = off everywhere,
                              # which is the paper's OCP (and what libraries without this block used)
  pitch_max_rad: 0.1745       # > 0: |trunk pitch - pitch_center_rad| <= this all step; 0.1745 = 10 deg, the
                              # shipped gait (optimization/data/variants/README.md)
  pitch_center_rad: 0.0       # centre of the pitch band (+ = leaning forward, 0 = upright)
  com_z_range_m: 0.0          # > 0: CoM height within +-this/2 of its step mean (vertical excursion <= this)
  normal_force_max_bw: 0.0    # > 0 (>= 1): f_z,r + f_z,l <= this * m g
  normal_force_min_bw: 0.0    # > 0 (< 1): f_z,r + f_z,l >= this * m g (the stance foot never unloaded)
  link_work_weight: 0.0       # > 0: cost = Gamma + this * positive link work [N^2 m^2 s / J]
  link_work_smoothing_W: 1.0  # smoothing of max(P, 0) in that term [W]
