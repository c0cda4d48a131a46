"""The closed loop's ticks between events, compiled: many 1 kHz ticks of
:class:`crunner_gym.rollout.Rollout` with the walker of :class:`crunner_gym.gait.walker.Walker`
in one call, Python running only at the events.

A tick here is, operation for operation, what ``Rollout.tick`` does with ``Walker.tick`` on a
tick that is no event: the pushes into ``xfrc_applied`` (:meth:`crunner_gym.pushes.PushSchedule.apply`),
the pattern sample at the pattern's clock (the primitives' 1 ms tables, linear between rows, the
time warp of steps of different durations: :meth:`crunner_gym.gait.pattern.PatternGenerator.sample`),
the double support's hold (:class:`crunner_gym.gait.walker.Hold`), eq. (17)'s landing shift
with the lift-off error fading out, the balancer and its force QP
(:func:`crunner_gym.fast.qp.balance_qp`) with the QP's warm-start log kept in ``log``, the SEA
cascade, the drive limits and MuJoCo's step (:func:`crunner_gym.fast.plant.drive_step`), the
effort integral and the fall check. Powers are libm's ``pow`` (:data:`crunner_gym.fast.tick.pow_`),
as CPython's ``**`` computes them, so the states are bit for bit those of the Python tick.

Events end a call *before* their tick (:data:`EVENT`: Python runs that tick): the step is over
(the next one begins, the lift-off re-plan), a touchdown, a contact state other than the one
the gains were made for, a foot planned down that feels the floor (while it reaches for it, the
ticks run here, as :meth:`~crunner_gym.gait.walker.Walker.tick` reaches), the lift-off's tick
(the swing foot's error is taken), a clock off a primitive's table, a full log. The QP's
fallback ends a call in the middle of its tick (:data:`FALLBACK`: after the exact solve, which
Python settles); a motor command that is not finite ends it before the plant step
(:data:`BAD_COMMAND`); a fall after its tick (:data:`FELL`).

``state`` (layout S_*) carries the walker's and the loop's scalars in and out. MuJoCo's
``time`` and ``ncon`` are read through one-element views onto ``mjData`` (``time_v``,
``ncon_v``: :meth:`crunner_gym.robot.sim.CRunnerSim.loop_views`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from crunner_gym.fast import planar, plant, qp, tabulate, tick

DONE, FELL, EVENT, FALLBACK, BAD_COMMAND = 0, 1, 2, 3, 4      # why a call returned
# state: the pattern clock's held time [s], in double support (0/1), the swing foot's landing shift
# [m], the effort integral [N^2 m^2 s], the pushes' force in xfrc_applied [N], the last tick's
# t within the step [s], the log's rows, log cleared (0/1), the last solve fresh (0/1), the limit
# ticks (torque, speed, link), the QP code of a FALLBACK
(S_HELD, S_IN_DSP, S_SHIFT, S_EFFORT, S_PUSH, S_T_STEP, S_LOG_N, S_LOG_CLEARED, S_FRESH, S_LIM_TORQUE,
 S_LIM_SPEED, S_LIM_LINK, S_CODE, S_SIZE) = range(14)
LOG_ROWS = 256           # the QP log's rows one call can keep (then an event: Python takes them)
STEP_TOL_S = 1e-9        # PatternGenerator.step_over's tolerance [s]

@nb.njit(cache=True)
def run(max_ticks, until_s, state,
        m_addr, d_addr, qpos, qvel, ctrl, xfrc, time_v, ncon_v, geoms, is_body_geom, base_z_adr, fall_h, dt,
        rotor_p, rotor_v, joint_p, joint_v, torque_max, speed_max, deflection_max, n_torque, n_speed, n_link,
        applied, push_start, push_dur, push_force, push_body,
        t0, new_table, new_T, new_ssp, new_k, old_table, old_T, same, rho, left, spl, anchor_spl, anchor_to,
        anchor_from, table_dt,
        band, dead_band, h_min, gravity, has_landed, landed_x, felt, foot_geom, t_touchdown, reach_speed, reach_max,
        bal0, bal1, has_lift_error, lift_error, liftoff_blend, residual, landing, no_landing,
        bodies, anc, soles, y_adr, link_dof, gains, weight, out, G, W_int, q, A, bu, bl, f, wd, ptrs, x, lam,
        res32, first_mutable, r, W_bal, log,
        K, B, K_P, K_VP, K_VI, sea_speed_max, sea_torque_max, sea_dt, integral, v_cmd, tau_m,
        ref, W, W_des, a_row, n_row, beta, offset):
    """Up to ``max_ticks`` ticks while the simulated time is below ``until_s`` [s] (the module
    docstring); returns (ticks run, why: DONE, FELL, EVENT, FALLBACK, BAD_COMMAND). The last
    tick's reference is in ``ref`` (layout :data:`crunner_gym.fast.tick.P_SIZE`) and ``W``, its
    torques in ``tau_m`` and ``out``."""
    n = 0
    nfeet = 2 if (bal0 and bal1) else 1
    swing = 0 if left else 1
    y = ref[tick.P_Y:tick.P_Y + 9]
    dy = ref[tick.P_DY:tick.P_DY + 9]
    ddy = ref[tick.P_DDY:tick.P_DDY + 9]
    dtau = ref[tick.P_DTAU:tick.P_DTAU + 6]
    ddtau = ref[tick.P_DDTAU:tick.P_DDTAU + 6]
    Gn = G[:, :3 * nfeet]
    while n < max_ticks and time_v[0] < until_s:
        # ---- the events, before anything changes
        now = time_v[0]
        t = now - state[S_HELD]
        if t >= t0 + new_T - STEP_TOL_S:
            return n, EVENT
        t_step = min(max(t - t0, 0.0), new_T)
        if not tabulate.table_sample(new_table, table_dt, t_step, True, n_row):
            return n, EVENT
        if same:
            a = n_row
        else:
            a = a_row
            if rho != rho:      # NaN: the same timing
                if not tabulate.table_sample(old_table, table_dt, t_step, True, a_row):
                    return n, EVENT
            else:
                tau, rate, rate_dot = tick.time_warp(t_step, new_ssp, rho)
                tabulate.table_row(old_table, table_dt, min(tau, old_T), a_row)
                tabulate.chain_rule(a_row, rate, rate_dot)
        single = t_step < new_ssp
        in_dsp = not single
        if left:
            rb0, rb1 = not single, True
        else:
            rb0, rb1 = True, not single
        if in_dsp and state[S_IN_DSP] == 0.0:
            return n, EVENT
        reaching = in_dsp and not felt
        if reaching:        # the foot planned down reaches for the floor, the other carries the robot
            nc = ncon_v[0]
            for k in range(nc):
                if geoms[k, 0] == foot_geom[swing] or geoms[k, 1] == foot_geom[swing]:
                    return n, EVENT         # it feels the floor this tick
            rb0, rb1 = swing == 1, swing == 0
        if rb0 != bal0 or rb1 != bal1:
            return n, EVENT
        if not in_dsp and not has_lift_error and liftoff_blend > 0.0:
            return n, EVENT
        if state[S_LOG_N] >= log.shape[0]:
            return n, EVENT
        # ---- the tick: pushes, pattern, hold, landing shift
        force = 0.0
        for k in range(push_start.shape[0]):
            if push_start[k] <= now < push_start[k] + push_dur[k]:
                force += push_force[k]
        if force != state[S_PUSH]:
            xfrc[push_body, 0] += force - state[S_PUSH]
            state[S_PUSH] = force
        tick.pattern_sample(a, n_row, same, spl, anchor_spl, t_step, beta, anchor_to, anchor_from, left, True,
                            ref, W)
        if in_dsp and band > 0.0:
            lag0, v_term = planar.capture_lag(bodies, anc, qpos, qvel, y_adr, link_dof, y, dy, gravity,
                                              anchor_to[1], h_min)
            if has_landed:
                lag0 += landed_x - (anchor_to[0] + new_k)
            rate = min(max((band + dead_band - lag0) / (band + v_term), 0.0), 1.0)
            if rate < 1.0:
                state[S_HELD] += (1.0 - rate) * dt
                r2 = tick.pow_(rate, 2.0)
                for i in range(9):
                    dy[i] = dy[i] * rate
                    ddy[i] = ddy[i] * r2
                for i in range(6):
                    dtau[i] = dtau[i] * rate
                    ddtau[i] = ddtau[i] * r2
        state[S_IN_DSP] = 1.0 if in_dsp else 0.0
        offset[:, :] = 0.0
        W_des[:, :] = W
        if reaching:
            offset[swing, 0] = state[S_SHIFT]
            offset[swing, 1] = -min(reach_speed * (now - t_touchdown), reach_max)
            for c in range(3):
                W_des[swing, c] = 0.0
        if in_dsp:
            lnd = no_landing
        else:
            s = min(1.0, t_step / new_T * new_T / new_ssp)
            if has_lift_error:
                u = min(1.0, s / liftoff_blend)
                fade = 1.0 - u * u * (3.0 - 2.0 * u)
                for c in range(3):
                    offset[swing, c] = lift_error[c] * fade
            landing[planar.L_SWING] = swing
            landing[planar.L_S] = 3.0 * tick.pow_(s, 2.0) - 2.0 * tick.pow_(s, 3.0)
            landing[planar.L_RESIDUAL] = residual
            lnd = landing
        # ---- balancer and QP
        code = qp.balance_qp(bodies, anc, soles, qpos, qvel, y_adr, link_dof, y, dy, ddy, bal0, bal1, offset, gains,
                             weight, lnd, W_des, out, G, W_int, q, A, bu, bl, f, wd, ptrs, x, lam, res32, first_mutable,
                             r, W_bal)
        state[S_T_STEP] = t_step
        if not code & qp.FEASIBLE:
            state[S_CODE] = code
            return n, FALLBACK
        if code & qp.FRESH:
            state[S_LOG_N] = 0.0
            state[S_LOG_CLEARED] = 1.0
            state[S_FRESH] = 1.0
        else:
            row = log[int(state[S_LOG_N])]
            k = 0
            for i in range(3):
                for j in range(3 * nfeet):
                    row[k] = Gn[i, j]
                    k += 1
            for i in range(3):
                row[k] = out[planar.O_W + i]
                k += 1
            for i in range(3 * nfeet):
                row[k] = wd[i]
                k += 1
            state[S_LOG_N] += 1.0
            state[S_FRESH] = 0.0
        if not in_dsp:
            state[S_SHIFT] = out[planar.O_SHIFT]
        # ---- SEA cascade, drive and physics, effort, fall
        tick.sea_cascade(K, B, K_P, K_VP, K_VI, sea_speed_max, sea_torque_max, sea_dt, out[:6], qpos, qvel, qpos, qvel,
                         joint_p, joint_v, rotor_p, rotor_v, dtau, ddtau, ddy[3:], True, True, True, integral, v_cmd,
                         tau_m)
        flags = plant.drive_step(tau_m, qpos, qvel, rotor_p, rotor_v, joint_p, torque_max, speed_max, deflection_max,
                                 n_torque, n_speed, n_link, applied, ctrl, m_addr, d_addr)
        if flags < 0:
            return n, BAD_COMMAND
        state[S_LIM_TORQUE] += flags & 1
        state[S_LIM_SPEED] += (flags >> 1) & 1
        state[S_LIM_LINK] += (flags >> 2) & 1
        e = 0.0
        for i in range(6):
            e += tau_m[i] * tau_m[i]
        state[S_EFFORT] += e * dt
        n += 1
        nc = ncon_v[0]
        if tick.fallen(qpos, qvel, geoms[:nc], nc, is_body_geom, base_z_adr, fall_h):
            return n, FELL
    return n, DONE


_NAMES = tuple(run.py_func.__code__.co_varnames[:run.py_func.__code__.co_argcount])
PLANT_ARGS = _NAMES[3:_NAMES.index("t0")]      # :meth:`crunner_gym.robot.sim.CRunnerSim.loop_views` and the pushes'
WALKER_ARGS = _NAMES[_NAMES.index("t0"):]      # :meth:`crunner_gym.gait.walker.Walker.loop_arguments`'

_INTS = {"max_ticks", "m_addr", "d_addr", "base_z_adr", "push_body", "first_mutable"}
_BOOLS = {"same", "left", "has_landed", "felt", "bal0", "bal1", "has_lift_error"}
_FLOATS = {"until_s", "fall_h", "dt", "torque_max", "speed_max", "t0", "new_T", "new_ssp", "new_k", "old_T", "rho",
           "table_dt", "band", "dead_band", "h_min", "gravity", "landed_x", "liftoff_blend", "residual", "weight", "t_touchdown",
           "reach_speed", "reach_max",
           "K_P", "K_VP", "K_VI", "sea_speed_max", "sea_torque_max", "sea_dt"}
_INT32_ARRAYS = {"ncon_v", "rotor_p", "rotor_v", "joint_p", "joint_v", "y_adr", "link_dof", "res32"}
_INT64_ARRAYS = {"n_torque", "n_speed", "n_link", "ptrs", "foot_geom"}
_MATRICES = {"xfrc", "new_table", "old_table", "spl", "anchor_spl", "bodies", "anc", "soles", "G", "W_int", "A",
             "W_bal", "log", "W", "W_des", "offset"}


def _example(name: str):
    """A value of the type the rollout passes as ``name`` (MjData's index arrays int32, the
    contacts' geom pairs a strided view)."""
    if name in _INTS:
        return 0
    if name in _BOOLS:
        return False
    if name in _FLOATS:
        return 0.0
    if name in _INT32_ARRAYS:
        return np.zeros(1, dtype=np.int32)
    if name in _INT64_ARRAYS:
        return np.zeros(1, dtype=np.int64)
    if name in _MATRICES:
        return np.zeros((1, 1))
    return {"geoms": np.zeros((2, 4), dtype=np.int32)[:, :2], "is_body_geom": np.zeros(1, dtype=np.bool_),
            "gains": np.zeros((1, 1, 1))}.get(name, np.zeros(1))


def warm_up() -> None:
    """Compile the kernel on the argument types the rollout passes (no tick runs: ``max_ticks`` 0)."""
    run(*[_example(name) for name in _NAMES])
