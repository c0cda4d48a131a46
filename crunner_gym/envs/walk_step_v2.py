"""``CRunnerStep-v2``, ``CRunnerStepPush-v2``, ``CRunnerStepSeesaw-v2``: the step envs of
:mod:`crunner_gym.envs.walk_step` whose decision also sets the balancer's damping (issue [rl]);
everything not listed here is as there.

Description
    The same system and decision points (each lift-off, and the end of a push in single support).
    The decision adds a third part: the damping ratio xi of the balancer's CoM compliance
    (D_CoM of eq. (18), by the generalized-eigenvalue design on the Cartesian mass, eq. (29);
    configured ``balancer.com_damping_ratio``, the paper's 0.3), held until the next decision.
    A push showed the inner loop's share in recovery: the same ratio of 0.7 for every tick
    lets every planner hold 5 - 10 N s more forward (``crunner push-eval --controller-set``,
    issue [recovery]), and no planner's step-placement residual had gained anything; here the
    policy chooses the damping per step, while walking and after a push (in a probe on push-eval's
    protocol the gain came from the damping while walking, the state a push meets, not from
    damping only after it: README, [rl]).

Action Space
    ``Box(-1, 1, (3,), float32)``: ``action[0]`` and ``action[1]`` as in ``CRunnerStep-v1``
    (the landing [m] and the next single-support [s] residuals); ``action[2]`` the CoM damping
    ratio from this decision to the next, piecewise linear over ``damping_range``
    ``(xi_lo, xi_hi)`` (default (0.1, 1.0)): -1 is xi_lo, 0 the configured ratio xi_0, +1 xi_hi.
    The zero action is the planner and the configured controller alone, tick for tick the
    ``CRunnerStep-v1`` system.

Observation Space
    ``Box(-inf, inf, (48,), float64)``: ``CRunnerStep-v1``'s 47 entries, then

    ===== ================================================================= ==========
    index observation                                                       unit
    ===== ================================================================= ==========
    47    the CoM damping ratio in effect (the last decision's)             1
    ===== ================================================================= ==========

Arguments
    ``CRunnerStep-v1``'s, and

    ================== ================================================ =====================
    keyword            meaning                                          default
    ================== ================================================ =====================
    ``damping_range``  (xi_lo, xi_hi) of ``action[2]`` = -1, +1; with   (0.1, 1.0)
                       0 < xi_lo <= xi_0 <= xi_hi
    ================== ================================================ =====================

Version History
    v2: initial release: the damping part of the action (``action[2]``) and the observation's
    index 47 are new; everything else is ``CRunnerStep-v1``.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from crunner_gym.envs.walk_step import OBS_SIZE as OBS_SIZE_V1
from crunner_gym.envs.walk_step import CRunnerStepEnv

OBS_SIZE = OBS_SIZE_V1 + 1


class CRunnerDampingStepEnv(CRunnerStepEnv):
    """The step env deciding the CoM damping too (see the module docstring)."""

    def __init__(self, damping_range: tuple[float, float] = (0.1, 1.0), **kwargs):
        super().__init__(**kwargs)
        xi_0 = self.system.controller.balancer.com_damping_ratio
        try:
            lo, hi = (float(v) for v in damping_range)
        except (TypeError, ValueError):
            raise TypeError(f"damping_range must be two numbers (xi_lo, xi_hi), got {damping_range!r}") from None
        if not (np.isfinite(hi) and 0.0 < lo <= xi_0 <= hi):
            raise ValueError(f"damping_range must satisfy 0 < xi_lo <= {xi_0:g} (the configured "
                             f"balancer.com_damping_ratio) <= xi_hi < inf, got {damping_range!r}")
        self.damping_range = (lo, hi)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_SIZE,), dtype=np.float64)

    def damping_ratio(self, a: float) -> float:
        """The CoM damping ratio of ``action[2]`` = ``a`` in [-1, 1] (module docstring)."""
        lo, hi = self.damping_range
        xi_0 = self.system.controller.balancer.com_damping_ratio
        return xi_0 + a * (hi - xi_0) if a >= 0.0 else xi_0 + a * (xi_0 - lo)

    def _apply_action(self, a: np.ndarray) -> None:
        super()._apply_action(a)
        self.walker.set_damping_ratio(self.damping_ratio(float(a[2])))

    def _get_obs(self) -> np.ndarray:
        return np.concatenate([super()._get_obs(), [self.walker.damping_ratio]])
