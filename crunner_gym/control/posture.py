"""Nominal postures with both feet flat on the floor, by the closed-form leg IK of
:func:`crunner_gym.primitives.dynamics.leg_ik`.

Angles follow :mod:`crunner_gym.robot.params`: a segment's absolute angle a
is its rotation about +y from hanging straight down, so it points along
(-sin a, -cos a) in (x, z); hip = a_thigh - pitch, knee = a_shank - a_thigh
(flexion > 0, the knee points forward), ankle = a_foot - a_shank.
"""

from __future__ import annotations

import numpy as np

from crunner_gym.primitives.dynamics import leg_ik as leg_ik_jets
from crunner_gym.primitives.jet import Jet
from crunner_gym.robot.params import RobotParams


class UnreachableError(ValueError):
    """The requested foot pose is out of the leg's reach."""


def leg_ik(p: RobotParams, hip_xz: np.ndarray, pitch: float, ankle_xz: np.ndarray,
           foot_angle: float = 0.0) -> np.ndarray:
    """Joint angles [hip, knee, ankle] [rad] putting the ankle axis at ``ankle_xz`` [m]
    with the foot at absolute angle ``foot_angle`` (0 = flat), knee forward."""
    l1, l2 = p.thigh.length_m, p.shank.length_m
    hip_xz, ankle_xz = np.asarray(hip_xz, float), np.asarray(ankle_xz, float)
    L = float(np.hypot(*(ankle_xz - hip_xz)))
    if not abs(l1 - l2) < L < l1 + l2:
        raise UnreachableError(f"hip-to-ankle distance {L:.3f} m outside ({abs(l1 - l2):.3f}, {l1 + l2:.3f}) m")
    const = lambda v: Jet([float(v)])  # noqa: E731
    q = leg_ik_jets((l1, l2), tuple(map(const, hip_xz)), const(pitch), tuple(map(const, ankle_xz)), const(foot_angle))
    return np.array([v.c[0] for v in q])


def double_support_pose(sim, feet_x: tuple[float, float] = (0.0, 0.0), hip_height_m: float = 0.80,
                        pitch: float = 0.0, com_x_target: float | None = None,
                        iterations: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Base [x, z, pitch] and joints q with both feet flat at sole positions ``feet_x``
    (right, left) and the CoM horizontally at ``com_x_target`` (default: the middle
    of the support polygon). Uses ``sim`` (a CRunnerSim) to evaluate the CoM; leaves
    it in that posture at rest."""
    p = sim.params
    lo, hi = p.foot.cop_range_m
    if com_x_target is None:
        com_x_target = 0.5 * (min(feet_x) + lo + max(feet_x) + hi)
    ankle_z = p.foot.ankle_height_m
    hip_x = com_x_target
    for _ in range(iterations):
        hip = np.array([hip_x, hip_height_m])
        q = np.concatenate([leg_ik(p, hip, pitch, np.array([fx, ankle_z])) for fx in feet_x])
        base = np.array([hip_x, hip_height_m, pitch])
        sim.set_state(base, q)
        hip_x += com_x_target - sim.com()[0]
    return base, q
