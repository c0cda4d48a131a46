"""The simulated C-Runner: MuJoCo model + data with named state queries.

Queries return the state at the current time: after :meth:`CRunnerSim.step`
the kinematics are recomputed for the new state (``mj_step2`` then
``mj_step1``), so q, CoM, foot poses and contact wrenches are consistent.

Quantities (SI units): q, theta [rad] in :data:`LINK_JOINTS` order; spring
torque tau = K (theta - q) [N m] (eq. (3)); foot wrench W_C = [f_x, f_z,
tau_y] [N, N, N m] exerted by the floor on the foot, world-aligned axes, the
moment about +y taken at the sole point below the ankle (so the centre of
pressure ahead of that point is p = -tau_y / f_z).

Actuator limits (eq. (7) and the link torque limit) are met where the robot
meets them: the motor torque command is clipped to +-tau_m,max; the drive
cannot push its rotor beyond +-theta_dot_max (at the speed limit, torque in
the direction of motion is cut, braking torque passes); the link torque is
not limited by the mechanism. Every tick a limit is hit is counted in
:attr:`CRunnerSim.limit_counts`, never silent.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from crunner_gym.robot.mjcf import (BASE_JOINTS, FOOT_GEOMS, LINK_JOINTS, ROTOR_JOINTS,
                                    SOLE_SITES, build_mjcf)
from crunner_gym.robot.params import JOINTS, RobotParams, load_robot


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """An evenly strided index array as a slice; other arrays unchanged."""
    step = np.diff(idx)
    if len(idx) > 1 and np.all(step == step[0]) and step[0] > 0:
        return slice(int(idx[0]), int(idx[-1]) + 1, int(step[0]))
    return idx


@dataclass
class LimitCounts:
    """Control ticks at which an actuator limit was met (eq. (7), link torque)."""

    motor_torque: int = 0     # command clipped to +-tau_m,max
    motor_speed: int = 0      # |theta_dot| > theta_dot_max (drive cut torque, or spring drove it past)
    link_torque: int = 0      # |K (theta - q)| > tau_max
    per_joint: dict = field(default_factory=lambda: {k: np.zeros(6, dtype=int)
                                                     for k in ("motor_torque", "motor_speed", "link_torque")})

    def as_dict(self) -> dict:
        return {"motor_torque": self.motor_torque, "motor_speed": self.motor_speed,
                "link_torque": self.link_torque}


class CRunnerSim:
    """MuJoCo plant of the C-Runner SEA biped."""

    def __init__(self, params: RobotParams | None = None, terrain_xml: str = ""):
        self.params = params if params is not None else load_robot()
        self.xml = build_mjcf(self.params, terrain_xml)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
        self.base_qpos = np.array([m.jnt_qposadr[jid(n)] for n in BASE_JOINTS])
        self.base_dof = np.array([m.jnt_dofadr[jid(n)] for n in BASE_JOINTS])
        self.joint_qpos = np.array([m.jnt_qposadr[jid(n)] for n in LINK_JOINTS])
        self.joint_dof = np.array([m.jnt_dofadr[jid(n)] for n in LINK_JOINTS])
        self.rotor_qpos = np.array([m.jnt_qposadr[jid(n)] for n in ROTOR_JOINTS])
        self.rotor_dof = np.array([m.jnt_dofadr[jid(n)] for n in ROTOR_JOINTS])
        self.link_dof = np.concatenate([self.base_dof, self.joint_dof])   # y of eq. (1)
        self.trunk_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        self.foot_geom = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in FOOT_GEOMS])
        robot_geom = m.body_rootid[m.geom_bodyid] == self.trunk_body
        robot_geom[self.foot_geom] = False
        self._is_body_geom = robot_geom                  # per geom: a robot geom other than the feet
        self.sole_site = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in SOLE_SITES])
        a = self.params.actuators
        self.stiffness = np.tile(a.stiffness_Nm_per_rad.as_tuple(), 2)           # K [N m/rad]
        self.damping = np.tile(a.damper_Nms_per_rad.as_tuple(), 2)               # [N m s/rad]
        self.motor_inertia = np.full(6, a.motor_inertia_kgm2)                    # B [kg m^2]
        self.total_mass_kg = float(np.sum(m.body_mass))
        self._torque_max, self._speed_max = a.motor_torque_max_Nm, a.motor_speed_max_rad_s
        self._deflection_max = a.link_torque_max_Nm / self.stiffness   # [rad]
        # strided index sets become slices (views, no copies) in the per-tick drive
        self._rotor_v, self._rotor_p, self._joint_p = (_as_slice(i) for i in (self.rotor_dof, self.rotor_qpos,
                                                                               self.joint_qpos))
        self.limit_counts = LimitCounts()
        self.motor_torque_applied = np.zeros(6)                                  # tau_m [N m]
        self._f6 = np.zeros(6)
        self._jac_com = np.zeros((3, m.nv))
        self._step_split = self.params.simulation.integrator != "RK4"
        mujoco.mj_forward(m, self.data)

    # ---- state setting -------------------------------------------------------------------
    def set_state(self, base: np.ndarray, q: np.ndarray, theta: np.ndarray | None = None,
                  dbase: np.ndarray | None = None, dq: np.ndarray | None = None,
                  dtheta: np.ndarray | None = None) -> None:
        """Set base [x, z, pitch], joints q and rotors theta (default theta = q: springs relaxed)."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[self.base_qpos] = base
        d.qpos[self.joint_qpos] = q
        d.qpos[self.rotor_qpos] = q if theta is None else theta
        for idx, v in ((self.base_dof, dbase), (self.joint_dof, dq), (self.rotor_dof, dtheta)):
            if v is not None:
                d.qvel[idx] = v
        self.motor_torque_applied[:] = 0.0
        self.limit_counts = LimitCounts()
        mujoco.mj_forward(self.model, d)

    # ---- stepping ------------------------------------------------------------------------
    def drive(self, tau_m_cmd: np.ndarray) -> np.ndarray:
        """Motor drive: torque saturation and speed limiter; counts limit ticks. Returns tau_m."""
        cmd = np.asarray(tau_m_cmd, dtype=float)
        if cmd.shape != (6,) or not np.isfinite(cmd).all():
            raise ValueError(f"motor torque must be 6 finite numbers, got {tau_m_cmd!r}")
        tau_m = np.clip(cmd, -self._torque_max, self._torque_max)
        d, counts = self.data, self.limit_counts
        dtheta = d.qvel[self._rotor_v]
        over_speed = np.abs(dtheta) > self._speed_max
        over_link = np.abs(d.qpos[self._rotor_p] - d.qpos[self._joint_p]) > self._deflection_max
        sat = tau_m != cmd
        if over_speed.any():
            tau_m[over_speed & (tau_m * dtheta > 0.0)] = 0.0    # the drive cannot push faster
            counts.motor_speed += 1
            counts.per_joint["motor_speed"] += over_speed
        if sat.any():
            counts.motor_torque += 1
            counts.per_joint["motor_torque"] += sat
        if over_link.any():
            counts.link_torque += 1
            counts.per_joint["link_torque"] += over_link
        return tau_m

    def step(self, tau_m_cmd: np.ndarray, n_substeps: int = 1) -> None:
        """Advance the physics by ``n_substeps`` timesteps holding the motor torque command."""
        m, d = self.model, self.data
        for _ in range(n_substeps):
            self.motor_torque_applied[:] = self.drive(tau_m_cmd)
            d.ctrl[:] = self.motor_torque_applied
            if self._step_split:
                mujoco.mj_step2(m, d)
                mujoco.mj_step1(m, d)
            else:
                mujoco.mj_step(m, d)
                mujoco.mj_forward(m, d)

    # ---- named queries -------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def q(self) -> np.ndarray:
        """Link joint angles [rad]."""
        return self.data.qpos[self.joint_qpos].copy()

    def dq(self) -> np.ndarray:
        return self.data.qvel[self.joint_dof].copy()

    def theta(self) -> np.ndarray:
        """Motor (rotor) positions [rad], link-side referred."""
        return self.data.qpos[self.rotor_qpos].copy()

    def dtheta(self) -> np.ndarray:
        return self.data.qvel[self.rotor_dof].copy()

    def spring_torque(self) -> np.ndarray:
        """tau = K (theta - q) [N m], eq. (3); the parallel damper is reported by damper_torque()."""
        d = self.data
        return self.stiffness * (d.qpos[self.rotor_qpos] - d.qpos[self.joint_qpos])

    def damper_torque(self) -> np.ndarray:
        """Parallel damper torque D (theta_dot - q_dot) [N m] on the link (zero unless enabled)."""
        d = self.data
        return self.damping * (d.qvel[self.rotor_dof] - d.qvel[self.joint_dof])

    def base_pose(self) -> np.ndarray:
        """[x, z, pitch] of the base (hip axis) [m, m, rad]."""
        return self.data.qpos[self.base_qpos].copy()

    def base_velocity(self) -> np.ndarray:
        return self.data.qvel[self.base_dof].copy()

    def y(self) -> np.ndarray:
        """Link-side configuration y = [x, z, pitch, q] of eq. (1)."""
        return np.concatenate([self.base_pose(), self.q()])

    def dy(self) -> np.ndarray:
        return self.data.qvel[self.link_dof].copy()

    def com(self) -> np.ndarray:
        """Whole-robot CoM [x, z] [m]."""
        return self.data.subtree_com[self.trunk_body][[0, 2]].copy()

    def com_velocity(self) -> np.ndarray:
        """Whole-robot CoM velocity [x, z] [m/s]."""
        mujoco.mj_jacSubtreeCom(self.model, self.data, self._jac_com, self.trunk_body)
        return (self._jac_com @ self.data.qvel)[[0, 2]]

    def foot_pose(self, side: int) -> np.ndarray:
        """Sole point below the ankle of foot ``side`` (0 right, 1 left): [x, z, pitch]."""
        d = self.data
        s = self.sole_site[side]
        R = d.site_xmat[s].reshape(3, 3)
        return np.array([d.site_xpos[s, 0], d.site_xpos[s, 2], np.arctan2(R[0, 2], R[0, 0])])

    def foot_wrenches(self) -> np.ndarray:
        """Contact wrenches W_C = [f_x, f_z, tau_y] on the right and left foot, shape (2, 3)."""
        m, d = self.model, self.data
        # after mj_step1 the contacts are the new state's but efc_force is still the last
        # solve's (for the old contact set): recompute the constraint forces of this state
        mujoco.mj_fwdActuation(m, d)
        mujoco.mj_fwdAcceleration(m, d)
        mujoco.mj_fwdConstraint(m, d)
        W = np.zeros((2, 3))
        for i in range(d.ncon):
            c = d.contact[i]
            for side in (0, 1):
                g = self.foot_geom[side]
                if c.geom1 == g or c.geom2 == g:
                    mujoco.mj_contactForce(m, d, i, self._f6)
                    f = c.frame.reshape(3, 3).T @ self._f6[:3]   # force of geom1 on geom2, world axes
                    if c.geom1 == g:
                        f = -f
                    r = c.pos - d.site_xpos[self.sole_site[side]]
                    W[side] += (f[0], f[2], r[2] * f[0] - r[0] * f[2])
        return W

    def in_contact(self) -> np.ndarray:
        """Per foot (right, left): touching the floor."""
        con = self.data.contact[: self.data.ncon]
        return np.array([bool(np.any((con.geom1 == g) | (con.geom2 == g))) for g in self.foot_geom])

    def non_foot_contact(self) -> bool:
        """Any robot part other than a foot touching the floor or terrain (a fall)."""
        n, con = self.data.ncon, self.data.contact
        return n > 0 and bool(self._is_body_geom[con.geom1[:n]].any() or self._is_body_geom[con.geom2[:n]].any())

    def fallen(self, base_height_min_m: float) -> bool:
        """A fall: a non-foot contact, the base (hip axis) below ``base_height_min_m`` [m]
        (``configs/walking.yaml``'s ``fall``), or a non-finite state (the simulation diverged)."""
        d = self.data
        return (self.non_foot_contact() or not float(d.qpos[self.base_qpos[1]]) >= base_height_min_m
                or not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()))

    def motor_power(self) -> np.ndarray:
        """Motor mechanical power theta_dot * tau_m [W] per joint."""
        return self.dtheta() * self.motor_torque_applied

    def link_power(self) -> np.ndarray:
        """Link-side power q_dot * tau [W] per joint."""
        return self.dq() * self.spring_torque()

    def energy(self) -> float:
        """Total mechanical energy [J]: kinetic (links + rotors) + gravity + springs."""
        mujoco.mj_energyPos(self.model, self.data)
        mujoco.mj_energyVel(self.model, self.data)
        return float(self.data.energy.sum())


JOINT_INDEX = {name: i for i, name in enumerate(LINK_JOINTS)}
__all__ = ["CRunnerSim", "LimitCounts", "JOINTS", "JOINT_INDEX"]
