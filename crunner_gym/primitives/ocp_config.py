"""Configuration of the walking OCP (``configs/ocp.yaml``) and the step parameterization it implies.

The offline side (:mod:`optimization.ocp`) solves with it; the runtime needs it to turn a
library entry's stored controls back into a step (:mod:`crunner_gym.primitives.parameterization`): every
library stores the mapping it was made with, validated into :class:`OcpConfig`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from crunner_gym.config import CONFIG_DIR, load, nonnegative, positive
from crunner_gym.primitives.parameterization import StepParameterization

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
    # planning share of the link-torque limit |K (theta - q)| <= tau_max; 1.0 (the default)
    # is what libraries written before the key existed used
    link_torque_fraction: float = positive(default=1.0)

    def __post_init__(self) -> None:
        for name in ("cop_fraction", "friction_fraction", "motor_speed_fraction", "solve_backoff",
                     "link_torque_fraction"):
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
class Shaping:
    """Optional shaping of the gait beyond the paper's OCP.

    Every default is off and reproduces the paper's OCP exactly (eq. (5)-(13)): a bound of 0
    is the documented sentinel for "no bound", a weight of 0 for "no term". Libraries written
    before the block existed load with these defaults, i.e. as the OCP they were made with.

    * ``pitch_max_rad`` > 0: |trunk pitch - ``pitch_center_rad``| <= pitch_max_rad along the
      whole step (pitch + = leaning forward; 0 = upright);
    * ``com_z_range_m`` > 0: |z_CoM(t) - mean_t z_CoM| <= com_z_range_m / 2, so the CoM's
      vertical excursion (max - min) over the step is at most com_z_range_m;
    * ``normal_force_max_bw`` > 0: f_z,right + f_z,left <= normal_force_max_bw m g (a bound on
      the CoM's upward acceleration, z-ddot <= (bound - 1) g); >= 1, since the mean is m g;
    * ``normal_force_min_bw`` > 0: f_z,right + f_z,left >= normal_force_min_bw m g all step (a
      bound on the CoM's downward acceleration, z-ddot >= (bound - 1) g: the stance foot never
      unloaded, so it can always push back); < 1, since the mean is m g;
    * ``link_work_weight`` > 0 [N^2 m^2 s / J]: the cost becomes Gamma of eq. (5) plus this
      times the positive link work sum_j int max(q-dot_j tau_j, 0) dt, evaluated as
      sum_j int (sqrt(P_j^2 + s^2) - s) / 2 dt with s = ``link_work_smoothing_W`` (exact for a
      cyclic step, where the link powers sum to zero net work). The library's ``cost`` stays
      Gamma of eq. (5).
    """

    pitch_max_rad: float = nonnegative(default=0.0)
    pitch_center_rad: float = 0.0
    com_z_range_m: float = nonnegative(default=0.0)
    normal_force_max_bw: float = nonnegative(default=0.0)
    normal_force_min_bw: float = nonnegative(default=0.0)
    link_work_weight: float = nonnegative(default=0.0)
    link_work_smoothing_W: float = positive(default=1.0)

    def __post_init__(self) -> None:
        if 0.0 < self.normal_force_max_bw < 1.0:
            raise ValueError(f"normal_force_max_bw must be 0 (off) or >= 1 (the mean normal force is m g), "
                             f"got {self.normal_force_max_bw}")
        if not self.normal_force_min_bw < 1.0:
            raise ValueError(f"normal_force_min_bw must be 0 (off) or < 1 (the mean normal force is m g), "
                             f"got {self.normal_force_min_bw}")
        if abs(self.pitch_center_rad) >= 1.5:
            raise ValueError(f"pitch_center_rad must lie within +-1.5 rad, got {self.pitch_center_rad}")

    @property
    def active(self) -> bool:
        """Whether anything differs from the paper's OCP."""
        return any(v > 0.0 for v in (self.pitch_max_rad, self.com_z_range_m, self.normal_force_max_bw, self.normal_force_min_bw,
                                     self.link_work_weight))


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
    shaping: Shaping = field(default_factory=Shaping)   # optional posture/energy shaping; default off

    @property
    def duration_s(self) -> float:
        return self.timing.ssp_s + self.timing.dsp_s


def load_ocp_config(path: str | Path = DEFAULT_OCP_YAML) -> OcpConfig:
    """Load and validate ``configs/ocp.yaml``."""
    return load(OcpConfig, path, "ocp")


def with_ssp(cfg: OcpConfig, ssp_s: float) -> OcpConfig:
    """``cfg`` for a step of single-support duration ``ssp_s`` [s], time-scaled as a whole: the
    double support, the knot interval and the solve grid scale by ``ssp_s / cfg.timing.ssp_s``,
    so every step has the same knots per phase, the same number of parameters and the same
    grid points (the primitives over step length x duration: a primitive is then
    a function of the phase t / duration). ``with_ssp(cfg, cfg.timing.ssp_s) == cfg``."""
    ssp_s = float(ssp_s)
    if not (math.isfinite(ssp_s) and ssp_s > 0.0):
        raise ValueError(f"ssp_s must be a positive duration [s], got {ssp_s}")
    scale = ssp_s / cfg.timing.ssp_s
    if scale == 1.0:
        return cfg
    return dataclasses.replace(
        cfg, timing=Timing(ssp_s, cfg.timing.dsp_s * scale),
        spline=dataclasses.replace(cfg.spline, knot_interval_s=cfg.spline.knot_interval_s * scale),
        grid=dataclasses.replace(cfg.grid, solve_dt_s=cfg.grid.solve_dt_s * scale))


def parameterization(cfg: OcpConfig) -> StepParameterization:
    s = cfg.spline
    return StepParameterization(cfg.timing.ssp_s, cfg.timing.dsp_s, s.knot_interval_s, s.degree,
                                s.alpha_intervals, s.alpha_degree)
