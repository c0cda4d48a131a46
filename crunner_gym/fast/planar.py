"""The planar link model compiled: kinematics, CoM, sole Jacobians, inverse dynamics, and the
balancer glue of eq. (18)-(22) (:class:`crunner_gym.control.balancer.Balancer`).

The model is :class:`crunner_gym.primitives.dynamics.PlanarModel` (read from the reduced
Pinocchio model, rotors locked into their links), packed into plain arrays
(:func:`pack_model`). All hinges turn about +y; y = [x, z, pitch, q(6)], body b >= 1 moved by
dof b + 2. Angles are absolute segment pitches; R(a) r = (cos a r_x + sin a r_z,
-sin a r_x + cos a r_z); a point moving with body b has velocity o_b' + omega_b (u_z, -u_x),
u = R(a_b) r, and acceleration o_b'' + alpha_b (u_z, -u_x) - omega_b^2 u.

The generalized force of the desired motion, F = M(y) ddy_d + C(y, dy_d) dy_d (what
``pin.rnea(y, dy_d, ddy_d) - pin.computeGeneralizedGravity(y)`` gives), is the virtual-work sum
of :func:`crunner_gym.primitives.dynamics.inverse_dynamics` without gravity:
F_k = sum_i dc_i/dy_k . m_i c_i'' + I_i dphi_i/dy_k phi_i''. Jacobians are Pinocchio's
LOCAL_WORLD_ALIGNED rows [v_x, v_z, omega_y]; sole pitch is atan2(sin a, cos a).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

NB = 7          # bodies: trunk, hip/knee/ankle links right, then left
NDOF = 9
# layout of the balancer kernel's flat output (:func:`balance`)
O_TAU, O_W, O_JL, O_WX, O_ERR, O_XD, O_SHIFT, O_FOOT, O_SIZE = 0, 6, 9, 45, 48, 51, 55, 56, 59
# landing-shift parameters (:func:`balance`'s ``landing``): swing side (-1: none), the blend
# 3 s^2 - 2 s^3 of the shift,
# residual [m], b0, b1, upper bound [m], 1 when the planner adjusts landings, lower bound [m]
L_SWING, L_S, L_RESIDUAL, L_B0, L_B1, L_MAX, L_ADJUST, L_MIN, L_SIZE = 0, 1, 2, 3, 4, 5, 6, 7, 8


def pack_model(m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bodies (NB, 7): parent, offset x, z, mass, com x, z, pitch inertia; ancestry (NB, NB):
    [b, i] = 1 when body b is i or one of its ancestors; soles (2, 3): body, point x, z) of a
    :class:`~crunner_gym.primitives.dynamics.PlanarModel` (this package imports no other of the
    project's: it is the bottom layer)."""
    if len(m.bodies) != NB:
        raise ValueError(f"expected the {NB}-body C-Runner link model, got {len(m.bodies)} bodies")
    bodies = np.array([[b.parent, *b.offset, b.mass, *b.com, b.inertia] for b in m.bodies], dtype=float)
    anc = np.zeros((NB, NB))
    for i in range(NB):
        for b in m.ancestors(i):
            anc[b, i] = 1.0
    soles = np.array([[body, *r] for body, r in m.soles], dtype=float)
    return bodies, anc, soles


@nb.njit(cache=True)
def _kinematics(bd, y, dy, ddy, ang, org, cpos, omg, alp, dorg, ddorg, dcpos, ddcpos, acc):
    """Forward kinematics of every body at y: angle, joint origin, CoM; with ``acc`` also their
    velocities and accelerations for the motion (dy, ddy)."""
    for b in range(NB):
        if b == 0:
            a = y[2]
            org[0, 0], org[0, 1] = y[0], y[1]
            if acc:
                omg[0], alp[0] = dy[2], ddy[2]
                dorg[0, 0], dorg[0, 1] = dy[0], dy[1]
                ddorg[0, 0], ddorg[0, 1] = ddy[0], ddy[1]
        else:
            p = int(bd[b, 0])
            s, c = math.sin(ang[p]), math.cos(ang[p])
            rx = c * bd[b, 1] + s * bd[b, 2]
            rz = -s * bd[b, 1] + c * bd[b, 2]
            a = ang[p] + y[b + 2]
            org[b, 0], org[b, 1] = org[p, 0] + rx, org[p, 1] + rz
            if acc:
                w, al = omg[p], alp[p]
                omg[b], alp[b] = w + dy[b + 2], al + ddy[b + 2]
                dorg[b, 0] = dorg[p, 0] + w * rz
                dorg[b, 1] = dorg[p, 1] - w * rx
                ddorg[b, 0] = ddorg[p, 0] + al * rz - w * w * rx
                ddorg[b, 1] = ddorg[p, 1] - al * rx - w * w * rz
        ang[b] = a
        s, c = math.sin(a), math.cos(a)
        ux = c * bd[b, 4] + s * bd[b, 5]
        uz = -s * bd[b, 4] + c * bd[b, 5]
        cpos[b, 0], cpos[b, 1] = org[b, 0] + ux, org[b, 1] + uz
        if acc:
            w, al = omg[b], alp[b]
            dcpos[b, 0] = dorg[b, 0] + w * uz
            dcpos[b, 1] = dorg[b, 1] - w * ux
            ddcpos[b, 0] = ddorg[b, 0] + al * uz - w * w * ux
            ddcpos[b, 1] = ddorg[b, 1] - al * ux - w * w * uz


@nb.njit(cache=True)
def _com_jacobian(bd, anc, org, cpos, mass_total, Jc):
    """CoM Jacobian (2 x 9: x, z rows) and the CoM (returned) from body positions."""
    cx = 0.0
    cz = 0.0
    for i in range(NB):
        cx += bd[i, 3] * cpos[i, 0]
        cz += bd[i, 3] * cpos[i, 1]
    Jc[:, :] = 0.0
    Jc[0, 0] = 1.0
    Jc[1, 1] = 1.0
    for b in range(NB):
        k = 2 if b == 0 else b + 2
        sx = 0.0
        sz = 0.0
        for i in range(NB):
            if anc[b, i] != 0.0:
                m = bd[i, 3]
                sx += m * (cpos[i, 1] - org[b, 1])
                sz -= m * (cpos[i, 0] - org[b, 0])
        Jc[0, k] = sx / mass_total
        Jc[1, k] = sz / mass_total
    return cx / mass_total, cz / mass_total


@nb.njit(cache=True)
def _sole(bd, anc, soles, side, ang, org, J, pose):
    """Sole pose [x, z, pitch] and its Jacobian (3 x 9) of foot ``side``."""
    sb = int(soles[side, 0])
    a = ang[sb]
    s, c = math.sin(a), math.cos(a)
    px = org[sb, 0] + c * soles[side, 1] + s * soles[side, 2]
    pz = org[sb, 1] - s * soles[side, 1] + c * soles[side, 2]
    pose[0], pose[1], pose[2] = px, pz, math.atan2(s, c)
    J[:, :] = 0.0
    J[0, 0] = 1.0
    J[1, 1] = 1.0
    for b in range(NB):
        if anc[b, sb] != 0.0:
            k = 2 if b == 0 else b + 2
            J[0, k] = pz - org[b, 1]
            J[1, k] = org[b, 0] - px
            J[2, k] = 1.0


@nb.njit(cache=True)
def _generalized_force(bd, anc, org, cpos, alp, ddcpos, F):
    """F = M(y) ddy + C(y, dy) dy from the body accelerations (virtual work, no gravity)."""
    F[:] = 0.0
    for i in range(NB):
        F[0] += bd[i, 3] * ddcpos[i, 0]
        F[1] += bd[i, 3] * ddcpos[i, 1]
    for b in range(NB):
        k = 2 if b == 0 else b + 2
        s = 0.0
        for i in range(NB):
            if anc[b, i] != 0.0:
                fx = bd[i, 3] * ddcpos[i, 0]
                fz = bd[i, 3] * ddcpos[i, 1]
                s += (cpos[i, 1] - org[b, 1]) * fx - (cpos[i, 0] - org[b, 0]) * fz + bd[i, 6] * alp[i]
        F[k] = s


@nb.njit(cache=True)
def com_state(bd, anc, y, dy):
    """(CoM x, z, velocity x, z) of the link model at (y, dy)."""
    ang = np.empty(NB)
    org = np.empty((NB, 2))
    cpos = np.empty((NB, 2))
    Jc = np.empty((2, NDOF))
    _kinematics(bd, y, dy, dy, ang, org, cpos, ang, ang, org, org, cpos, cpos, False)
    mt = 0.0
    for i in range(NB):
        mt += bd[i, 3]
    cx, cz = _com_jacobian(bd, anc, org, cpos, mt, Jc)
    vx = 0.0
    vz = 0.0
    for k in range(NDOF):
        vx += Jc[0, k] * dy[k]
        vz += Jc[1, k] * dy[k]
    return cx, cz, vx, vz


@nb.njit(cache=True)
def capture_lag(bd, anc, ysrc, dysrc, y_idx, dy_idx, yd, dyd, gravity, floor_z, h_min):
    """(xi_ref - xi, v_ref / omega) [m]: the capture point x + x-dot / omega of the reference
    (yd, dyd) at rest (its velocity term apart) less the measured one at (ysrc[y_idx],
    dysrc[dy_idx]), and the reference's velocity term (forward only, >= 0), omega = sqrt(gravity
    / h) with h the measured CoM's height above ``floor_z``, at least ``h_min`` [m]
    (:class:`crunner_gym.gait.walker.Hold`)."""
    y = np.empty(NDOF)
    dy = np.empty(NDOF)
    for k in range(NDOF):
        y[k] = ysrc[y_idx[k]]
        dy[k] = dysrc[dy_idx[k]]
    cx, cz, vx, _ = com_state(bd, anc, y, dy)
    rx, _, rvx, _ = com_state(bd, anc, yd, dyd)
    omega = np.sqrt(gravity / max(cz - floor_z, h_min))
    return rx - (cx + vx / omega), max(rvx, 0.0) / omega


@nb.njit(cache=True)
def balance(bd, anc, soles, ysrc, dysrc, y_idx, dy_idx, yd, dyd, ddyd, bal0, bal1, offset, gains, weight,
            landing, out, G, Wint):
    """Eq. (18)-(22) up to the QP, for the measured (y, dy) = (ysrc[y_idx], dysrc[dy_idx]) and the
    reference (yd, dyd, ddyd), balancing flags ``bal0``, ``bal1``, interaction-foot target
    ``offset`` (2, 3), ``gains`` (4, 3, 3: K_CoM, D_CoM, K_F, D_F), ``weight`` m g [N].

    ``landing`` (layout L_*): with a swing side >= 0, the eq. (17) landing shift of the swing
    foot, residual + b0 (x_CoM - x_CoM,d) + b1 (v_CoM - v_CoM,d) (the CoM terms only when the
    planner adjusts landings) bounded to [min, max], from this same kinematics pass; its x target
    moves by landing[L_S] shift (the caller's 3 s^2 - 2 s^3), added to ``offset`` in place.

    Writes into ``out`` (layout O_*): tau (the link torque without the balancing feet's share),
    w (the CoM wrench the balancing feet must produce), J_l (n x 3 x 6), W_x, x - x_d, the
    reference's CoM x, z and velocity x, z, the landing shift, and the interaction foot's sole pose
    less its reference's, offset not counted [m, m, rad] (zeros with both feet balancing); into ``G`` (3, 6) the first
    3n columns G = [J_u,1^T ... J_u,n^T] (n balancing feet) and into ``Wint`` (2, 3) the
    interaction wrenches. Returns n."""
    y = np.empty(NDOF)
    dy = np.empty(NDOF)
    for k in range(NDOF):
        y[k] = ysrc[y_idx[k]]
        dy[k] = dysrc[dy_idx[k]]
    mt = 0.0
    for i in range(NB):
        mt += bd[i, 3]
    ang = np.empty(NB)
    org = np.empty((NB, 2))
    cpos = np.empty((NB, 2))
    omg = np.empty(NB)
    alp = np.empty(NB)
    dorg = np.empty((NB, 2))
    ddorg = np.empty((NB, 2))
    dcpos = np.empty((NB, 2))
    ddcpos = np.empty((NB, 2))
    Jc = np.empty((2, NDOF))
    F = np.empty(NDOF)
    J = np.empty((2, 3, NDOF))
    pose = np.empty((2, 3))
    # measured configuration, desired motion: F and the Jacobians
    _kinematics(bd, y, dyd, ddyd, ang, org, cpos, omg, alp, dorg, ddorg, dcpos, ddcpos, True)
    _generalized_force(bd, anc, org, cpos, alp, ddcpos, F)
    cx, cz = _com_jacobian(bd, anc, org, cpos, mt, Jc)
    vx = 0.0
    vz = 0.0
    for k in range(NDOF):
        vx += Jc[0, k] * dy[k]
        vz += Jc[1, k] * dy[k]
    for side in range(2):
        _sole(bd, anc, soles, side, ang, org, J[side], pose[side])
    # J_x = [J_com; e_2]; J_x,u = [[1, 0, a], [0, 1, b], [0, 0, 1]], inverse [[1, 0, -a], [0, 1, -b], [0, 0, 1]]
    ja, jb = Jc[0, 2], Jc[1, 2]
    W_ff0, W_ff1 = F[0], F[1]
    W_ff2 = F[2] - ja * F[0] - jb * F[1]
    tau = out[O_TAU:O_TAU + 6]
    for j in range(6):
        tau[j] = F[3 + j] - (Jc[0, 3 + j] * W_ff0 + Jc[1, 3 + j] * W_ff1)
    # desired task state (kinematics at y_d)
    ang_d = np.empty(NB)
    org_d = np.empty((NB, 2))
    cpos_d = np.empty((NB, 2))
    Jc_d = np.empty((2, NDOF))
    _kinematics(bd, yd, dyd, ddyd, ang_d, org_d, cpos_d, omg, alp, dorg, ddorg, dcpos, ddcpos, False)
    cx_d, cz_d = _com_jacobian(bd, anc, org_d, cpos_d, mt, Jc_d)
    vx_d = 0.0
    vz_d = 0.0
    for k in range(NDOF):
        vx_d += Jc_d[0, k] * dyd[k]
        vz_d += Jc_d[1, k] * dyd[k]
    shift = 0.0
    swing = int(landing[L_SWING])
    if swing >= 0:
        shift = landing[L_RESIDUAL]
        if landing[L_ADJUST] != 0.0:
            shift += landing[L_B0] * (cx - cx_d) + landing[L_B1] * (vx - vx_d)
        shift = min(max(shift, landing[L_MIN]), landing[L_MAX])
        offset[swing, 0] += landing[L_S] * shift       # 0 at lift-off to the full shift
    out[O_SHIFT] = shift
    err = out[O_ERR:O_ERR + 3]
    err[0], err[1], err[2] = cx - cx_d, cz - cz_d, y[2] - yd[2]
    dv0, dv1, dv2 = vx - vx_d, vz - vz_d, dy[2] - dyd[2]
    Wx = out[O_WX:O_WX + 3]
    for r in range(3):
        Wx[r] = (gains[0, r, 0] * err[0] + gains[0, r, 1] * err[1] + gains[0, r, 2] * err[2]
                 + gains[1, r, 0] * dv0 + gains[1, r, 1] * dv1 + gains[1, r, 2] * dv2)
    w = out[O_W:O_W + 3]
    w[0] = -Wx[0] + W_ff0
    w[1] = weight - Wx[1] + W_ff1
    w[2] = -Wx[2] + W_ff2
    Wint[:, :] = 0.0
    out[O_FOOT:O_FOOT + 3] = 0.0
    Ju = np.empty((3, 3))
    Jl = np.empty((3, 6))
    n = 0
    Jd = np.empty((3, NDOF))
    pose_d = np.empty(3)
    for side in range(2):
        Js = J[side]
        # in task coordinates: J_u = J_b J_x,u^-1, J_l = J_q - J_u J_x,q
        for r in range(3):
            Ju[r, 0] = Js[r, 0]
            Ju[r, 1] = Js[r, 1]
            Ju[r, 2] = Js[r, 2] - ja * Js[r, 0] - jb * Js[r, 1]
            for j in range(6):
                Jl[r, j] = Js[r, 3 + j] - (Ju[r, 0] * Jc[0, 3 + j] + Ju[r, 1] * Jc[1, 3 + j])
        balancing = bal0 if side == 0 else bal1
        if balancing:
            for r in range(3):
                for c in range(3):
                    G[r, 3 * n + c] = Ju[c, r]           # G = [J_u,1^T ... J_u,n^T]
                for j in range(6):
                    out[O_JL + n * 18 + r * 6 + j] = Jl[r, j]
            n += 1
            continue
        _sole(bd, anc, soles, side, ang_d, org_d, Jd, pose_d)
        for r in range(3):
            out[O_FOOT + r] = pose[side, r] - pose_d[r]
        e = np.empty(3)
        de = np.empty(3)
        for r in range(3):
            vf = 0.0
            vfd = 0.0
            for k in range(NDOF):
                vf += Js[r, k] * dy[k]
                vfd += Jd[r, k] * dyd[k]
            e[r] = pose[side, r] - (pose_d[r] + offset[side, r])
            de[r] = vf - vfd
        for r in range(3):
            Wint[side, r] = (gains[2, r, 0] * e[0] + gains[2, r, 1] * e[1] + gains[2, r, 2] * e[2]
                             + gains[3, r, 0] * de[0] + gains[3, r, 1] * de[1] + gains[3, r, 2] * de[2])
        for c in range(3):
            w[c] -= Ju[0, c] * Wint[side, 0] + Ju[1, c] * Wint[side, 1] + Ju[2, c] * Wint[side, 2]
        for j in range(6):
            tau[j] -= Jl[0, j] * Wint[side, 0] + Jl[1, j] * Wint[side, 1] + Jl[2, j] * Wint[side, 2]
    out[O_XD], out[O_XD + 1], out[O_XD + 2], out[O_XD + 3] = cx_d, cz_d, vx_d, vz_d
    return n


@nb.njit(cache=True)
def finish(out, n, W, bal0, W_bal):
    """tau -= sum_k J_l,k^T W_k over the balancing feet (eq. (22)), W (n, 3) their wrenches;
    ``W_bal`` (2, 3): W per foot (zero rows for interaction feet; ``bal0``: the right balances)."""
    for k in range(n):
        for j in range(6):
            s = 0.0
            for r in range(3):
                s += out[O_JL + k * 18 + r * 6 + j] * W[k, r]
            out[O_TAU + j] -= s
    W_bal[:, :] = 0.0
    for k in range(n):
        side = k if (n == 2 or bal0) else 1
        for r in range(3):
            W_bal[side, r] = W[k, r]


def warm_up() -> None:
    """Compile the kernels on the argument types the walking system passes."""
    parents = (-1, 0, 1, 2, 0, 4, 5)
    bd = np.array([[p, 0.0, -0.1, 1.0, 0.0, -0.1, 0.1] for p in parents])
    anc = np.zeros((NB, NB))
    for i in range(NB):
        b = i
        while b >= 0:
            anc[b, i] = 1.0
            b = parents[b]
    soles = np.array([[3.0, 0.0, -0.05], [6.0, 0.0, -0.05]])
    y = np.zeros(9)
    out = np.zeros(O_SIZE)
    com_state(bd, anc, y, y)
    idx = np.arange(9, dtype=np.int32)
    capture_lag(bd, anc, y, y, idx, idx, y, y, 9.81, 0.0, 0.3)
    lnd = np.zeros(L_SIZE)
    lnd[L_SWING] = 1.0
    n = balance(bd, anc, soles, y, y, idx, idx, y, y, y, True, False, np.zeros((2, 3)), np.zeros((4, 3, 3)), 1.0, lnd,
                out, np.zeros((3, 6)), np.zeros((2, 3)))
    finish(out, n, np.zeros((n, 3)), True, np.zeros((2, 3)))
