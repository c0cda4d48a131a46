"""Terrain the controller does not know about (paper sec. VIII-B, Fig. 1).

The see-saw: an obstacle 100 mm high that rises in two steps, a fixed block
of half the height, then a plank on a hinge that rests tilted back on the
block and tips forward onto the floor once the robot's weight passes its
axis. The walking controller plans for a flat floor; only the contact
forces tell it otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crunner_gym.robot.mjcf import GROUND, MOVABLE_TERRAIN


@dataclass(frozen=True)
class Seesaw:
    x_start_m: float = 1.2           # where the first step begins
    height_m: float = 0.10           # total height of the obstacle (paper: 100 mm)
    block_length_m: float = 0.30     # first step, height_m / 2 high
    plank_length_m: float = 1.2
    plank_thickness_m: float = 0.03
    hinge_from_rear_m: float = 0.70  # behind the plank's middle: it rests tilted back until loaded ahead
    plank_mass_kg: float = 6.0
    width_m: float = 0.5
    hinge_damping_Nms_per_rad: float = 60.0   # friction in the hinge: the plank tips and returns slowly

    def __post_init__(self) -> None:
        for name in ("height_m", "block_length_m", "plank_length_m", "plank_thickness_m",
                     "plank_mass_kg", "width_m", "hinge_damping_Nms_per_rad"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"seesaw {name} must be > 0, got {getattr(self, name)}")
        if not 0.5 * self.plank_length_m < self.hinge_from_rear_m < self.plank_length_m:
            raise ValueError("seesaw hinge_from_rear_m must lie between the plank's middle and its front")
        if not self.plank_thickness_m < self.height_m / 2:
            raise ValueError("seesaw plank_thickness_m must be below half the height")

    @property
    def x_end_m(self) -> float:
        """Front end of the plank (level)."""
        return self.x_start_m + self.block_length_m + self.plank_length_m

    @property
    def tipped_angle_rad(self) -> float:
        """Forward tilt at which the plank's front end rests on the floor."""
        return float(np.arcsin((self.height_m - self.plank_thickness_m) / (self.plank_length_m - self.hinge_from_rear_m)))

    def xml(self) -> str:
        """World-body children for :func:`crunner_gym.robot.mjcf.build_mjcf`."""
        h, t, L = self.height_m, self.plank_thickness_m, self.plank_length_m
        block_x = self.x_start_m + 0.5 * self.block_length_m
        rear_x = self.x_start_m + self.block_length_m - 0.05        # plank rear overlaps the block by 5 cm
        hinge_x = rear_x + self.hinge_from_rear_m
        axis_z = h - 0.5 * t                                      # plank level: top at height_m
        # at rest the plank's rear lies on the block (top h/2): its bottom drops h/2 - t there
        rest_tilt = (0.5 * h - t) / (self.hinge_from_rear_m - 0.025)
        tip_range = 1.2 * self.tipped_angle_rad                     # the floor, not the limit, stops it
        w = 0.5 * self.width_m
        return (f'<geom name="seesaw_block" type="box" size="{0.5 * self.block_length_m:.6g} {w:.6g} {0.25 * h:.6g}" '
                f'pos="{block_x:.6g} 0 {0.25 * h:.6g}" {GROUND} rgba="0.6 0.45 0.3 1"/>'
                f'<body name="seesaw_plank" pos="{hinge_x:.6g} 0 {axis_z:.6g}">'
                f'<joint name="seesaw_hinge" type="hinge" axis="0 1 0" range="{-rest_tilt:.6g} {tip_range:.6g}" '
                f'damping="{self.hinge_damping_Nms_per_rad:.6g}"/>'
                f'<geom name="seesaw_plank" type="box" size="{0.5 * L:.6g} {w:.6g} {0.5 * t:.6g}" '
                f'pos="{0.5 * L - self.hinge_from_rear_m:.6g} 0 0" mass="{self.plank_mass_kg:.6g}" '
                f'{MOVABLE_TERRAIN} rgba="0.75 0.55 0.35 1"/></body>')
