"""MJCF builder: the C-Runner SEA biped from :class:`RobotParams`.

Each series-elastic actuator (eq. (3)-(4)) is a *rotor* hinge, child of the
parent link, whose ``armature`` is the projected motor inertia B, coupled to
its link joint by a fixed tendon (rotor +1, link -1) of ``stiffness`` K. The
tendon's spring force acts as tau = K (theta - q) on the link and -tau on the
rotor, exactly the two-mass model. The optional parallel damper is the
tendon's ``damping``; with the Euler integrator it is integrated explicitly,
so the rotor-link cross term is kept. Motor torque tau_m drives the rotor
(``motor`` actuator, ctrlrange +-tau_m,max). The base is free in x, z and
pitch only, as on the boom.
"""

from __future__ import annotations

from pathlib import Path

from crunner_gym.io import write_text_atomic
from crunner_gym.robot.params import GRAVITY_M_S2, JOINTS, SIDES, RobotParams

BASE_JOINTS = ("base_x", "base_z", "base_pitch")
LINK_JOINTS = tuple(f"{j}_{s}" for s in SIDES for j in JOINTS)   # hip_r knee_r ankle_r hip_l ...
ROTOR_JOINTS = tuple(f"rotor_{name}" for name in LINK_JOINTS)
FOOT_GEOMS = tuple(f"foot_{s}" for s in SIDES)
SOLE_SITES = tuple(f"sole_{s}" for s in SIDES)

# collision groups: static ground (floor, fixed terrain) and movable terrain touch feet and links;
# movable terrain also touches the ground; robot parts never collide with each other
GROUND = 'contype="9" conaffinity="2"'
MOVABLE_TERRAIN = 'contype="1" conaffinity="10"'
_FOOT = 'contype="2" conaffinity="1"'
_LINK = 'contype="4" conaffinity="1"'

# rendering only (no physics): a sky gradient, a floor grid of 0.25 m squares, the right leg
# orange and the left leg blue (the right leg is the one nearer the side camera)
_VISUAL_ASSETS = """
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.75 0.95" rgb2="0.95 0.97 1" width="512" height="3072"/>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512" rgb1="0.88 0.88 0.86" rgb2="0.74 0.74 0.72"/>
    <material name="grid" texture="grid" texrepeat="2 2" texuniform="true" reflectance="0"/>
    <material name="trunk" rgba="0.35 0.37 0.42 1"/>
    <material name="leg_r" rgba="0.93 0.5 0.15 1"/>
    <material name="foot_r" rgba="0.55 0.28 0.08 1"/>
    <material name="leg_l" rgba="0.2 0.5 0.85 1"/>
    <material name="foot_l" rgba="0.1 0.25 0.5 1"/>"""


def _inertial(pos: tuple[float, float, float], mass: float, inertia: float) -> str:
    x, y, z = pos
    return (f'<inertial pos="{x:.6g} {y:.6g} {z:.6g}" mass="{mass:.6g}" '
            f'diaginertia="{inertia:.6g} {inertia:.6g} {inertia:.6g}"/>')


def _rotor(name: str, pos: str, p: RobotParams) -> str:
    a = p.actuators
    return (f'<body name="{name}" pos="{pos}">'
            f'<joint name="{name}" type="hinge" axis="0 1 0" armature="{a.motor_inertia_kgm2:.6g}"/>'
            f'{_inertial((0, 0, 0), a.rotor_mass_kg, 1e-6)}</body>')


def sea_tendon(link_joint: str, rotor_joint: str, stiffness: float, damping: float) -> str:
    """The SEA spring (and optional parallel damper) as a fixed tendon theta - q."""
    return (f'<fixed name="sea_{link_joint}" stiffness="{stiffness:.6g}" damping="{damping:.6g}" '
            f'springlength="0 0"><joint joint="{rotor_joint}" coef="1"/>'
            f'<joint joint="{link_joint}" coef="-1"/></fixed>')


def motor(rotor_joint: str, torque_max: float) -> str:
    return (f'<motor name="motor_{rotor_joint[len("rotor_"):]}" joint="{rotor_joint}" '
            f'ctrlrange="{-torque_max:.6g} {torque_max:.6g}"/>')


def _leg(side: str, y: float, p: RobotParams) -> str:
    th, sh, ft = p.thigh, p.shank, p.foot
    lim = dict(zip(JOINTS, p.joint_limits_rad.as_tuple()))

    def joint(j: str) -> str:
        r = lim[j]
        return (f'<joint name="{j}_{side}" type="hinge" axis="0 1 0" '
                f'range="{r.lower:.6g} {r.upper:.6g}"/>')

    sole_x = 0.5 * ft.length_m - ft.heel_to_ankle_m
    thick = 0.02
    foot = (f'<body name="foot_link_{side}" pos="0 0 {-sh.length_m:.6g}">{joint("ankle")}'
            f'{_inertial((ft.com_forward_m, 0, ft.com_above_sole_m - ft.ankle_height_m), ft.mass_kg, ft.inertia_kgm2)}'
            f'<geom name="foot_{side}" type="box" size="{0.5 * ft.length_m:.6g} 0.05 {0.5 * thick:.6g}" '
            f'pos="{sole_x:.6g} 0 {-ft.ankle_height_m + 0.5 * thick:.6g}" friction="{ft.friction:.6g} 0.005 0.0001" '
            f'{_FOOT} material="foot_{side}"/>'
            f'<geom type="capsule" fromto="0 0 0 0 0 {-ft.ankle_height_m + thick:.6g}" size="0.02" '
            f'contype="0" conaffinity="0" material="foot_{side}"/>'
            f'<site name="sole_{side}" pos="0 0 {-ft.ankle_height_m:.6g}" size="0.01"/></body>')
    shank = (f'<body name="shank_{side}" pos="0 0 {-th.length_m:.6g}">{joint("knee")}'
             f'{_inertial((0, 0, -sh.com_below_joint_m), sh.mass_kg, sh.inertia_kgm2)}'
             f'<geom name="shank_{side}" type="capsule" fromto="0 0 0 0 0 {-sh.length_m + 0.04:.6g}" size="0.035" {_LINK} material="leg_{side}"/>'
             f'{_rotor(f"rotor_ankle_{side}", f"0 0 {-sh.length_m:.6g}", p)}{foot}</body>')
    thigh = (f'<body name="thigh_{side}" pos="0 {y:.6g} 0">{joint("hip")}'
             f'{_inertial((0, 0, -th.com_below_joint_m), th.mass_kg, th.inertia_kgm2)}'
             f'<geom name="thigh_{side}" type="capsule" fromto="0 0 -0.04 0 0 {-th.length_m + 0.04:.6g}" size="0.045" {_LINK} material="leg_{side}"/>'
             f'{_rotor(f"rotor_knee_{side}", f"0 0 {-th.length_m:.6g}", p)}{shank}</body>')
    return _rotor(f"rotor_hip_{side}", f"0 {y:.6g} 0", p) + thigh


def build_mjcf(p: RobotParams, terrain_xml: str = "") -> str:
    """The MJCF text of the C-Runner on a flat floor, plus optional terrain bodies
    (``terrain_xml``, world-body children, see :mod:`crunner_gym.terrain`)."""
    a, tr, sim = p.actuators, p.trunk, p.simulation
    half = 0.5 * sim.leg_spacing_m
    legs = _leg("r", -half, p) + _leg("l", half, p)
    k = dict(zip(JOINTS, a.stiffness_Nm_per_rad.as_tuple()))
    d = dict(zip(JOINTS, a.damper_Nms_per_rad.as_tuple()))
    tendons = "".join(sea_tendon(f"{j}_{s}", f"rotor_{j}_{s}", k[j], d[j]) for s in SIDES for j in JOINTS)
    motors = "".join(motor(r, a.motor_torque_max_Nm) for r in ROTOR_JOINTS)
    return f"""<mujoco model="crunner">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{sim.timestep_s:.6g}" integrator="{sim.integrator}" gravity="0 0 -{GRAVITY_M_S2}">
    <flag energy="enable"/>
  </option>
  <visual>
    <quality shadowsize="0"/><global offwidth="1920" offheight="1080"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
  </visual>
  <asset>{_VISUAL_ASSETS}
  </asset>
  <worldbody>
    <light name="sun" pos="0 -2 4" dir="0 0.5 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="100 2 0.1" material="grid" {GROUND} friction="1 0.005 0.0001"/>
    <body name="trunk" pos="0 0 0">
      <joint name="base_x" type="slide" axis="1 0 0"/>
      <joint name="base_z" type="slide" axis="0 0 1"/>
      <joint name="base_pitch" type="hinge" axis="0 1 0"/>
      {_inertial((tr.com_forward_m, 0, tr.com_above_hip_m), tr.mass_kg, tr.inertia_kgm2)}
      <geom name="trunk" type="box" size="0.1 0.12 {0.5 * tr.length_m:.6g}" pos="0 0 {0.5 * tr.length_m:.6g}" {_LINK} material="trunk"/>
      <site name="base" pos="0 0 0" size="0.02"/>
      <camera name="side" mode="trackcom" pos="0 -2.4 -0.1" xyaxes="1 0 0 0 0 1"/>
      {legs}
    </body>
    {terrain_xml}
  </worldbody>
  <tendon>{tendons}</tendon>
  <actuator>{motors}</actuator>
</mujoco>
"""


def write_mjcf(p: RobotParams, path: str | Path) -> Path:
    """Write the MJCF the simulation uses (open it in MuJoCo's viewer)."""
    return write_text_atomic(build_mjcf(p), path)


def build_sea_rig(stiffness: float, motor_inertia: float, link_inertia: float,
                  damping: float = 0.0, timestep_s: float = 0.001, integrator: str = "Euler") -> str:
    """One SEA (same tendon and motor elements as the robot) driving a link of known
    inertia about a fixed axis, no gravity: the bench for checking eq. (3)-(4)."""
    return f"""<mujoco model="sea_rig">
  <option timestep="{timestep_s:.6g}" integrator="{integrator}" gravity="0 0 0"/>
  <worldbody>
    <body name="rotor_link"><joint name="rotor_link" type="hinge" axis="0 1 0" armature="{motor_inertia:.6g}"/>
      <inertial pos="0 0 0" mass="0.001" diaginertia="1e-9 1e-9 1e-9"/></body>
    <body name="link"><joint name="link" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="{link_inertia:.6g} {link_inertia:.6g} {link_inertia:.6g}"/></body>
  </worldbody>
  <tendon>{sea_tendon("link", "rotor_link", stiffness, damping)}</tendon>
  <actuator>{motor("rotor_link", 400.0)}</actuator>
</mujoco>
"""
