"""Controller configuration (``configs/controller.yaml``) as frozen, validated dataclasses.

The inner loop of paper sec. VI-VII: the balancer of eq. (18)-(22), its
force-distribution QP (20)-(21), the control level's contact margins of eq.
(6), and the SEA motor cascade of eq. (30)-(31).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from crunner_gym.config import CONFIG_DIR, load, nonnegative, positive
from crunner_gym.control.contact import ContactMargins


def _positive_triple(name: str, values: tuple[float, float, float]) -> None:
    if min(values) <= 0.0:
        raise ValueError(f"{name}: every entry must be > 0, got {values}")


@dataclass(frozen=True)
class SeaGains:
    """Eq. (30): position loop K_P, PI velocity loop K_V,P and K_V,I (paper sec. VIII)."""

    K_P: float = positive()      # [1/s]
    K_VI: float = nonnegative()  # [N m/rad]
    K_VP: float = positive()     # [N m s/rad]
    speed_command_fraction: float = positive(default=1.0)   # (0, 1]: velocity command clipped to this share of
                                                            # eq. (7)'s speed limit

    def __post_init__(self) -> None:
        if not self.speed_command_fraction <= 1.0:
            raise ValueError(f"speed_command_fraction must lie in (0, 1], got {self.speed_command_fraction}")


@dataclass(frozen=True)
class WrenchQPConfig:
    """Weights of eq. (20) and of the infeasible-case fallback."""

    wrench_weights: tuple[float, float, float]          # diag Q per foot [1/N^2, 1/N^2, 1/(N m)^2]
    fallback_task_weights: tuple[float, float, float]   # diag S on the CoM wrench error (x, z, pitch)
    fallback_regularization: float = positive()         # eps on (W - W^d)^T Q (W - W^d)

    def __post_init__(self) -> None:
        _positive_triple("wrench_weights", self.wrench_weights)
        _positive_triple("fallback_task_weights", self.fallback_task_weights)


@dataclass(frozen=True)
class BalancerConfig:
    """Compliances of eq. (18): CoM/base pitch (W_x) and the swing foot (W_int)."""

    com_stiffness: Literal["intrinsic", "diagonal"]     # K_CoM from eq. (25)/(26), or the diagonal below
    com_stiffness_diag: tuple[float, float, float]      # [N/m, N/m, N m/rad] (x_CoM, z_CoM, pitch)
    com_damping_ratio: float = positive()               # xi of the generalized-eigenvalue damping design
    foot_stiffness_diag: tuple[float, float, float]     # [N/m, N/m, N m/rad] (x, z, pitch of the sole)
    foot_damping_diag: tuple[float, float, float]       # [N s/m, N s/m, N m s/rad]
    qp: WrenchQPConfig

    def __post_init__(self) -> None:
        _positive_triple("com_stiffness_diag", self.com_stiffness_diag)
        _positive_triple("foot_stiffness_diag", self.foot_stiffness_diag)
        _positive_triple("foot_damping_diag", self.foot_damping_diag)


@dataclass(frozen=True)
class ControllerConfig:
    sea: SeaGains
    contact: ContactMargins
    balancer: BalancerConfig


DEFAULT_CONTROLLER_YAML = CONFIG_DIR / "controller.yaml"


def load_controller(path: str | Path = DEFAULT_CONTROLLER_YAML) -> ControllerConfig:
    """Load and validate the controller configuration (``configs/controller.yaml`` by default)."""
    return load(ControllerConfig, path, "controller")
