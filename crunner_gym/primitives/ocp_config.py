"""Configuration of the walking OCP (``configs/ocp.yaml``) and the step parameterization it implies.

The offline side (:mod:`optimization.ocp`) solves with it; the runtime needs it to turn a
library entry's stored controls back into a step (:mod:`crunner_gym.primitives.step`): every
library stores the mapping it was made with, validated into :class:`OcpConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from crunner_gym.config import CONFIG_DIR, load, nonnegative, positive
from crunner_gym.primitives.step import StepParameterization

DEFAULT_OCP_YAML = CONFIG_DIR / "ocp.yaml"


# ---- configuration ------------------------------------------------------------------------
@dataclass(frozen=True)
class Timing:
    ssp_s: float = positive()
    dsp_s: float = positive()


@dataclass(frozen=True)
class SplineConfig:
    knot_interval_s: float = positive()
    degree: int = positive()
    alpha_intervals: int = positive()
    alpha_degree: int = positive()


@dataclass(frozen=True)
class Grid:
    solve_dt_s: float = positive()
    check_refinement: int = positive()
    check_tol: float = positive()


@dataclass(frozen=True)
class Margins:
    cop_fraction: float = positive()
    friction_fraction: float = positive()
    motor_speed_fraction: float = positive()
    solve_backoff: float = positive()
    backoff_retries: int = nonnegative()   # re-solves after fine-grid violations
    # each re-solve multiplies the margin 1 - backoff by this; 2.0 (the default) is what
    # libraries written before the key existed used
    backoff_growth: float = positive(default=2.0)

    def __post_init__(self) -> None:
        for name in ("cop_fraction", "friction_fraction", "motor_speed_fraction", "solve_backoff"):
            if getattr(self, name) > 1.0:
                raise ValueError(f"{name} must be <= 1, got {getattr(self, name)}")
        if self.backoff_growth <= 1.0:
            raise ValueError(f"backoff_growth must be > 1, got {self.backoff_growth}")


@dataclass(frozen=True)
class Swing:
    clearance_m: float = nonnegative()
    clearance_window: tuple[float, float]

    def __post_init__(self) -> None:
        lo, hi = self.clearance_window
        if not 0.0 <= lo < hi <= 1.0:
            raise ValueError(f"clearance_window must satisfy 0 <= lo < hi <= 1, got {self.clearance_window}")


@dataclass(frozen=True)
class Guess:
    hip_height_m: float = positive()
    hip_ahead_m: float
    pitch_rad: float
    lift_m: float = nonnegative()


@dataclass(frozen=True)
class IpoptConfig:
    max_iter: int = positive()
    tol: float = positive()
    max_wall_time_s: float = positive()
    print_level: int = nonnegative()
    hessian_approximation: str    # "exact" (symbolic, slower to build) or "limited-memory" (L-BFGS)

    def __post_init__(self) -> None:
        if self.hessian_approximation not in ("exact", "limited-memory"):
            raise ValueError(f"hessian_approximation must be exact or limited-memory, got {self.hessian_approximation!r}")


@dataclass(frozen=True)
class OcpConfig:
    timing: Timing
    spline: SplineConfig
    grid: Grid
    margins: Margins
    swing: Swing
    knee_min_rad: float = nonnegative()
    guess: Guess
    ipopt: IpoptConfig
    cost_scale: float = positive()
    actuation: Literal["sea", "rigid"] = "sea"   # rigid: the equivalent stiff robot (item 6 of the issue)

    @property
    def duration_s(self) -> float:
        return self.timing.ssp_s + self.timing.dsp_s


def load_ocp_config(path: str | Path = DEFAULT_OCP_YAML) -> OcpConfig:
    """Load and validate ``configs/ocp.yaml``."""
    return load(OcpConfig, path, "ocp")


def parameterization(cfg: OcpConfig) -> StepParameterization:
    s = cfg.spline
    return StepParameterization(cfg.timing.ssp_s, cfg.timing.dsp_s, s.knot_interval_s, s.degree,
                                s.alpha_intervals, s.alpha_degree)
