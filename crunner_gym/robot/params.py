"""C-Runner robot parameters (paper sec. III and VIII, geometry per ROBOT-ESTIMATE).

One source of truth: ``configs/robot.yaml`` is loaded into these frozen
dataclasses; the MJCF (and from it the Pinocchio model) is built from them.

Sign conventions (all hinges about +y, MuJoCo ``axis="0 1 0"``):
x forward, z up; base pitch positive = trunk leans forward; hip positive =
extension (thigh swings back); knee positive = flexion; ankle positive =
plantar flexion (toe down).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from crunner_gym.config import CONFIG_DIR, load, nonnegative, positive

GRAVITY_M_S2 = 9.81     # [m/s^2] the simulation's gravity (MJCF option), the models' g
JOINTS = ("hip", "knee", "ankle")
SIDES = ("r", "l")


@dataclass(frozen=True)
class PerJoint:
    """One value per joint type (both legs share it), >= 0."""

    hip: float = nonnegative()
    knee: float = nonnegative()
    ankle: float = nonnegative()

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.hip, self.knee, self.ankle)


@dataclass(frozen=True)
class Range:
    lower: float
    upper: float

    def __post_init__(self) -> None:
        if not self.lower < self.upper:
            raise ValueError(f"lower ({self.lower}) must be < upper ({self.upper})")


@dataclass(frozen=True)
class JointLimits:
    hip: Range
    knee: Range
    ankle: Range

    def as_tuple(self) -> tuple[Range, Range, Range]:
        return (self.hip, self.knee, self.ankle)


@dataclass(frozen=True)
class Actuators:
    """Series-elastic actuators, eq. (3)-(4) and (7)."""

    stiffness_Nm_per_rad: PerJoint               # spring stiffness K, > 0 [N m/rad]
    motor_inertia_kgm2: float = positive()       # projected motor inertia B
    motor_torque_max_Nm: float = positive()      # |tau_m| limit
    motor_speed_max_rad_s: float = positive()    # |theta_dot| limit
    link_torque_max_Nm: float = positive()       # |tau| = |K (theta - q)| limit
    damper_Nms_per_rad: PerJoint                 # parallel physical damper, ref. [19] (0: none)
    rotor_mass_kg: float = positive()            # numerical placeholder for the rotor body

    def __post_init__(self) -> None:
        for joint, k in zip(JOINTS, self.stiffness_Nm_per_rad.as_tuple()):
            if not k > 0.0:
                raise ValueError(f"stiffness_Nm_per_rad.{joint} must be > 0 (a spring), got {k}")


@dataclass(frozen=True)
class Segment:
    """A leg segment hanging from its proximal joint; CoM on the segment axis."""

    length_m: float = positive()
    mass_kg: float = positive()
    com_below_joint_m: float = positive()
    inertia_kgm2: float = positive()             # pitch inertia about the CoM


@dataclass(frozen=True)
class Trunk:
    mass_kg: float = positive()
    com_above_hip_m: float = positive()
    com_forward_m: float
    inertia_kgm2: float = positive()
    length_m: float = positive()                 # visual/collision extent above the hip


@dataclass(frozen=True)
class Foot:
    mass_kg: float = positive()
    ankle_height_m: float = positive()           # sole to ankle axis
    length_m: float = positive()
    heel_to_ankle_m: float = positive()          # ankle axis ahead of the heel
    com_forward_m: float                         # CoM ahead of the ankle
    com_above_sole_m: float = positive()
    inertia_kgm2: float = positive()
    friction: float = positive()                 # Coulomb coefficient, foot/floor

    def __post_init__(self) -> None:
        if not 0.0 < self.heel_to_ankle_m < self.length_m:
            raise ValueError("heel_to_ankle_m must lie within the foot length")
        if not self.com_above_sole_m < self.ankle_height_m:
            raise ValueError("com_above_sole_m must be below the ankle")

    @property
    def cop_range_m(self) -> tuple[float, float]:
        """Sole extent relative to the point below the ankle, [p_min, p_max] of eq. (6)."""
        return (-self.heel_to_ankle_m, self.length_m - self.heel_to_ankle_m)


@dataclass(frozen=True)
class Simulation:
    timestep_s: float = positive()
    integrator: str
    leg_spacing_m: float = positive()            # lateral offset of each leg (visual only: planar robot)

    def __post_init__(self) -> None:
        if self.integrator not in ("Euler", "RK4", "implicit", "implicitfast"):
            raise ValueError(f"integrator must be Euler, RK4, implicit or implicitfast, got {self.integrator!r}")


@dataclass(frozen=True)
class Electrical:
    """Motor electrics for the electric cost of transport (ROBOT-ESTIMATE.md)."""

    motor_constant_Nm_per_sqrtW: float = positive()   # k_m, link-side referred: copper loss = tau_m^2 / k_m^2
    electronics_power_W: float = nonnegative()        # constant power of the drives' electronics
    regeneration: bool                                 # True: the supply takes back negative bus power


@dataclass(frozen=True)
class RobotParams:
    actuators: Actuators
    electrical: Electrical
    trunk: Trunk
    thigh: Segment
    shank: Segment
    foot: Foot
    joint_limits_rad: JointLimits
    simulation: Simulation

    @property
    def total_mass_kg(self) -> float:
        legs = self.thigh.mass_kg + self.shank.mass_kg + self.foot.mass_kg
        return self.trunk.mass_kg + 2.0 * legs + 6.0 * self.actuators.rotor_mass_kg


DEFAULT_ROBOT_YAML = CONFIG_DIR / "robot.yaml"


def load_robot(path: str | Path = DEFAULT_ROBOT_YAML) -> RobotParams:
    """Load and validate the robot description (``configs/robot.yaml`` by default)."""
    return load(RobotParams, path, "robot")
