"""Planar rigid-body dynamics of the C-Runner link side, eq. (1)-(2), for primitives and the OCP.

The kinematic tree, masses, CoM levers and pitch inertias are read from the
reduced Pinocchio model (:func:`crunner_gym.robot.pinocchio_model.build_link_model`),
in which the rotor bodies are already locked into their parent links, so the
numbers agree exactly with Pinocchio and MuJoCo. y = [x, z, pitch, q(6)]
(eq. (1)), q in ``LINK_JOINTS`` order; all hinges about +y.

The formulas are written once, on :class:`~crunner_gym.primitives.jet.Jet` values, and
serve three uses: NumPy evaluation of a primitive (coefficients are arrays over
sample times), the OCP (coefficients are casadi SX), and the named
``casadi.Function`` objects of :func:`optimization.casadi_model.casadi_functions`
(forward kinematics of the soles, CoM, Jacobians, inverse dynamics
O(y, dy, ddy) = M ddy + C dy + g).

Inverse dynamics by virtual work: with body CoM c_i, pitch phi_i, mass m_i and
pitch inertia I_i, the generalised force of dof k is
O_k = sum_i dc_i/dy_k . m_i (c_i'' + g e_z) + I_i dphi_i/dy_k phi_i'',
where dc/dy_k = (1, 0) for x, (0, 1) for z and (r_z, -r_x), r = c - o_k, for a
hinge at o_k. A jet of order n in y gives O as a jet of order n - 2, i.e. also
dO/dt and d2O/dt2 of eq. (11).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from crunner_gym.robot.mjcf import LINK_JOINTS, SOLE_SITES
from crunner_gym.robot.params import RobotParams
from crunner_gym.robot.pinocchio_model import build_link_model, frame_id
from crunner_gym.primitives.jet import Jet, arctan2

NDOF = 9


@dataclass(frozen=True)
class Body:
    """A rigid body of the planar tree; body 0 is the trunk on the 3-DoF base joint."""

    parent: int                      # parent body index, -1 for the trunk
    offset: tuple[float, float]      # joint axis in the parent frame (x, z) [m]
    mass: float                      # [kg]
    com: tuple[float, float]         # CoM in the body frame (x, z) [m]
    inertia: float                   # pitch inertia about the CoM [kg m^2]


@dataclass(frozen=True)
class PlanarModel:
    """The link side as a planar tree: bodies[b] for b >= 1 is moved by dof b + 2."""

    bodies: tuple[Body, ...]
    soles: tuple[tuple[int, tuple[float, float]], ...]   # per foot (r, l): (body, point in body frame)
    gravity: float                                       # [m/s^2], acting along -z

    @classmethod
    def from_pinocchio(cls, model: pin.Model) -> "PlanarModel":
        names = list(model.names)
        if model.nv != NDOF or names[2:] != list(LINK_JOINTS):
            raise ValueError(f"expected the 9-DoF C-Runner link model, got joints {names[1:]}")
        bodies = []
        for j in range(1, model.njoints):
            if j > 1 and model.joints[j].shortname() != "JointModelRY":
                raise ValueError(f"joint {names[j]} is not a hinge about +y")
            M = model.jointPlacements[j]
            if not np.allclose(M.rotation, np.eye(3)):
                raise ValueError(f"joint {names[j]}: rotated joint placement is not planar")
            inert = model.inertias[j]
            bodies.append(Body(parent=model.parents[j] - 1,
                               offset=(float(M.translation[0]), float(M.translation[2])),
                               mass=float(inert.mass),
                               com=(float(inert.lever[0]), float(inert.lever[2])),
                               inertia=float(inert.inertia[1, 1])))
        soles = []
        for site in SOLE_SITES:
            f = model.frames[frame_id(model, site)]
            soles.append((f.parentJoint - 1, (float(f.placement.translation[0]),
                                               float(f.placement.translation[2]))))
        g = model.gravity.linear
        if not np.allclose(g[:2], 0.0):
            raise ValueError("gravity must act along -z")
        return cls(tuple(bodies), tuple(soles), float(-g[2]))

    @classmethod
    def from_params(cls, p: RobotParams) -> "PlanarModel":
        return cls.from_pinocchio(build_link_model(p))

    @property
    def total_mass(self) -> float:
        return sum(b.mass for b in self.bodies)

    def ancestors(self, body: int) -> list[int]:
        """Bodies from ``body`` up to the trunk (inclusive)."""
        out = []
        while body >= 0:
            out.append(body)
            body = self.bodies[body].parent
        return out

    def segment_lengths(self, side: int) -> tuple[float, float]:
        """Thigh and shank length [m] of leg ``side`` (0 right, 1 left), hip to knee to ankle."""
        ankle_body = self.soles[side][0]
        knee_body = self.bodies[ankle_body].parent
        return (float(np.hypot(*self.bodies[knee_body].offset)),
                float(np.hypot(*self.bodies[ankle_body].offset)))


def rotate(sin_cos: tuple, r: tuple[float, float]) -> tuple:
    """R(phi) r for a rotation about +y: (cos rx + sin rz, -sin rx + cos rz)."""
    s, c = sin_cos
    return (c * r[0] + s * r[1], -s * r[0] + c * r[1])


@dataclass
class Kinematics:
    """Absolute pitch, joint origin and CoM of every body, as jets."""

    angle: list
    origin: list       # (x, z) per body
    com: list          # (x, z) per body
    sincos: list       # (sin, cos) of each body's angle


def kinematics(m: PlanarModel, y: list[Jet]) -> Kinematics:
    """Forward kinematics of all bodies for the configuration jets y (eq. (1))."""
    angle, origin, com, sincos = [], [], [], []
    for b, body in enumerate(m.bodies):
        if b == 0:
            a, o = y[2], (y[0], y[1])
        else:
            p = body.parent
            r = rotate(sincos[p], body.offset)
            a, o = angle[p] + y[b + 2], (origin[p][0] + r[0], origin[p][1] + r[1])
        sc = a.sin_cos()
        rc = rotate(sc, body.com)
        angle.append(a)
        origin.append(o)
        sincos.append(sc)
        com.append((o[0] + rc[0], o[1] + rc[1]))
    return Kinematics(angle, origin, com, sincos)


def sole_pose(m: PlanarModel, kin: Kinematics, side: int) -> tuple:
    """Sole point below the ankle of foot ``side``: (x, z, pitch) jets."""
    b, r = m.soles[side]
    rr = rotate(kin.sincos[b], r)
    return (kin.origin[b][0] + rr[0], kin.origin[b][1] + rr[1], kin.angle[b])


def foot_point(m: PlanarModel, kin: Kinematics, side: int, dx: float) -> tuple:
    """A point on the sole, ``dx`` [m] ahead of the sole point below the ankle: (x, z) jets."""
    b, r = m.soles[side]
    rr = rotate(kin.sincos[b], (r[0] + dx, r[1]))
    return (kin.origin[b][0] + rr[0], kin.origin[b][1] + rr[1])


def com(m: PlanarModel, kin: Kinematics) -> tuple:
    """Whole-robot CoM (x, z) jets."""
    mt = m.total_mass
    return tuple(sum((body.mass / mt) * c[i] for body, c in zip(m.bodies, kin.com)) for i in (0, 1))


def _dof_column(kin: Kinematics, dof: int, point: tuple):
    """d point / d y_dof as (dx, dz, dphi), or None when the dof does not move the point's body."""
    if dof == 0:
        return (1.0, 0.0, 0.0)
    if dof == 1:
        return (0.0, 1.0, 0.0)
    o = kin.origin[0] if dof == 2 else kin.origin[dof - 2]
    return (point[1] - o[1], o[0] - point[0], 1.0)


def jacobian_columns(m: PlanarModel, kin: Kinematics, side: int) -> list:
    """The 3x9 sole Jacobian [v_x, v_z, omega_y] of foot ``side`` as 9 columns (None = zero)."""
    pose = sole_pose(m, kin, side)
    chain = m.ancestors(m.soles[side][0])
    moved = {0, 1, 2} | {b + 2 for b in chain if b > 0}
    return [_dof_column(kin, k, pose) if k in moved else None for k in range(NDOF)]


def jacobian_transpose_times(cols: list, W: tuple) -> list:
    """J^T W: generalised forces of a foot wrench W = (f_x, f_z, tau_y) (0 where J is zero)."""
    return [0.0 if c is None else c[0] * W[0] + c[1] * W[1] + c[2] * W[2] for c in cols]


def jacobian_times(cols: list, v: list) -> tuple:
    """J v for a 9-vector v."""
    terms = [(c, vk) for c, vk in zip(cols, v) if c is not None]
    return tuple(sum(c[i] * vk for c, vk in terms) for i in range(3))


def inverse_dynamics(m: PlanarModel, kin: Kinematics) -> list[Jet]:
    """O(y, dy, ddy) = M ddy + C dy + g of eq. (2), as jets of order n - 2, from the
    kinematics of configuration jets y of order n."""
    g = m.gravity
    fx, fz, mom, pos = [], [], [], []
    for body, c, a in zip(m.bodies, kin.com, kin.angle):
        fx.append(body.mass * c[0].d().d())
        fz.append(body.mass * (c[1].d().d() + g))
        mom.append(body.inertia * a.d().d())
        pos.append(c)
    O = [sum(fx[1:], fx[0]), sum(fz[1:], fz[0])]
    for k in range(2, NDOF):
        root = 0 if k == 2 else k - 2
        o = kin.origin[root]
        terms = [(pos[i][1] - o[1]) * fx[i] - (pos[i][0] - o[0]) * fz[i] + mom[i]
                 for i in range(len(m.bodies)) if root in m.ancestors(i)]
        O.append(sum(terms[1:], terms[0]))
    return O


def leg_ik(lengths_m: tuple[float, float], hip: tuple, pitch: Jet, ankle: tuple, foot_angle) -> list[Jet]:
    """Joint jets [hip, knee, ankle] of a leg of thigh and shank ``lengths_m`` placing the ankle
    axis at ``ankle`` (x, z) with the foot at absolute pitch ``foot_angle``, knee forward
    (flexion > 0). The one closed-form leg IK (the postures of :mod:`crunner_gym.control.posture`
    call it with constant jets).

    Angles are absolute segment pitches from hanging down: a_thigh = pitch + hip,
    a_shank = a_thigh + knee, a_foot = a_shank + ankle."""
    l1, l2 = lengths_m
    dx, dz = ankle[0] - hip[0], ankle[1] - hip[1]
    L2 = dx * dx + dz * dz
    L = L2.sqrt()
    knee = np.pi - ((l1 * l1 + l2 * l2 - L2) * (1.0 / (2 * l1 * l2))).arccos()
    beta = ((L2 + (l1 * l1 - l2 * l2)) / (L * (2 * l1))).arccos()
    a_thigh = arctan2(-dx, -dz) - beta
    return [a_thigh - pitch, knee, foot_angle - (a_thigh + knee)]


def constant_jets(v, order: int = 0) -> list[Jet]:
    return [Jet([v[i]] + [0.0] * order) for i in range(v.shape[0])]
