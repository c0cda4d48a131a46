# Inner loop of the C-Runner: balancer eq. (18)-(22), QP (20)-(21), contact eq. (6),
# SEA motor cascade eq. (30)-(31). Provenance as in robot.yaml:
#   [paper] Werner et al., sec. VI-VIII;  [tuned] chosen here, measured with `crunner stand`.

sea:                          # eq. (30) [paper] sec. VIII
  K_P: 66.83                  # [1/s] motor position loop
  K_VI: 25.92                 # [N m/rad] velocity loop, integral
  K_VP: 95.31                 # [N m s/rad] velocity loop, proportional
  speed_command_fraction: 0.95  # [tuned] velocity command clipped to this share of the drive's speed limit (eq. (7); the
                              # paper: 1.0): the loop regulates below the drive's cut-off instead of chattering on it

contact:                      # eq. (6) at the control level: the full foot [paper] sec. X
  cop_fraction: 1.0
  friction_fraction: 1.0
  f_min_N: 10.0               # [tuned] a balancing foot keeps this much load

balancer:
  com_stiffness: diagonal     # 'intrinsic': K_CoM of eq. (25)/(26) at the current posture, as the paper proposes
  com_stiffness_diag: [770.0, 8000.0, 800.0]   # [tuned] x ~ K_x,opt = m g / h (eq. 33-34); z, pitch within eq. (35)
  com_damping_ratio: 0.7      # [tuned] xi of the generalized-eigenvalue damping design on M_cart (eq. 29; the paper:
                              # 0.3, profile "paper"): +10 N s of push recovery (optimization/data/README.md)
  foot_stiffness_diag: [2000.0, 2000.0, 100.0]  # [tuned] swing foot, interaction mode
  foot_damping_diag: [60.0, 60.0, 2.0]          # [tuned]
  qp:
    wrench_weights: [1.0e-4, 1.0e-4, 1.0e-2]    # Q: 1/(100 N)^2 on forces, 1/(10 N m)^2 on moments
    fallback_task_weights: [1.0, 1.0, 100.0]    # S: CoM force error vs pitch moment error (1 N ~ 0.1 N m)
    fallback_regularization: 1.0e-6
