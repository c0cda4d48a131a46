"""``CRunnerStep-v1``, ``CRunnerStepPush-v1``, ``CRunnerStepSeesaw-v1``: the walking C-Runner with
one decision per gait step (issue [rl]); everything not listed here is as in
:mod:`crunner_gym.envs.walk_v1` (and through it :mod:`crunner_gym.envs.walk`).

Description
    The v1 system (the ``mpc-timing`` planner on the 2-D library by default), but the agent acts
    as in a semi-Markov decision process: :meth:`CRunnerStepEnv.step` applies the action, holds it,
    and runs the 1 kHz loop until the next decision point, which is

    - the next lift-off (the first tick of the next gait step), or
    - the end of a push that ends while the robot stands on one foot: a new decision then
      replaces the held one for the rest of that step. A push's end, not its onset: the
      velocity error it left is then in the observation (at its onset the robot has not felt it
      yet); a push that ends in double support gives no decision (its landing has happened, the
      next step's single support was requested at the touchdown, and the next lift-off is at
      most the double support, ssp / 3, away).

    One env step is thus one gait step (0.6 - 1.07 s of simulated time on the 2-D library), or the
    rest of one after a push. The per-tick variant (v0, v1 at ``control_rate_hz``) re-targets
    the landing every control period, and noise in that topples the walker (issue [rl]); here a
    policy's exploration noise is one landing and one timing per step.

    ``CRunnerStep-v1`` walks on a flat floor; ``CRunnerStepPush-v1`` adds random pushes on the
    trunk (:class:`~crunner_gym.pushes.RandomPushes` with impulses 5 - 30 N s: one every 3 s on
    average after the first 2 s, over 0.1 s, forward or backward; up to 30 N s, not v1's 20, so
    that the pushes reach beyond what the planner recovers alone, 10 - 20 N s);
    ``CRunnerStepSeesaw-v1`` has the see-saw.

Action Space
    ``Box(-1, 1, (2,), float32)``, taken at a decision point and held until the next one:

    - ``action[0]``: the landing residual of the current swing foot, times ``max_residual_m``
      (default 0.1 m) [m], + forward, added to eq. (17)'s shift as in v0 (the sum bounded by the
      planner's landing bounds), acting over the rest of the single support (eq. (17)'s
      3 s^2 - 2 s^3 ramp from lift-off);
    - ``action[1]``: a residual on the single support of the step after this one (the time the
      robot will stand on the foot that is landing), times ``max_timing_residual_s`` (default
      0.1 s) [s], added to the planner's choice at this step's touchdown (and at the next
      lift-off, where ``mpc-timing`` decides that step again from the state then) and clipped
      into the library's durations (double support ssp / 3), as in v1.

    Both parts can still change at a push decision, which is always before the touchdown. The
    current step's own duration cannot: the pattern generator (:mod:`crunner_gym.gait.pattern`)
    switches primitives only at step boundaries, so re-timing a step in progress is not
    supported; its timing was fixed at its lift-off (by the previous decision's ``action[1]``). Out-of-bound actions are clipped; a non-finite action or a shape other than
    (2,) is a ``ValueError``.

Observation Space
    ``Box(-inf, inf, (47,), float64)``: v1's 43 entries (:mod:`crunner_gym.envs.walk_v1`), then

    ===== ================================================================= ==========
    index observation                                                       unit
    ===== ================================================================= ==========
    43    velocity error: CoM x velocity minus the target speed             m/s
    44    instantaneous capture point relative to the stance sole point,    m
          x_CoM - x_stance + v_x / omega, omega = sqrt(g / z_CoM), z_CoM
          the CoM height above the stance sole, at least 0.1 m (Pratt et al. 2006; the
          point-mass model of Koolen et al. 2012 that
          :mod:`crunner_gym.planning.capturability` bounds pushes with)
    45    swing foot sole x relative to the stance sole point               m
    46    time left to the planned touchdown of the current step (0 in      s
          double support)
    ===== ================================================================= ==========

    The gait phase is v0's index 33-34 (sin, cos; about 0 at a lift-off decision).

Rewards
    v0's four terms, each summed over the ticks of the env step: ``reward_alive`` is
    ``w_alive`` times the env step's simulated duration, so that a return means the same per
    second of walking as in v0.

Episode End
    As v0: terminated on a fall (the env step ends at the falling tick); truncated when
    ``episode_s`` (default 20 s) of simulated time have passed: the env step in progress is cut
    there, so that an episode lasts ``episode_s`` at most whatever the step durations.

Info
    v0's keys (:data:`INFO_KEYS`), then

    - ``duration_s``: the env step's simulated duration [s] (0 at reset);
    - ``decision``: why the env step ended, the kind of decision point the observation is at:
      ``"lift-off"`` (reset too), ``"push"``, ``"fall"`` or ``"time-limit"``.

Arguments
    v1's, without ``control_rate_hz`` (the agent acts at the gait's decision points; giving it
    is a ``TypeError``).

Version History
    v1: initial release, on the v1 action (landing and single-support residuals) and system;
    the decision points, the observation's indices 43-46 and the info's ``duration_s`` and
    ``decision`` are new.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from crunner_gym.envs.walk import INFO_KEYS as INFO_KEYS_V0
from crunner_gym.envs.walk_v1 import OBS_SIZE as OBS_SIZE_V1
from crunner_gym.envs.walk_v1 import CRunnerTimingEnv

OBS_SIZE = OBS_SIZE_V1 + 4
INFO_KEYS = INFO_KEYS_V0 + ("duration_s", "decision")
DECISIONS = ("lift-off", "push", "fall", "time-limit")
Z_MIN_M = 0.1               # the CoM height the capture point's omega takes at least [m]
TIME_TOL_S = 1e-9           # simulated time accumulates 1 ms ticks: equal within this


class CRunnerStepEnv(CRunnerTimingEnv):
    """The walking C-Runner deciding once per gait step (see the module docstring)."""

    def __init__(self, **kwargs):
        if "control_rate_hz" in kwargs:
            raise TypeError("control_rate_hz is not an argument of the CRunnerStep envs: they decide at every "
                            "lift-off and after a push, not at a fixed rate")
        super().__init__(**kwargs)
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_SIZE,), dtype=np.float64)
        # no fixed env step: the per-tick envs' rate attributes do not apply (info["duration_s"])
        self.dt = self.ticks_per_step = self.max_episode_steps = None
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.system.library.par.duration_s}
        self._duration_s, self._decision = 0.0, "lift-off"

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._duration_s, self._decision = 0.0, "lift-off"
        return super().reset(seed=seed, options=options)

    # ---- the decision points ------------------------------------------------------------
    def _advance(self) -> float:
        """Tick until the next decision point (module docstring) or the episode's end; returns the
        simulated time it ran [s] and records why it stopped."""
        rollout, sim = self.rollout, self.sim
        step0 = self.walker.pattern.step_index
        t0 = sim.time
        push_ends = sorted(p.start_s + p.duration_s for p in rollout.pushes.pushes
                           if p.start_s + p.duration_s > t0 + TIME_TOL_S)
        n = 0
        while True:
            info = self._last_tick = rollout.tick()
            n += 1
            t = sim.time
            if rollout.fell:
                decision = "fall"
                break
            if info.gait.step_index != step0:
                decision = "lift-off"
                break
            ended = False
            while push_ends and t >= push_ends[0] - TIME_TOL_S:
                push_ends.pop(0)
                ended = True
            if ended and not all(info.reference.balancing):
                decision = "push"
                break
            if t >= self.episode_s - TIME_TOL_S:
                decision = "time-limit"
                break
        self._decision = decision
        self._duration_s = n * float(self.model.opt.timestep)
        return self._duration_s

    def _out_of_time(self) -> bool:
        return self.sim.time >= self.episode_s - TIME_TOL_S

    # ---- observation and info -----------------------------------------------------------
    def _get_obs(self) -> np.ndarray:
        sim, pattern = self.sim, self.walker.pattern
        gait = pattern.gait(sim.time)
        com, vcom = sim.com(), sim.com_velocity()
        stance = sim.foot_pose(gait.stance)
        swing = sim.foot_pose(1 - gait.stance)                    # sides 0 right, 1 left
        g = -float(self.model.opt.gravity[2])                     # [m/s^2]
        # at least Z_MIN_M: while falling, the pattern's stance foot can swing up to the CoM
        omega = math.sqrt(g / max(com[1] - stance[1], Z_MIN_M))  # [1/s]
        capture = com[0] - stance[0] + vcom[0] / omega            # [m]
        cur = pattern.current
        to_touchdown = max(cur.t_ssp_s - gait.phase * cur.duration_s, 0.0)
        return np.concatenate([super()._get_obs(),
                               [vcom[0] - self.target_speed_mps, capture, swing[0] - stance[0], to_touchdown]])

    def _get_info(self, terms: dict[str, float]) -> dict[str, Any]:
        return {**super()._get_info(terms), "duration_s": self._duration_s, "decision": self._decision}

