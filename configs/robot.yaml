# DLR C-Runner, planar SEA biped. Every number carries its provenance:
#   [paper]    Werner et al., "Optimal and Robust Walking using Intrinsic Properties
#              of a Series-Elastic Robot", sec. VIII (../shared/paper/)
#   [fit]      fitted to the paper's K_CoM, eq. (32) (../shared/ROBOT-ESTIMATE.md)
#   [estimate] engineering estimate, no effect on eq. (32)
# Signs: hinges about +y; hip + = extension, knee + = flexion, ankle + = toe down.

actuators:
  stiffness_Nm_per_rad: {hip: 451.0, knee: 560.0, ankle: 423.0}   # [paper]
  motor_inertia_kgm2: 1.62          # [paper] projected motor inertia B, all joints
  motor_torque_max_Nm: 400.0        # [paper] max instantaneous motor torque
  motor_speed_max_rad_s: 5.2        # [paper] max motor velocity
  link_torque_max_Nm: 200.0         # [paper] admissible link-side torque
  damper_Nms_per_rad: {hip: 0.0, knee: 0.0, ankle: 0.0}  # parallel damper, ref. [19]; off as on the robot
  rotor_mass_kg: 0.001              # [numerical] rotor body needs a mass; inertia is the armature B

electrical:                         # [estimate] ../shared/ROBOT-ESTIMATE.md, "Electric power"
  motor_constant_Nm_per_sqrtW: 8.77 # k_m^2 = stall torque / no-load speed = 400 / 5.2 = 76.9 N^2 m^2 / W
  electronics_power_W: 0.0          # unknown; the paper excludes sensing and computation
  regeneration: false               # a shared DC bus, but no energy returned to the supply

trunk:
  mass_kg: 43.6                     # [fit] includes hip drives and electronics
  com_above_hip_m: 0.25             # [fit]
  com_forward_m: 0.02               # [fit]
  inertia_kgm2: 1.2                 # [estimate] box 0.3 x 0.5 m
  length_m: 0.55                    # [estimate] collision/visual extent above the hip

thigh:
  length_m: 0.41                    # [fit] human proportion 0.245 H
  mass_kg: 7.0                      # [fit] includes knee drive
  com_below_joint_m: 0.22           # [fit]
  inertia_kgm2: 0.10                # [estimate] rod

shank:
  length_m: 0.40                    # [fit]
  mass_kg: 3.5                      # [fit] includes ankle drive
  com_below_joint_m: 0.20           # [fit]
  inertia_kgm2: 0.05                # [estimate] rod

foot:
  mass_kg: 1.2                      # [fit]
  ankle_height_m: 0.08              # [estimate]
  length_m: 0.24                    # [estimate]
  heel_to_ankle_m: 0.06             # [estimate]
  com_forward_m: 0.05               # [estimate]
  com_above_sole_m: 0.04            # [estimate]
  inertia_kgm2: 0.006               # [estimate] box
  friction: 0.8                     # [estimate] rubber sole on floor

joint_limits_rad:                   # [estimate] human-like range of motion
  hip: {lower: -1.8, upper: 0.7}
  knee: {lower: 0.0, upper: 2.3}
  ankle: {lower: -0.8, upper: 0.8}

simulation:
  timestep_s: 0.001                 # 1 kHz, the control rate of the inner loop
  integrator: Euler                 # semi-implicit; tendon spring/damper stay explicit (exact two-mass SEA)
  leg_spacing_m: 0.12               # [visual] planar robot: lateral leg offset only for display
