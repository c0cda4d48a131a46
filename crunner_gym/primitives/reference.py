"""The one reference-sample type: the desired motion at one instant (paper sec. III, VI).

A primitive samples itself into a :class:`Reference` in its own frame (stance leg
first, stance sole point at the origin); the pattern generator places it in the
world (right leg first) and adds the contact state; the balancer of eq. (18)-(22)
tracks it, and the SEA cascade of eq. (30) takes its planned link-torque
derivatives as feedforward.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _zeros_2x3() -> np.ndarray:
    return np.zeros((2, 3))


@dataclass(frozen=True)
class Reference:
    """One sample of the desired trajectory (SI units)."""

    y: np.ndarray          # (9,) [x_b, z_b, pitch, q(6)] [m, m, rad, rad]
    dy: np.ndarray         # (9,) its velocity
    ddy: np.ndarray        # (9,) its acceleration
    wrenches: np.ndarray   # (2, 3) planned foot wrenches W^d [f_x, f_z, tau_y] [N, N, N m]
    balancing: tuple[bool, bool] = (True, True)   # per foot: True = balancing mode, False = interaction
    tau: np.ndarray | None = None     # (6,) planned link torque [N m] (None: not given)
    dtau: np.ndarray | None = None    # (6,) its time derivative [N m/s]
    ddtau: np.ndarray | None = None   # (6,) [N m/s^2]
    # (2, 3) shift of an interaction foot's target sole pose from the kinematics of y
    # (the eq. (17) landing adjustment) [m, m, rad]
    foot_offset: np.ndarray = field(default_factory=_zeros_2x3)

    def validate(self) -> "Reference":
        """Raise ValueError naming the field if a shape is wrong or a value non-finite; returns self."""
        shapes = {"y": (9,), "dy": (9,), "ddy": (9,), "wrenches": (2, 3), "foot_offset": (2, 3),
                  "tau": (6,), "dtau": (6,), "ddtau": (6,)}
        for name, shape in shapes.items():
            v = getattr(self, name)
            if v is None and name in ("tau", "dtau", "ddtau"):
                continue
            v = np.asarray(v, dtype=float)
            if v.shape != shape or not np.isfinite(v).all():
                raise ValueError(f"Reference.{name} must be finite with shape {shape}, got {v.shape}")
        if len(self.balancing) != 2 or not any(self.balancing):
            raise ValueError(f"Reference.balancing needs two flags, at least one True; got {self.balancing}")
        return self

    @classmethod
    def hold(cls, y: np.ndarray, wrenches: np.ndarray,
             balancing: tuple[bool, bool] = (True, True)) -> "Reference":
        """A posture held at rest (validated)."""
        return cls(np.asarray(y, dtype=float), np.zeros(9), np.zeros(9), np.asarray(wrenches, dtype=float),
                   tuple(bool(b) for b in balancing)).validate()


def mirror(v: np.ndarray) -> np.ndarray:
    """Swap the leg blocks of a 9-vector y, of a 6-vector q or tau, or of a (2, n) per-foot array."""
    v = np.asarray(v)
    if v.shape == (9,):
        return np.concatenate([v[:3], v[6:9], v[3:6]])
    if v.shape == (6,):
        return np.concatenate([v[3:], v[:3]])
    return v[::-1].copy()
