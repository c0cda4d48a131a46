# MPC step planner, eq. (15)-(16). Provenance:
#   [paper] Werner et al., sec. V and VIII;  [choice] made here, see optimization/step_planner.py.

horizon_s: 2.0                # [paper] prediction horizon t_p
grid_dt_s: 0.1                # [paper] constraints and cost evaluated every 0.1 s
n_free_params: 20             # [paper] free B-spline parameters of the CoM trajectory
spline_degree: 3              # [choice] cubic: continuous CoM acceleration, hence continuous contact wrenches
ssp_s: 0.6                    # [paper] standard step timing
dsp_s: 0.2                    # [paper]
step_length_max_m: 0.4        # [choice] |foothold - previous foothold| (leg 0.81 m, hip ~0.82 m high)
contact:                      # eq. (6) at the planning level
  cop_fraction: 0.6           # [paper] 60 % of the CoP range (the OCP's ZMP restriction, sec. VIII)
  friction_fraction: 0.6      # [choice] same margin on the friction cone
weights:                      # eq. (15), squared errors
  # [choice] velocity first: a small a0 lets a pushed CoM travel on and step further (tuned so that
  # the step grows with the CoM velocity at touchdown: `pytest tests/test_step_planner.py`)
  a0: 1.0                     # [1/m^2] terminal CoM position x_hat = x(0) + v_hat t_p
  a1: 100.0                   # [s^2/m^2] terminal CoM velocity v_hat
  a2: 1.0                     # [s^3/m^2] integral of the squared CoM acceleration
  step_regularization: 0.1    # [1/m^2] (step length - v_hat T_step)^2 per future step; makes the footholds unique
timing:                       # the timing-adapting planner `mpc-timing`: eq. (15)-(16) solved for
                              # each candidate single support of the next step, the cheapest kept
  candidates_ssp_s: [0.4, 0.45, 0.5, 0.6, 0.7]   # [choice] clipped into the primitive library's durations
  timing_weight: 1.0          # [tuned] cost of ((T - T_nominal) / T_nominal)^2 beside the change of eq. (15)'s cost
  landing_max_m: 0.25         # [tuned] eq. (17) bound of this planner, also kept inside the step's feasible k range
  recovery_cop_fraction: 1.0  # [choice] no candidate feasible at the 60 % CoP margin: the QP again with the whole foot
                              # (then, if none is, the capture-point step: TimingMpcPlanner.capture_step)
  first_dsp_hull: true        # [choice] the CoP of the DSP in progress anywhere between both feet (not the load ramp's window)
