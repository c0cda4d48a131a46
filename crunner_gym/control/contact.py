"""The contact model of eq. (6), shared by the balancer, the step-planner MPC and the OCP.

A foot wrench W = [f_x, f_z, tau_y] (floor on foot, world axes, moment about +y
at the sole point below the ankle) is admissible when

    f_z >= f_min,   |f_x| <= mu f_z,   p = -tau_y / f_z in [p_min, p_max].

(The paper writes p = tau / f_z with its moment sign; with the moment about
+y, the axis of every hinge and of the Jacobians here, p = -tau_y / f_z.)
As linear inequalities A W <= b, with A and b plain arrays so that the same
rows serve NumPy, a QP solver and CasADi expressions alike. The levels differ
only in their margins (paper sec. X): the controller uses the full foot, the
planners a fraction of the CoP range and of the friction cone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crunner_gym.config import nonnegative, positive
from crunner_gym.robot.params import Foot


@dataclass(frozen=True)
class ContactMargins:
    """The margins of one level (a config block): fractions of the foot's CoP range and
    friction cone, and the minimum normal force of a foot in contact."""

    cop_fraction: float = positive()        # (0, 1]; 1 = the full foot
    friction_fraction: float = positive()   # (0, 1]
    f_min_N: float = nonnegative(default=0.0)

    def __post_init__(self) -> None:
        for name in ("cop_fraction", "friction_fraction"):
            if getattr(self, name) > 1.0:
                raise ValueError(f"{name} must be in (0, 1], got {getattr(self, name)}")

    def model(self, foot: Foot) -> "ContactModel":
        """The contact model of ``foot`` at these margins."""
        return ContactModel.from_foot(foot, self.cop_fraction, self.friction_fraction, self.f_min_N)


@dataclass(frozen=True)
class ContactModel:
    """Eq. (6) for one flat foot."""

    mu: float            # friction coefficient used (after margins)
    cop_min_m: float     # p_min, relative to the sole point below the ankle (heel side < 0)
    cop_max_m: float     # p_max (toe side > 0)
    f_min_N: float = 0.0  # minimum normal force of a foot in contact

    def __post_init__(self) -> None:
        if not self.mu > 0.0:
            raise ValueError(f"mu must be > 0, got {self.mu}")
        if not self.cop_min_m < self.cop_max_m:
            raise ValueError(f"cop_min_m ({self.cop_min_m}) must be < cop_max_m ({self.cop_max_m})")
        if self.f_min_N < 0.0:
            raise ValueError(f"f_min_N must be >= 0, got {self.f_min_N}")

    @classmethod
    def from_foot(cls, foot: Foot, cop_fraction: float = 1.0, friction_fraction: float = 1.0,
                  f_min_N: float = 0.0) -> "ContactModel":
        """Contact model of ``foot`` with margins: the CoP range shrunk about its centre to
        ``cop_fraction`` of the sole, the friction coefficient scaled by ``friction_fraction``."""
        for name, v in (("cop_fraction", cop_fraction), ("friction_fraction", friction_fraction)):
            if not 0.0 < v <= 1.0:
                raise ValueError(f"{name} must be in (0, 1], got {v}")
        lo, hi = foot.cop_range_m
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * cop_fraction
        return cls(foot.friction * friction_fraction, mid - half, mid + half, f_min_N)

    @property
    def A(self) -> np.ndarray:
        """Rows of A W <= b: normal force, friction (two), CoP (two)."""
        mu, lo, hi = self.mu, self.cop_min_m, self.cop_max_m
        return np.array([[0.0, -1.0, 0.0],     # -f_z <= -f_min
                         [1.0, -mu, 0.0],      # f_x - mu f_z <= 0
                         [-1.0, -mu, 0.0],     # -f_x - mu f_z <= 0
                         [0.0, -hi, -1.0],     # -tau_y <= p_max f_z
                         [0.0, lo, 1.0]])      # p_min f_z <= -tau_y

    @property
    def b(self) -> np.ndarray:
        return np.array([-self.f_min_N, 0.0, 0.0, 0.0, 0.0])

    def violation(self, W: np.ndarray) -> float:
        """Largest violation max(A W - b) [N or N m]; <= 0 when W satisfies eq. (6)."""
        return float(np.max(self.A @ np.asarray(W, dtype=float) - self.b))

    def satisfied(self, W: np.ndarray, tol: float = 1e-6) -> bool:
        """W satisfies eq. (6) up to ``tol`` (absolute, in N / N m)."""
        return self.violation(W) <= tol

    @staticmethod
    def cop(W: np.ndarray) -> float:
        """Centre of pressure p = -tau_y / f_z [m] relative to the sole point below the ankle."""
        return float(-W[2] / W[1])
