"""Passivity-based balancer, eq. (18)-(22), planar (paper sec. VI, after ref. [3]).

Coordinates. The task coordinates are x = [x_CoM, z_CoM, pitch_base]; the
velocities v = [v_x; dq] = T dy with v_x = J_x dy (J_x: CoM Jacobian and the
base pitch row) replace dy = [dx_b, dz_b, dpitch, dq]. In these coordinates
the gravity force is [m g_0; 0] (g_0 = [0, g, 0]), a joint torque acts only
on the dq rows, and a contact Jacobian J_C becomes J_C T^-1 = [J_u, J_l]:

    J_u = J_C,base J_x,u^-1            (foot <- CoM/pitch, joints fixed)
    J_l = J_C,q - J_u J_x,l            (foot <- joints, CoM/pitch fixed).

Control law, eq. (19): the upper rows give the wrench about the CoM that the
balancing feet must produce, eq. (21),

    J_bal,u^T W_bal = m g_0 - W_x - J_int,u^T W_int + W_ff,

which the QP of eq. (20) distributes subject to eq. (6)
(:class:`~crunner_gym.control.wrench_qp.WrenchQP`); the lower rows give the
link torques, eq. (22),

    tau = -J_bal,l^T W_bal - J_int,l^T W_int + tau_ff.

Wrench convention: W_bal is the floor's wrench on each balancing foot,
[f_x, f_z, tau_y] at its sole point (that of :mod:`crunner_gym.control.contact`),
so eq. (6) applies to it directly. The compliances are

    W_x   = K_CoM (x - x_d) + D_CoM (v_x - v_x,d)        (CoM and base pitch)
    W_int = K_F (x_F - x_F,d) + D_F (v_F - v_F,d)        (a foot in interaction mode),

and the feedforward is PD+-like: [W_ff; tau_ff] = T^-T (M(y) ddy_d + C(y, dy_d) dy_d),
i.e. the desired motion's inertial forces in the new coordinates (zero at rest).

The controller's model is the Pinocchio link model; it reads only what the
robot measures (y, dy) plus the reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from crunner_gym.control import stiffness
from crunner_gym.control.params import BalancerConfig, ControllerConfig
from crunner_gym.control.wrench_qp import WrenchQP
from crunner_gym.primitives.reference import Reference
from crunner_gym.robot.params import RobotParams
from crunner_gym.robot.pinocchio_model import frame_id, planar_jacobian

SOLE_FRAMES = ("sole_r", "sole_l")


@dataclass(frozen=True)
class ComplianceGains:
    """K_CoM, D_CoM of W_x and K_F, D_F of W_int (each 3x3, SI units as in eq. (18))."""

    K_com: np.ndarray
    D_com: np.ndarray
    K_foot: np.ndarray
    D_foot: np.ndarray


@dataclass(frozen=True)
class BalancerOutput:
    tau: np.ndarray          # (6,) desired link torques, eq. (22) [N m]
    W_bal: np.ndarray        # (2, 3) commanded wrenches of the balancing feet (zero rows: interaction)
    W_int: np.ndarray        # (2, 3) interaction compliance wrenches (zero rows: balancing)
    W_x: np.ndarray          # (3,) CoM/pitch compliance wrench [N, N, N m]
    com_error: np.ndarray    # (3,) x - x_d [m, m, rad]
    feasible: bool           # False: eq. (21) unattainable under eq. (6); W_bal is the QP fallback
    residual: np.ndarray     # (3,) J_bal,u^T W_bal - (requested CoM wrench) [N, N, N m]


def task_state(model: pin.Model, data: pin.Data, y: np.ndarray, dy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Task coordinates x = [x_CoM, z_CoM, pitch] and their velocity v_x (forward kinematics at y, dy)."""
    c = pin.centerOfMass(model, data, y, dy)
    v = data.vcom[0]
    return np.array([c[0], c[2], y[2]]), np.array([v[0], v[2], dy[2]])


def sole_pose(data: pin.Data, fid: int) -> np.ndarray:
    """[x, z, pitch] of a sole frame (after updateFramePlacements)."""
    M = data.oMf[fid]
    R = M.rotation
    return np.array([M.translation[0], M.translation[2], np.arctan2(R[0, 2], R[0, 0])])


class Balancer:
    """Eq. (18)-(22) for the planar C-Runner; :meth:`compute` once per control tick.

    State: only the QP's warm-start workspaces and the Pinocchio data buffers.
    """

    def __init__(self, config: ControllerConfig, robot: RobotParams, model: pin.Model):
        self.config: BalancerConfig = config.balancer
        self.model = model
        self.data = model.createData()
        self.data_ref = model.createData()
        self.mass_kg = float(sum(inertia.mass for inertia in model.inertias))
        self.weight_N = -self.mass_kg * float(model.gravity.linear[2])      # m g [N]
        self.soles = tuple(frame_id(model, name) for name in SOLE_FRAMES)
        c = config.contact
        self.contact = c.model(robot.foot)
        qp = self.config.qp
        self.qp = WrenchQP(self.contact, qp.wrench_weights, qp.fallback_task_weights, qp.fallback_regularization)
        self._m_g0 = np.array([0.0, self.weight_N, 0.0])                   # m g_0 of eq. (19)

    def compute(self, y: np.ndarray, dy: np.ndarray, ref: Reference, gains: ComplianceGains) -> BalancerOutput:
        """Desired link torques for the measured state (y, dy) [SI] and the reference sample."""
        model, data = self.model, self.data
        y = np.asarray(y, dtype=float)
        dy = np.asarray(dy, dtype=float)
        if y.shape != (9,) or dy.shape != (9,) or not (np.isfinite(y).all() and np.isfinite(dy).all()):
            raise ValueError("y and dy must be finite vectors of length 9")

        # PD+ feedforward in the new coordinates: F = M(y) ddy_d + C(y, dy_d) dy_d
        F = pin.rnea(model, data, y, ref.dy, ref.ddy) - pin.computeGeneralizedGravity(model, data, y)

        # measured task state and Jacobians (Pinocchio model at y)
        x, v_x = task_state(model, data, y, dy)
        J_com = pin.jacobianCenterOfMass(model, data, y, False)
        pin.computeJointJacobians(model, data, y)
        pin.updateFramePlacements(model, data)
        J_x = np.vstack([J_com[[0, 2]], np.eye(1, 9, 2)])
        Jxu_inv = np.linalg.inv(J_x[:, :3])
        J_xl = J_x[:, 3:]
        W_ff = Jxu_inv.T @ F[:3]
        tau = F[3:] - J_xl.T @ W_ff                                     # tau_ff

        # desired task state and sole poses (kinematics at y_d)
        x_d, v_x_d = task_state(model, self.data_ref, ref.y, ref.dy)
        if not all(ref.balancing):
            pin.computeJointJacobians(model, self.data_ref, ref.y)
            pin.updateFramePlacements(model, self.data_ref)
        W_x = gains.K_com @ (x - x_d) + gains.D_com @ (v_x - v_x_d)

        w = self._m_g0 - W_x + W_ff
        W_int = np.zeros((2, 3))
        bal_u, bal_l = [], []
        for side, fid in enumerate(self.soles):
            J = planar_jacobian(model, data, fid)
            J_u, J_l = stiffness.in_task_coordinates(J_x, J)
            if ref.balancing[side]:
                bal_u.append(J_u)
                bal_l.append(J_l)
                continue
            x_f_d = sole_pose(self.data_ref, fid) + ref.foot_offset[side]
            v_f_d = planar_jacobian(model, self.data_ref, fid) @ ref.dy
            W_int[side] = gains.K_foot @ (sole_pose(data, fid) - x_f_d) + gains.D_foot @ (J @ dy - v_f_d)
            w -= J_u.T @ W_int[side]
            tau -= J_l.T @ W_int[side]

        G = np.hstack([J_u.T for J_u in bal_u])
        W_des = ref.wrenches[[s for s in (0, 1) if ref.balancing[s]]]
        res = self.qp.solve(G, w, W_des)
        W_bal = np.zeros((2, 3))
        for k, side in enumerate(s for s in (0, 1) if ref.balancing[s]):
            W_bal[side] = res.W[k]
            tau -= bal_l[k].T @ res.W[k]
        return BalancerOutput(tau, W_bal, W_int, W_x, x - x_d, res.feasible, res.residual)


def compliance_gains(config: BalancerConfig, model: pin.Model, y: np.ndarray,
                     balancing: tuple[bool, bool], springs: np.ndarray) -> ComplianceGains:
    """Gains of eq. (18) for the posture ``y`` and the contact state ``balancing``.

    K_CoM: the intrinsic stiffness of eq. (25) (one foot balancing) or (26) (both),
    as the paper proposes, when ``config.com_stiffness == "intrinsic"``; else the
    configured diagonal. D_CoM: the generalized-eigenvalue design on the Cartesian
    mass of eq. (29) with ratio ``config.com_damping_ratio``. Swing foot: diagonal.
    """
    data = model.createData()
    if all(balancing):
        stance = "both"
    elif any(balancing):
        stance = "r" if balancing[0] else "l"
    else:
        raise ValueError("at least one foot must balance")
    xi = config.com_damping_ratio
    if config.com_stiffness == "intrinsic":
        K, D = stiffness.intrinsic_com_impedance(model, data, y, springs, stance, xi)
    else:
        K = np.diag(config.com_stiffness_diag)
        D = stiffness.modal_damping(K, stiffness.cartesian_mass_com(model, data, y, stance), xi)
    return ComplianceGains(K, D, np.diag(config.foot_stiffness_diag), np.diag(config.foot_damping_diag))
