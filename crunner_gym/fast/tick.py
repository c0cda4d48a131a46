"""Compiled per-tick kernels: pattern sampling with the eq. (14) blend weight, the SEA cascade of
eq. (30)-(31), the motor drive limits and the fall check; the non-idealities of
:mod:`crunner_gym.robot.realism` (delay line and torque lag, rotor friction, sensing).

Each does, operation for operation, what the NumPy formulation of its caller's docstring says
(elementwise IEEE arithmetic in the same order, no fused multiply-adds), so its results are
bit for bit those of that formulation.

Packed primitive row (:data:`ROW`): y (9), dy (9), ddy (9), wrenches (2 x 3), tau (6), dtau (6),
ddtau (6), in the primitive's own frame.
"""

from __future__ import annotations

import ctypes

import llvmlite.binding as llvm
import numba as nb
import numpy as np

R_Y, R_DY, R_DDY, R_W, R_TAU, R_DTAU, R_DDTAU, ROW = 0, 9, 18, 27, 33, 39, 45, 51
# pattern sample output: y, dy, ddy, dtau, ddtau (the wrenches into their own (2, 3) array)
P_Y, P_DY, P_DDY, P_DTAU, P_DDTAU, P_SIZE = 0, 9, 18, 27, 33, 39


# libm's pow, as CPython's ``**`` computes it, under a name LLVM does not know (it would turn
# ``x ** 2`` into ``x * x``, which rounds differently)
llvm.add_symbol("crunner_libm_pow", ctypes.cast(ctypes.CDLL(None).pow, ctypes.c_void_p).value)
pow_ = nb.types.ExternalFunction("crunner_libm_pow", nb.types.float64(nb.types.float64, nb.types.float64))


@nb.njit(cache=True)
def time_warp(t_s, t_ssp_s, rho):
    """tau(t) of :mod:`crunner_gym.gait.pattern`'s steps of different durations and its first
    two derivatives, for a new single support ``t_ssp_s`` [s] and the ratio ``rho`` = old / new
    single support: tau = t + (rho - 1) t_ssp h(s), h(s) = 10 s^3 - 15 s^4 + 6 s^5, s = min(t /
    t_ssp, 1)."""
    s = min(t_s / t_ssp_s, 1.0)
    d = rho - 1.0
    tau = t_s + d * t_ssp_s * pow_(s, 3.0) * (10.0 + s * (-15.0 + 6.0 * s))
    rate = 1.0 + d * 30.0 * pow_(s, 2.0) * pow_(1.0 - s, 2.0)
    rate_dot = d * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / t_ssp_s
    return tau, rate, rate_dot


@nb.njit(cache=True)
def bspline_value(t, c, k, x):
    """A B-spline (knots ``t``, coefficients ``c``, degree ``k``) at x inside its base interval:
    de Boor's recursion as SciPy's ``BSpline.__call__`` evaluates it (bit for bit)."""
    n = len(t) - k - 1
    ell = k
    while x >= t[ell + 1] and ell != n - 1:
        ell += 1
    h = np.empty(k + 1)
    hh = np.empty(k + 1)
    h[0] = 1.0
    for j in range(1, k + 1):
        for q in range(j):
            hh[q] = h[q]
        h[0] = 0.0
        for m in range(1, j + 1):
            xb = t[ell + m]
            xa = t[ell + m - j]
            if xb == xa:
                h[m] = 0.0
                continue
            w = hh[m - 1] / (xb - xa)
            h[m - 1] += w * (xb - x)
            h[m] = w * (x - xa)
    s = 0.0
    for a in range(k + 1):
        s = s + c[ell + a - k] * h[a]
    return s


@nb.njit(cache=True)
def blend_weight(spl, x, out):
    """(beta, beta-dot, beta-ddot) of :class:`crunner_gym.gait.blend.BlendWeight` at x into
    ``out``: 1, 0, 0 up to t0, 0, 0, 0 from t1 on. ``spl`` (7, L): the knots of beta, beta' and
    beta'' (rows 0-2; the derivatives' L - 2 and L - 4 long), their coefficients (rows 3-5),
    [t0, t1] (row 6)."""
    t0, t1 = spl[6, 0], spl[6, 1]
    if x <= t0:
        out[0], out[1], out[2] = 1.0, 0.0, 0.0
    elif x >= t1:
        out[0], out[1], out[2] = 0.0, 0.0, 0.0
    else:
        nk = spl.shape[1]
        out[0] = bspline_value(spl[0], spl[3], 3, x)
        out[1] = bspline_value(spl[1, :nk - 2], spl[4], 2, x)
        out[2] = bspline_value(spl[2, :nk - 4], spl[5], 1, x)


@nb.njit(cache=True)
def pattern_sample(a, n, same, spl, anchor_spl, t_step, beta, anchor_to, anchor_from, left, torques, out, W):
    """The world-frame reference of :meth:`crunner_gym.gait.pattern.PatternGenerator.sample`
    from the old and new primitives' packed rows ``a``, ``n`` (``same``: one primitive), the
    blend weight at ``t_step`` (spline ``spl`` as :func:`blend_weight`), the anchors (2,) moving
    in x with the weight of ``anchor_spl`` (in z with ``spl``'s), ``left`` stance (mirror the legs);
    ``torques``: both rows carry tau and its derivatives; ``beta`` (3,): a buffer. Writes ``out``
    (layout P_*) and the wrenches ``W`` (2, 3)."""
    blend_weight(spl, t_step, beta)
    w, dw, ddw = beta[0], beta[1], beta[2]
    y = out[P_Y:P_Y + 9]
    dy = out[P_DY:P_DY + 9]
    ddy = out[P_DDY:P_DDY + 9]
    W = W.reshape(6)
    dtau = out[P_DTAU:P_DTAU + 6]
    ddtau = out[P_DDTAU:P_DDTAU + 6]
    if same:
        for i in range(9):
            y[i] = n[R_Y + i]
            dy[i] = n[R_DY + i]
            ddy[i] = n[R_DDY + i]
        for i in range(6):
            W[i] = n[R_W + i]
            dtau[i] = n[R_DTAU + i]
            ddtau[i] = n[R_DDTAU + i]
    else:
        # eq. (14): y = y_b + beta (y_a - y_b) and its product-rule derivatives (blend.blend)
        for i in range(9):
            diff = a[R_Y + i] - n[R_Y + i]
            ddiff = a[R_DY + i] - n[R_DY + i]
            y[i] = n[R_Y + i] + w * diff
            dy[i] = n[R_DY + i] + w * ddiff + dw * diff
            ddy[i] = n[R_DDY + i] + w * (a[R_DDY + i] - n[R_DDY + i]) + 2.0 * dw * ddiff + ddw * diff
        for i in range(6):
            W[i] = w * a[R_W + i] + (1.0 - w) * n[R_W + i]
            diff = a[R_TAU + i] - n[R_TAU + i]
            ddiff = a[R_DTAU + i] - n[R_DTAU + i]
            dtau[i] = n[R_DTAU + i] + w * ddiff + dw * diff
            ddtau[i] = n[R_DDTAU + i] + w * (a[R_DDTAU + i] - n[R_DDTAU + i]) + 2.0 * dw * ddiff + ddw * diff
    if not torques:
        dtau[:] = 0.0
        ddtau[:] = 0.0
    # anchor: from the planned to the measured stance position, with the blend weight (z) and
    # the anchor's (x)
    shift = anchor_to[1] - anchor_from[1]
    y[1] += anchor_to[1] - w * shift
    dy[1] -= dw * shift
    ddy[1] -= ddw * shift
    if anchor_spl[6, 1] != spl[6, 1]:      # an anchor blend of its own (both start at 0; row 6: [t_start, t_end])
        blend_weight(anchor_spl, t_step, beta)
        w, dw, ddw = beta[0], beta[1], beta[2]
    shift = anchor_to[0] - anchor_from[0]
    y[0] += anchor_to[0] - w * shift
    dy[0] -= dw * shift
    ddy[0] -= ddw * shift
    if left:        # mirror: swap the leg blocks of y, dy, ddy, the feet's wrenches, the torques
        for v in (y, dy, ddy):
            for i in range(3):
                v[3 + i], v[6 + i] = v[6 + i], v[3 + i]
        for v in (W, dtau, ddtau):
            for i in range(3):
                v[i], v[3 + i] = v[3 + i], v[i]


@nb.njit(cache=True)
def sea_cascade(K, B, K_P, K_VP, K_VI, speed_max, torque_max, dt, tau_d, q_, dq_, th_, dth_, q_idx, dq_idx,
                th_idx, dth_idx, dtau_d, ddtau_d, ddq_d, has_dtau, has_ddtau, has_ddq, integral, v_cmd, out):
    """Eq. (30)-(31) (:meth:`crunner_gym.control.sea.SeaCascade.compute`) on q, dq, theta, dtheta
    read from ``q_``, ``dq_``, ``th_``, ``dth_`` at the given indices (the sim's qpos and qvel, or
    the vectors themselves); updates ``integral`` and ``v_cmd``, writes the clipped motor torque
    into ``out``."""
    for i in range(K.shape[0]):
        q, dq = q_[q_idx[i]], dq_[dq_idx[i]]
        Kinv = 1.0 / K[i]
        theta_d = Kinv * tau_d[i] + q
        dtheta_d = Kinv * dtau_d[i] + dq if has_dtau else dq
        ddtheta_d = (Kinv * ddtau_d[i] if has_ddtau else 0.0) + (ddq_d[i] if has_ddq else 0.0)
        v_c = K_P * (theta_d - th_[th_idx[i]]) + dtheta_d
        v_c = min(max(v_c, -speed_max), speed_max)
        e_v = v_c - dth_[dth_idx[i]]
        tau_m = K_VP * e_v + K_VI * integral[i] + B[i] * ddtheta_d + tau_d[i]
        clipped = min(max(tau_m, -torque_max), torque_max)
        # conditional integration: freeze where the torque is clipped and the error pushes further out
        if clipped == tau_m or np.sign(e_v) != np.sign(tau_m):
            integral[i] += e_v * dt
        v_cmd[i] = v_c
        out[i] = clipped


@nb.njit(cache=True)
def drive(cmd, qpos, qvel, rotor_p, rotor_v, joint_p, torque_max, speed_max, deflection_max, n_torque, n_speed,
          n_link, out):
    """Motor drive limits (:meth:`crunner_gym.robot.sim.CRunnerSim.drive`): torque saturation and
    the speed limiter, ``out`` the applied torque; per-joint limit ticks added to ``n_torque``,
    ``n_speed``, ``n_link``; returns the flags (torque, speed, link) as bits 1, 2, 4, or -1
    for a command that is not finite."""
    for i in range(6):
        if not np.isfinite(cmd[i]):
            return -1
    flags = 0
    for i in range(6):
        c = cmd[i]
        t = min(max(c, -torque_max), torque_max)
        dth = qvel[rotor_v[i]]
        if t != c:
            flags |= 1
            n_torque[i] += 1
        if abs(dth) > speed_max:
            flags |= 2
            n_speed[i] += 1
            if t * dth > 0.0:
                t = 0.0        # the drive cannot push faster
        if abs(qpos[rotor_p[i]] - qpos[joint_p[i]]) > deflection_max[i]:
            flags |= 4
            n_link[i] += 1
        out[i] = t
    return flags


@nb.njit(cache=True)
def delay_lag(cmd, line, slot, alpha, lag, out):
    """The command ``cmd`` through a delay line and a first-order lag
    (:class:`crunner_gym.robot.realism.Actuation`): ``line`` (N + 1, n) the ring of the last
    commands, ``slot`` [write index, primed]; ``lag`` the lag's state, updated by
    ``alpha`` = 1 - exp(-dt / T) (1: no lag); ``out`` the torque for the drive. Unprimed, the
    line and the lag start at ``cmd``. Returns False (touching nothing) for a non-finite command."""
    for v in cmd:
        if not np.isfinite(v):
            return False
    n = line.shape[0]
    if slot[1] == 0:
        for j in range(n):
            line[j, :] = cmd
        lag[:] = cmd
        slot[0], slot[1] = 0, 1
    w = slot[0]
    line[w, :] = cmd
    r = w + 1 if w + 1 < n else 0          # the oldest entry: written N ticks ago (this one for N = 0)
    for i in range(cmd.shape[0]):
        if alpha >= 1.0:
            lag[i] = line[r, i]
        else:
            lag[i] += alpha * (line[r, i] - lag[i])
        out[i] = lag[i]
    slot[0] = r
    return True


@nb.njit(cache=True)
def rotor_friction(qvel, rotor_v, coulomb, viscous, out):
    """Friction on each rotor at its velocity qvel[rotor_v[i]]: -(coulomb sign(v) + viscous v) [N m]."""
    for i in range(out.shape[0]):
        v = qvel[rotor_v[i]]
        out[i] = -(coulomb * np.sign(v) + viscous * v)


@nb.njit(cache=True)
def sense(qpos, qvel, base_p, base_v, joint_p, rotor_p, K, draw, base_ab, base_noise, base_std, torque_std,
          torque_bias, link_res, motor_res, mqpos, mqvel):
    """What the controller reads (:class:`crunner_gym.robot.realism.Sensors`) into ``mqpos``,
    ``mqvel``: the true state, the base pose and velocity plus ``base_std * n`` with the noise
    state n = ``base_noise`` updated to a n + b draw[:6] ((a, b) = ``base_ab``), link and
    rotor positions rounded to multiples of ``link_res``, ``motor_res`` (0: exact), the rotor's
    plus (``torque_bias`` + ``torque_std * draw[6 + i]``) / K[i] (the spring-torque error)."""
    mqpos[:] = qpos
    mqvel[:] = qvel
    a, b = base_ab[0], base_ab[1]
    for i in range(6):
        base_noise[i] = a * base_noise[i] + b * draw[i]
    for i in range(3):
        mqpos[base_p[i]] += base_std[i] * base_noise[i]
        mqvel[base_v[i]] += base_std[3 + i] * base_noise[3 + i]
    for i in range(joint_p.shape[0]):
        q, th = qpos[joint_p[i]], qpos[rotor_p[i]]
        if link_res > 0.0:
            q = link_res * np.round(q / link_res)
        if motor_res > 0.0:
            th = motor_res * np.round(th / motor_res)
        mqpos[joint_p[i]] = q
        mqpos[rotor_p[i]] = th + (torque_bias + torque_std * draw[6 + i]) / K[i]


@nb.njit(cache=True)
def fallen(qpos, qvel, geoms, ncon, is_body_geom, base_z_adr, base_height_min):
    """A non-foot robot geom in contact (``geoms``: the contacts' geom pairs), the base below
    ``base_height_min``, or a non-finite state."""
    for i in range(ncon):
        if is_body_geom[geoms[i, 0]] or is_body_geom[geoms[i, 1]]:
            return True
    if not qpos[base_z_adr] >= base_height_min:
        return True
    for v in qpos:
        if not np.isfinite(v):
            return True
    for v in qvel:
        if not np.isfinite(v):
            return True
    return False


@nb.njit(cache=True)
def feet_in_contact(geoms, foot_geom, out):
    """out[side]: a contact (``geoms``: the contacts' geom pairs) involves foot geom ``foot_geom[side]``."""
    for i in range(geoms.shape[0]):
        for side in range(foot_geom.shape[0]):
            if geoms[i, 0] == foot_geom[side] or geoms[i, 1] == foot_geom[side]:
                out[side] = True


def warm_up() -> None:
    """Compile the kernels on the argument types the walking system passes."""
    out = np.zeros(3)
    spl = np.zeros((7, 10))
    spl[0, 4:] = spl[1, 3:7] = spl[2, 2:4] = 1.0
    spl[6, :2] = 0.0, 1.0
    blend_weight(spl, 0.3, out)
    time_warp(0.2, 0.4, 1.2)
    row = np.zeros(ROW)
    pattern_sample(row, row, False, spl, spl, 0.3, out, np.zeros(2), np.zeros(2), True, True, np.zeros(P_SIZE),
                   np.zeros((2, 3)))
    z6, i6 = np.zeros(6), np.arange(6, dtype=np.int32)     # MuJoCo's index type
    x = np.zeros(20)
    sea_cascade(np.ones(6), np.ones(6), 1.0, 1.0, 1.0, 1.0, 1.0, 1e-3, z6, x, x, x, x, i6, i6, i6, i6, z6, z6, z6,
                True, True, True, np.zeros(6), np.zeros(6), np.zeros(6))
    n = np.zeros(6, dtype=np.int64)
    drive(z6, np.zeros(20), np.zeros(20), i6, i6, i6, 1.0, 1.0, np.ones(6), n, n, n, np.zeros(6))
    line, slot = np.zeros((3, 6)), np.zeros(2, dtype=np.int64)
    delay_lag(z6, line, slot, 0.5, np.zeros(6), np.zeros(6))
    rotor_friction(np.zeros(20), i6, 1.0, 1.0, np.zeros(6))
    sense(np.zeros(20), np.zeros(20), i6[:3], i6[:3], i6, i6, np.ones(6), np.zeros(12), np.array([0.5, 0.8]),
          np.zeros(6), np.zeros(6), 1.0, 1.0, 1e-3, 1e-3, np.zeros(20), np.zeros(20))
    for g in (np.zeros((4, 4), dtype=np.int32)[:, :2], np.zeros((0, 2), dtype=np.int32)):   # contacts' pairs; none
        fallen(np.zeros(20), np.zeros(20), g, 0, np.zeros(4, dtype=np.bool_), 1, 0.5)
        feet_in_contact(g, np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.bool_))
