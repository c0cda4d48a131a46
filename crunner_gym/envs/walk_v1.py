"""``CRunner-v1``, ``CRunnerPush-v1``, ``CRunnerSeesaw-v1``: the walking C-Runner whose step
timing adapts (issue [recovery]); everything not listed here is as in :mod:`crunner_gym.envs.walk`.

Description
    As ``CRunner-v0``, with primitives over step length x step duration (the 2-D library,
    :mod:`crunner_gym.primitives.grid`) and by default the ``mpc-timing`` step planner
    (:class:`~crunner_gym.planning.planners.TimingMpcPlanner`), which chooses the next step's
    length and single support together; steps of different durations are blended by the
    time-warped eq. (14) of :mod:`crunner_gym.gait.pattern`.

Action Space
    ``Box(-1, 1, (2,), float32)``: ``action[0]`` the landing residual as in v0 (times
    ``max_residual_m`` [m]); ``action[1]`` a residual on the next step's single-support
    duration, times ``max_timing_residual_s`` (default 0.1 s) [s], added to the planner's choice
    at the next touchdown and clipped into the library's durations (double support ssp / 3).
    With a library of one duration ``action[1]`` has no effect.

Observation Space
    ``Box(-inf, inf, (43,), float64)``: v0's 41 entries, then

    ===== ================================================================= ==========
    index observation                                                       unit
    ===== ================================================================= ==========
    41    duration T of the current step (single + double support)          s
    42    single support requested for the next step                        s
    ===== ================================================================= ==========

Arguments
    v0's, with these defaults changed or added:

    ========================= ========================================= ======================
    keyword                   meaning                                   default
    ========================= ========================================= ======================
    ``step_planner``          as v0, or "mpc-timing"                    "mpc-timing"
    ``library``               as v0, or a 2-D library (folder of        ``optimization/data/
                              ``ssp_*.npz``, a LibraryGrid)              timing`` if it has
                                                                        files, else the
                                                                        shipped 1-D library
    ``max_timing_residual_s`` single-support residual at action 1, > 0  0.1
    ========================= ========================================= ======================

Version History
    v1: the action gains the step-duration residual (``action[1]``), the observation the current
    step's duration and the next step's single support (indices 41-42); the default planner is
    ``mpc-timing`` on the 2-D library; eq. (17)'s landing shift of that planner reaches
    ``planner.timing.landing_max_m`` (0.25 m) inside the step's feasible (k, T) range, backward
    landings included. With the v0 planner, a 1-D library and a zero ``action[1]`` the states
    are those of v0. Since 2026-12-20 (the same spaces, so the same id) ``mpc-timing`` decides each
    step again at its lift-off, plans the steps after the next at the nominal timing inside their
    feasible range, and falls back to the whole foot, then to the capture-point step, when its QP
    is infeasible (:class:`~crunner_gym.planning.planners.TimingMpcPlanner`); the 2-D library
    was regenerated with the link-torque planning margin on a 0.05 s duration grid.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from crunner_gym.config import PACKAGE_ROOT
from crunner_gym.envs.walk import OBS_SIZE as OBS_SIZE_V0
from crunner_gym.envs.walk import CRunnerEnv, _positive

OBS_SIZE = OBS_SIZE_V0 + 2
DEFAULT_TIMING_LIBRARY = PACKAGE_ROOT / "optimization" / "data" / "timing"


def default_library() -> str | None:
    """The 2-D library folder where it holds libraries, else None (the shipped 1-D library)."""
    return str(DEFAULT_TIMING_LIBRARY) if any(DEFAULT_TIMING_LIBRARY.glob("ssp_*.npz")) else None


class CRunnerTimingEnv(CRunnerEnv):
    """The walking C-Runner with landing and step-duration residuals (see the module docstring)."""

    def __init__(self, step_planner: str | None = "mpc-timing", library=None, max_timing_residual_s: float = 0.1,
                 **kwargs):
        self.max_timing_residual_s = _positive("max_timing_residual_s", max_timing_residual_s, " s")
        super().__init__(step_planner=step_planner, library=library if library is not None else default_library(),
                         **kwargs)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_SIZE,), dtype=np.float64)

    def _apply_action(self, a: np.ndarray) -> None:
        super()._apply_action(a)
        self.walker.set_timing_residual(float(a[1]) * self.max_timing_residual_s)

    def _get_obs(self) -> np.ndarray:
        pattern = self.walker.pattern
        nxt = pattern.next_ssp_s
        if nxt is None:
            region = self.walker.region
            nxt = region.nominal_ssp_s if region is not None else pattern.current.t_ssp_s
        return np.concatenate([super()._get_obs(), [pattern.current.duration_s, nxt]])

