"""Domain randomization of the robot: masses, spring stiffness, motor inertia, friction.

Each factor multiplies the nominal value by a number drawn uniformly in
[1 - spread, 1 + spread] (friction: in [friction_min, friction_max]). The
result is a new :class:`RobotParams`; whoever holds models derived from it
(the MuJoCo plant, the controller's Pinocchio model, the stiffness design)
rebuilds them from the new parameters.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from crunner_gym.robot.params import RobotParams


@dataclass(frozen=True)
class Randomization:
    mass_spread: float = 0.0            # relative, every segment independently
    stiffness_spread: float = 0.0       # relative, every joint type independently
    motor_inertia_spread: float = 0.0   # relative
    friction_range: tuple[float, float] | None = None   # absolute [min, max] of the foot friction

    def __post_init__(self) -> None:
        for name in ("mass_spread", "stiffness_spread", "motor_inertia_spread"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"randomization {name} must be in [0, 1), got {v}")
        if self.friction_range is not None and not 0.0 < self.friction_range[0] <= self.friction_range[1]:
            raise ValueError(f"randomization friction_range must be 0 < min <= max, got {self.friction_range}")

    @property
    def enabled(self) -> bool:
        return bool(self.mass_spread or self.stiffness_spread or self.motor_inertia_spread
                    or self.friction_range is not None)

    def apply(self, p: RobotParams, rng: np.random.Generator) -> RobotParams:
        """A randomized copy of ``p``."""
        def f(spread: float) -> float:
            return float(rng.uniform(1.0 - spread, 1.0 + spread))

        rep = dataclasses.replace
        a = p.actuators
        k = a.stiffness_Nm_per_rad
        actuators = rep(a, motor_inertia_kgm2=a.motor_inertia_kgm2 * f(self.motor_inertia_spread),
                        stiffness_Nm_per_rad=rep(k, hip=k.hip * f(self.stiffness_spread),
                                                 knee=k.knee * f(self.stiffness_spread),
                                                 ankle=k.ankle * f(self.stiffness_spread)))
        s = self.mass_spread
        foot = rep(p.foot, mass_kg=p.foot.mass_kg * f(s))
        if self.friction_range is not None:
            foot = rep(foot, friction=float(rng.uniform(*self.friction_range)))
        return rep(p, actuators=actuators, foot=foot,
                   trunk=rep(p.trunk, mass_kg=p.trunk.mass_kg * f(s)),
                   thigh=rep(p.thigh, mass_kg=p.thigh.mass_kg * f(s)),
                   shank=rep(p.shank, mass_kg=p.shank.mass_kg * f(s)))
