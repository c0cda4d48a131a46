"""The 1 kHz tick as it was before it was compiled (NumPy, SciPy, Pinocchio): the oracle that
tests/test_fast_tick.py holds the compiled tick (crunner_gym.fast) against. Test code only."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.interpolate import BSpline

from crunner_gym.control import stiffness
from crunner_gym.primitives.reference import mirror
from crunner_gym.robot.pinocchio_model import frame_id, planar_jacobian

LEFT = 1


def beta(t_start, t_end, t):
    """eq. (14)'s blend weight with SciPy's B-spline (as blend.BlendWeight was)."""
    control, degree = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]), 3
    inner = np.linspace(t_start, t_end, len(control) - degree - 1 + 2)[1:-1]
    knots = np.concatenate([[t_start] * (degree + 1), inner, [t_end] * (degree + 1)])
    b = BSpline(knots, control, degree, extrapolate=False)
    if t <= t_start:
        return 1.0, 0.0, 0.0
    if t >= t_end:
        return 0.0, 0.0, 0.0
    return float(b(t)), float(b.derivative(1)(t)), float(b.derivative(2)(t))


def blend(w, a, b):
    w, dw, ddw = w
    (ya, dya, ddya), (yb, dyb, ddyb) = a, b
    diff, ddiff = ya - yb, dya - dyb
    return yb + w * diff, dyb + w * ddiff + dw * diff, ddyb + w * (ddya - ddyb) + 2.0 * dw * ddiff + ddw * diff


def pattern_sample(pg, t_s):
    """PatternGenerator.sample in NumPy from the generator's state: (y, dy, ddy, W, dtau, ddtau, balancing)."""
    t_step = min(max(t_s - pg._t0, 0.0), pg._new.duration_s)
    b = beta(0.0, pg._new.t_ssp_s, t_step)
    a, n = pg._old.sample(t_step), pg._new.sample(t_step)
    if pg._old is pg._new:
        y, dy, ddy, W = n.y.copy(), n.dy.copy(), n.ddy.copy(), n.wrenches.copy()
        dtau, ddtau = n.dtau, n.ddtau
    else:
        y, dy, ddy = blend(b, (a.y, a.dy, a.ddy), (n.y, n.dy, n.ddy))
        W = b[0] * a.wrenches + (1.0 - b[0]) * n.wrenches
        _, dtau, ddtau = blend(b, (a.tau, a.dtau, a.ddtau), (n.tau, n.dtau, n.ddtau))
    shift = pg._anchor_to - pg._anchor_from
    y[:2] += pg._anchor_to - b[0] * shift
    dy[:2] -= b[1] * shift
    ddy[:2] -= b[2] * shift
    balancing = (True, not t_step < pg._new.t_ssp_s)
    if pg.stance == LEFT:
        y, dy, ddy, W, dtau, ddtau = (mirror(v) for v in (y, dy, ddy, W, dtau, ddtau))
        balancing = balancing[::-1]
    return y, dy, ddy, W, dtau, ddtau, balancing


def reference_com(model, data, y, dy):
    c = pin.centerOfMass(model, data, y, dy)
    return c[[0, 2]], float(data.vcom[0][0])


def landing_shift(walker, ref_y, ref_dy, model, data):
    """Eq. (17) + residual with Pinocchio's CoM of the reference and MuJoCo's of the robot."""
    a = walker.config.adjustment
    shift = walker.residual_m
    if walker.planner.adjusts_landing:
        c_d, v_d = reference_com(model, data, ref_y, ref_dy)
        shift += a.b0 * (walker.sim.com()[0] - c_d[0]) + a.b1 * (walker.sim.com_velocity()[0] - v_d)
    return float(np.clip(shift, -a.max_m, a.max_m))


def _task_state(model, data, y, dy):
    c = pin.centerOfMass(model, data, y, dy)
    v = data.vcom[0]
    return np.array([c[0], c[2], y[2]]), np.array([v[0], v[2], dy[2]])


def _sole_pose(data, fid):
    M = data.oMf[fid]
    R = M.rotation
    return np.array([M.translation[0], M.translation[2], np.arctan2(R[0, 2], R[0, 0])])


class Balancer:
    """Eq. (18)-(22) on Pinocchio with NumPy glue (as control.balancer.Balancer was), its own QP."""

    def __init__(self, model, weight_N, qp):
        self.model, self.qp = model, qp
        self.data, self.data_ref = model.createData(), model.createData()
        self.soles = tuple(frame_id(model, n) for n in ("sole_r", "sole_l"))
        self.m_g0 = np.array([0.0, weight_N, 0.0])

    def compute(self, y, dy, ref_y, ref_dy, ref_ddy, wrenches, balancing, foot_offset, gains):
        model, data = self.model, self.data
        F = pin.rnea(model, data, y, ref_dy, ref_ddy) - pin.computeGeneralizedGravity(model, data, y)
        x, v_x = _task_state(model, data, y, dy)
        J_com = pin.jacobianCenterOfMass(model, data, y, False)
        pin.computeJointJacobians(model, data, y)
        pin.updateFramePlacements(model, data)
        J_x = np.vstack([J_com[[0, 2]], np.eye(1, 9, 2)])
        Jxu_inv = np.linalg.inv(J_x[:, :3])
        W_ff = Jxu_inv.T @ F[:3]
        tau = F[3:] - J_x[:, 3:].T @ W_ff
        x_d, v_x_d = _task_state(model, self.data_ref, ref_y, ref_dy)
        if not all(balancing):
            pin.computeJointJacobians(model, self.data_ref, ref_y)
            pin.updateFramePlacements(model, self.data_ref)
        W_x = gains.K_com @ (x - x_d) + gains.D_com @ (v_x - v_x_d)
        w = self.m_g0 - W_x + W_ff
        W_int = np.zeros((2, 3))
        bal_u, bal_l = [], []
        for side, fid in enumerate(self.soles):
            J = planar_jacobian(model, data, fid)
            J_u, J_l = stiffness.in_task_coordinates(J_x, J)
            if balancing[side]:
                bal_u.append(J_u)
                bal_l.append(J_l)
                continue
            x_f_d = _sole_pose(self.data_ref, fid) + foot_offset[side]
            v_f_d = planar_jacobian(model, self.data_ref, fid) @ ref_dy
            W_int[side] = gains.K_foot @ (_sole_pose(data, fid) - x_f_d) + gains.D_foot @ (J @ dy - v_f_d)
            w -= J_u.T @ W_int[side]
            tau -= J_l.T @ W_int[side]
        G = np.hstack([J_u.T for J_u in bal_u])
        res = self.qp.solve(G, w, wrenches[[s for s in (0, 1) if balancing[s]]])
        W_bal = np.zeros((2, 3))
        for k, side in enumerate(s for s in (0, 1) if balancing[s]):
            W_bal[side] = res.W[k]
            tau -= bal_l[k].T @ res.W[k]
        return tau, W_bal, W_int, W_x, x - x_d, res.feasible


def sea(gains, K, B, torque_max, speed_max, dt, integral, tau_d, q, dq, theta, dtheta, dtau_d, ddtau_d, ddq_d):
    """Eq. (30)-(31) in NumPy (as control.sea.SeaCascade.compute was); updates ``integral``."""
    Kinv = 1.0 / K
    theta_d = Kinv * tau_d + q
    dtheta_d = dq if dtau_d is None else Kinv * dtau_d + dq
    ddtheta_d = (0.0 if ddtau_d is None else Kinv * ddtau_d) + (0.0 if ddq_d is None else ddq_d)
    v_c = (gains.K_P * (theta_d - theta) + dtheta_d).clip(-speed_max, speed_max)
    e_v = v_c - dtheta
    tau_m = gains.K_VP * e_v + gains.K_VI * integral + B * ddtheta_d + tau_d
    clipped = tau_m.clip(-torque_max, torque_max)
    grow = (clipped == tau_m) | (np.sign(e_v) != np.sign(tau_m))
    integral += np.where(grow, e_v * dt, 0.0)
    return clipped


def drive(sim, cmd):
    """The drive limits in NumPy (as robot.sim.CRunnerSim.drive was): (tau_m, over speed, saturated, over link)."""
    d = sim.data
    tau_m = np.clip(cmd, -sim._torque_max, sim._torque_max)
    dtheta = d.qvel[sim.rotor_dof]
    over_speed = np.abs(dtheta) > sim._speed_max
    over_link = np.abs(d.qpos[sim.rotor_qpos] - d.qpos[sim.joint_qpos]) > sim._deflection_max
    sat = tau_m != cmd
    tau_m[over_speed & (tau_m * dtheta > 0.0)] = 0.0
    return tau_m, over_speed, sat, over_link


def fallen(sim, base_height_min_m):
    d = sim.data
    n, con = d.ncon, d.contact
    non_foot = n > 0 and bool(sim._is_body_geom[con.geom1[:n]].any() or sim._is_body_geom[con.geom2[:n]].any())
    return (non_foot or not float(d.qpos[sim.base_qpos[1]]) >= base_height_min_m
            or not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()))


def in_contact(sim):
    con = sim.data.contact[: sim.data.ncon]
    return np.array([bool(np.any((con.geom1 == g) | (con.geom2 == g))) for g in sim.foot_geom])
