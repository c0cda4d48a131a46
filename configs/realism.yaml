# Non-idealities of the real C-Runner that the default benchmark leaves out, as named profiles
# (crunner_gym/robot/realism.py; `crunner walk|rigid-compare|push-eval --realism PROFILE`,
# gym.make("CRunner-v5", realism=PROFILE)). A block a profile leaves out is off; every value 0
# (drive_efficiency 1) is off. Torques, rotor speeds and angles are link-side referred, as in
# configs/robot.yaml.
# Provenance:
#   [paper]    Werner et al., "Optimal and Robust Walking using Intrinsic Properties of a
#              Series-Elastic Robot" (../shared/paper/)
#   [estimate] engineering estimate, no measured value of the C-Runner published; the reasoning
#              is given beside it
profiles:
  ideal: {}                         # everything off: the default benchmark (today's results exactly)

  realistic:
    motor_friction:                 # on each rotor: tau_f = -(coulomb sign(theta-dot) + viscous theta-dot)
      # [paper] sec. VII: the motor position loop is there "to remove especially the effects of
      # the motor side friction", and the mechanical CoT of 1.21 includes motor friction; no value given
      coulomb_Nm: 5.0               # [estimate] 1.25 % of the 400 N m peak motor torque: a geared
                                    # drive's no-load breakaway torque, 2-4 % of its ~150 N m rated torque
      viscous_Nms_per_rad: 2.5      # [estimate] ~13 N m at the 5.2 rad/s speed limit (gear and bearing
                                    # losses growing with speed, ~8 % of rated torque at top speed)
    torque_sensing:                 # error of the measured spring torque K (theta - q), per joint
      noise_std_Nm: 0.5             # [estimate] white per 1 kHz sample: 0.25 % of the 200 N m link torque range
      bias_Nm: 1.0                  # [estimate] calibration offset of the spring's zero, same on every joint
    encoders:                       # position readings quantized to the nearest multiple (a staircase)
      link_resolution_rad: 0.000383 # [estimate] 14-bit absolute link encoder, 2 pi / 2^14
      motor_resolution_rad: 0.0000959 # [estimate] 16 bit link-side referred (a motor encoder behind the gear is finer)
    latency:
      ticks: 2                      # [estimate] 1 kHz: sensor read, bus and drive update, 2 ms in all
    torque_lag:
      time_constant_s: 0.001        # [estimate] current loop and drive filter, ~160 Hz torque bandwidth
    base_estimate:                  # noise on the base state the controller reads (std per component)
      # [paper] Fig. 7: "the measured foot positions are distorted by sensor noise in the base coordinates"
      position_std_m: 0.002         # [estimate] kinematic/IMU fusion, x and z
      pitch_std_rad: 0.002          # [estimate] IMU attitude, ~0.1 deg
      velocity_std_mps: 0.02        # [estimate] x and z
      pitch_rate_std_rad_s: 0.01    # [estimate] gyro noise
      correlation_time_s: 0.02      # [estimate] an estimator's output (IMU + leg kinematics, ~8 Hz bandwidth),
                                    # not white: 0 would draw fresh noise every 1 ms tick
    power_electronics:              # losses between the supply and the motors (electric CoT only)
      # [paper] sec. VIII-A: the electric CoT of 3.16 accounts "for losses in the power electronics"
      # and excludes sensing and computation; no loss figures given
      drive_efficiency: 0.9         # [estimate] inverter efficiency at partial load: loss (1/eta - 1) |P_el,j|
      standby_W_per_drive: 5.0      # [estimate] gate drivers, current sensing, logic of one drive
