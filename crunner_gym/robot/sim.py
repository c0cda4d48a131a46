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

Non-idealities (:mod:`crunner_gym.robot.realism`, off by default): with a ``realism`` that
has them, the command passes the delay line and the torque lag before the drive limits, rotor
friction acts through ``qfrc_applied`` on the rotor dofs, and :meth:`CRunnerSim.sensed` (what
the controller reads) is the measured state instead of the true one. Off, none of it runs.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass, field

import mujoco
import numpy as np

from crunner_gym.fast import plant
from crunner_gym.fast import tick as kernels
from crunner_gym.robot.mjcf import (BASE_JOINTS, FOOT_GEOMS, LINK_JOINTS, ROTOR_JOINTS,
                                    SOLE_SITES, build_mjcf)
from crunner_gym.robot.params import JOINTS, RobotParams, load_robot
from crunner_gym.robot.realism import Actuation, Realism, Sensors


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

    def __init__(self, params: RobotParams | None = None, terrain_xml: str = "", realism: Realism | None = None,
                 seed: int = 0):
        """``realism``: the non-idealities (default none); ``seed``: of their noise (:meth:`seed_realism`)."""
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
        self.limit_counts = LimitCounts()
        self.motor_torque_applied = np.zeros(6)                                  # tau_m [N m]
        self._f6 = np.zeros(6)
        self._jac_com = np.zeros((3, m.nv))
        self._step_split = self.params.simulation.integrator != "RK4"
        self._base_z_adr = int(self.base_qpos[1])
        self._no_geoms = np.zeros((0, 2), dtype=np.int32)
        self._geom_view = None
        self._geom_checks = 0
        self._views = None
        self._header = None          # (MjData, time and ncon views) of loop_views
        self.realism = realism if realism is not None else Realism()
        self.actuation = Actuation(self.realism, m.opt.timestep) if self.realism.actuates else None
        self.sensors = Sensors(self.realism, m.nq, m.nv, self.base_qpos, self.base_dof, self.joint_qpos,
                               self.rotor_qpos, self.stiffness, m.opt.timestep, seed) if self.realism.senses else None
        mujoco.mj_forward(m, self.data)

    def seed_realism(self, seed: int) -> None:
        """Restart the sensing noise from ``seed`` (nothing to seed without sensing noise)."""
        if self.sensors is not None:
            self.sensors.seed(seed)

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
        if self.actuation is not None:
            self.actuation.reset()
        mujoco.mj_forward(self.model, d)

    # ---- stepping ------------------------------------------------------------------------
    def drive(self, tau_m_cmd: np.ndarray) -> np.ndarray:
        """Motor drive: torque saturation and speed limiter; counts limit ticks. Returns tau_m
        (compiled: :func:`crunner_gym.fast.tick.drive`)."""
        cmd = np.asarray(tau_m_cmd, dtype=float)
        tau_m = np.empty(6)
        _, qpos, qvel, _ = self._arrays()
        pj = self.limit_counts.per_joint
        flags = -1 if cmd.shape != (6,) else kernels.drive(
            cmd, qpos, qvel, self.rotor_qpos, self.rotor_dof, self.joint_qpos, self._torque_max, self._speed_max,
            self._deflection_max, pj["motor_torque"], pj["motor_speed"], pj["link_torque"], tau_m)
        if flags:
            self._count(flags, tau_m_cmd)
        return tau_m

    def _count(self, flags: int, tau_m_cmd) -> None:
        """The limit ticks of the drive's ``flags`` (:func:`crunner_gym.fast.tick.drive`); a
        ValueError for a command that was not finite."""
        if flags < 0:
            raise ValueError(f"motor torque must be 6 finite numbers, got {tau_m_cmd!r}")
        self.add_limit_ticks(flags & 1, (flags >> 1) & 1, (flags >> 2) & 1)

    def _arrays(self) -> tuple[mujoco.MjData, np.ndarray, np.ndarray, np.ndarray]:
        """(data, qpos, qvel, ctrl): MjData's arrays as views made once (each attribute access
        makes a new view, ~0.3 us); made again for another MjData (a copy, an unpickled sim)."""
        views = self._views
        if views is None or views[0] is not self.data:
            d = self.data
            views = self._views = (d, d.qpos, d.qvel, d.ctrl)
        return views

    def step(self, tau_m_cmd: np.ndarray, n_substeps: int = 1) -> None:
        """Advance the physics by ``n_substeps`` timesteps holding the motor torque command.

        Without actuator non-idealities and with a split integrator (the default), each step is
        one compiled call (:func:`crunner_gym.fast.plant.drive_step`: the drive limits of
        :meth:`drive`, then ``mj_step2`` and ``mj_step1`` through MuJoCo's C API)."""
        m = self.model
        d, qpos, qvel, ctrl = self._arrays()
        act = self.actuation
        if act is None and self._step_split:
            cmd = np.asarray(tau_m_cmd, dtype=float)
            if cmd.shape != (6,):
                raise ValueError(f"motor torque must be 6 finite numbers, got {tau_m_cmd!r}")
            pj = self.limit_counts.per_joint
            applied = self.motor_torque_applied
            for _ in range(n_substeps):
                flags = plant.drive_step(cmd, qpos, qvel, self.rotor_qpos, self.rotor_dof, self.joint_qpos,
                                         self._torque_max, self._speed_max, self._deflection_max, pj["motor_torque"],
                                         pj["motor_speed"], pj["link_torque"], applied, ctrl, m._address, d._address)
                if flags:
                    self._count(flags, tau_m_cmd)
            return
        for _ in range(n_substeps):
            if act is None:
                applied = self.drive(tau_m_cmd)
            else:               # delay line and torque lag before the drive; friction on the rotors
                applied = self.drive(act.command(tau_m_cmd))
                if act.has_friction:
                    d.qfrc_applied[self.rotor_dof] = act.friction(qvel, self.rotor_dof)
            self.motor_torque_applied[:] = applied
            ctrl[:] = applied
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

    def sensed(self) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) as the controller's sensors read them: the simulation's own arrays, or
        with sensing non-idealities their measured copies (fresh noise each call: one call a tick)."""
        _, qpos, qvel, _ = self._arrays()
        if self.sensors is None:
            return qpos, qvel
        return self.sensors.read(qpos, qvel)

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
        n = self.data.ncon
        out = np.zeros(2, dtype=bool)
        if n:
            kernels.feet_in_contact(self._contact_geoms(n), self.foot_geom, out)
        return out

    def non_foot_contact(self) -> bool:
        """Any robot part other than a foot touching the floor or terrain (a fall)."""
        n, con = self.data.ncon, self.data.contact
        return n > 0 and bool(self._is_body_geom[con.geom1[:n]].any() or self._is_body_geom[con.geom2[:n]].any())

    def fallen(self, base_height_min_m: float) -> bool:
        """A fall: a non-foot contact, the base (hip axis) below ``base_height_min_m`` [m]
        (``configs/walking.yaml``'s ``fall``), or a non-finite state (the simulation diverged);
        compiled (:func:`crunner_gym.fast.tick.fallen`)."""
        d, qpos, qvel, _ = self._arrays()
        n = d.ncon
        g = self._contact_geoms(n) if n else self._no_geoms
        return kernels.fallen(qpos, qvel, g, n, self._is_body_geom, self._base_z_adr, float(base_height_min_m))

    def _contact_geoms(self, n: int) -> np.ndarray:
        """The geom pairs (n, 2) of the current contacts, n > 0 (:meth:`_geom_pairs`' first n)."""
        return self._geom_pairs()[:n]

    def _geom_pairs(self) -> np.ndarray | None:
        """The contacts' geom pairs, without building MuJoCo's contact list objects (two of them
        cost ~5 us a tick): the list lives at the start of MjData's arena, a fixed address, so
        one strided view over the arena (as many rows as it holds; the first ``ncon`` are the
        contacts') serves every tick. The address is checked again every 1024 calls and the view
        rebuilt if it ever moved. None before there was a contact to take the view from."""
        d = self.data
        view = self._geom_view
        self._geom_checks += 1
        if view is None or view[0] is not d or (self._geom_checks & 1023 == 0 and d.ncon and
                                                d.contact.geom.__array_interface__["data"][0] != view[1]):
            if not d.ncon:
                return None
            g = d.contact.geom                         # (ncon, 2) view, row stride sizeof(mjContact)
            ptr, stride = g.__array_interface__["data"][0], g.strides[0]
            rows = max((int(d.narena) - stride) // stride, 1)
            buf = (ctypes.c_byte * (rows * stride)).from_address(ptr)
            arr = np.lib.stride_tricks.as_strided(np.frombuffer(buf, dtype=np.int32), (rows, 2), (stride, g.strides[1]))
            view = self._geom_view = (d, ptr, arr, buf)
        return view[2]

    def loop_views(self) -> tuple | None:
        """The plant's arguments of the compiled loop (:func:`crunner_gym.fast.loop.run`'s
        ``m_addr`` to ``base_z_adr``), or None where this sim does not step through
        :func:`crunner_gym.fast.plant.drive_step` (actuator non-idealities, sensing noise, the RK4
        integrator) or before the first contact (:meth:`_geom_pairs`). ``time_v``, ``ncon_v``:
        one-element views onto mjData's ``time`` and ``ncon`` (``mjdata.h``: ``time`` just before
        ``energy``, ``ncon`` just after the ``timer`` array), made once per MjData and checked
        against the bindings' values, the time by a value written through the bindings and read
        through the view."""
        if self.actuation is not None or self.sensors is not None or not self._step_split:
            return None
        d, qpos, qvel, ctrl = self._arrays()
        header = self._header
        if header is None or header[0] is not d:
            energy = d.energy.__array_interface__["data"][0]
            timer = d.timer.duration
            ncon_addr = timer.__array_interface__["data"][0] + timer.strides[0] * timer.shape[0]
            time_v = np.frombuffer((ctypes.c_double * 1).from_address(energy - 8), dtype=np.float64)
            ncon_v = np.frombuffer((ctypes.c_int32 * 1).from_address(ncon_addr), dtype=np.int32)
            t = d.time
            d.time = t + 1234.5
            ok = time_v[0] == d.time
            d.time = t
            if not (ok and time_v[0] == d.time and ncon_v[0] == d.ncon):
                raise RuntimeError(f"mjData's header is not at the layout crunner_gym reads (mujoco {mujoco.__version__})")
            header = self._header = (d, time_v, ncon_v)
        geoms = self._geom_pairs()
        if geoms is None:
            return None
        return (self.model._address, d._address, qpos, qvel, ctrl, d.xfrc_applied, header[1], header[2], geoms,
                self._is_body_geom, self._base_z_adr)

    def loop_drive(self) -> tuple:
        """The drive's arguments of the compiled loop (``rotor_p`` to ``applied``)."""
        pj = self.limit_counts.per_joint
        return (self.rotor_qpos, self.rotor_dof, self.joint_qpos, self.joint_dof, self._torque_max, self._speed_max,
                self._deflection_max, pj["motor_torque"], pj["motor_speed"], pj["link_torque"],
                self.motor_torque_applied)

    def add_limit_ticks(self, torque: int, speed: int, link: int) -> None:
        """Add limit ticks counted elsewhere (the compiled loop's) to :attr:`limit_counts`."""
        c = self.limit_counts
        c.motor_torque += torque
        c.motor_speed += speed
        c.link_torque += link

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_geom_view"] = None             # views into this MjData's memory: made again on use
        state["_views"] = None
        state["_header"] = None
        return state

    def motor_power(self) -> np.ndarray:
        """Motor mechanical power theta_dot * tau_m [W] per joint."""
        return self.dtheta() * self.motor_torque_applied

    def friction_torque(self) -> np.ndarray:
        """Rotor friction torque [N m] per joint acting this tick (zero without motor friction)."""
        return np.zeros(6) if self.actuation is None else self.actuation.friction_Nm.copy()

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
