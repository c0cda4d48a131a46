"""The walking C-Runner deciding once per footstep: :class:`CRunnerFootstepEnv`, registered as
``CRunnerFootstep-v3``, ``CRunnerFootstepPush-v3`` and ``CRunnerFootstepSeesaw-v3`` (and their
previous versions, the same on a profile: ``-v2`` on ``v4``, ``-v1`` on ``v3``, ``-v0`` on
``paper``); what is not listed here is as in :mod:`crunner_gym.envs.per_tick`.

Description
    The walking system of :class:`~crunner_gym.envs.per_tick.CRunnerEnv` (by default the
    ``mpc-timing`` planner on the 2-D library, ``optimization/data/timing``), but the agent acts
    as in a semi-Markov decision process: :meth:`CRunnerFootstepEnv.step` applies the action,
    holds it, and runs the 1 kHz loop until the next decision point, which is

    - the next lift-off (the first tick of the next gait step), or
    - the end of a push that ends while the robot stands on one foot: a new decision then
      replaces the held one for the rest of that step. A push's end, not its onset: the
      velocity error it left is then in the observation (at its onset the robot has not felt it
      yet); a push that ends in double support gives no decision (its landing has happened, the
      next step's single support was requested at the touchdown, and the next lift-off is at
      most the double support, ssp / 3, away).

    One env step is thus one gait step (0.6 - 1.07 s of simulated time on the 2-D library), or
    the rest of one after a push: a policy's exploration noise is one landing and one timing per
    step, where the per-tick env re-targets the landing every control period.

    ``CRunnerFootstep-v3`` walks on a flat floor; ``CRunnerFootstepPush-v3`` adds random pushes
    on the trunk (:class:`~crunner_gym.pushes.RandomPushes` with impulses 5 - 30 N s: one every
    3 s on average after the first 2 s, over 0.1 s, forward or backward; up to 30 N s, beyond
    what the planner recovers alone); ``CRunnerFootstepSeesaw-v3`` has the see-saw.

Action Space
    ``Box(-1, 1, (len(residuals),), float32)``, default ``("landing", "timing")``: the residuals
    of the per-tick env, taken at a decision point and held until the next one:

    - ``"landing"``: acts over the rest of the single support (eq. (17)'s 3 s^2 - 2 s^3 ramp
      from lift-off);
    - ``"timing"``: the single support of the step after this one (the time the robot will stand
      on the foot that is landing), added to the planner's choice at this step's touchdown (and
      at the next lift-off, where ``mpc-timing`` decides that step again from the state then);
    - ``"damping"``: the CoM damping ratio from this decision to the next.

    Every part can still change at a push decision, which is always before the touchdown. The
    current step's own duration cannot: the pattern generator (:mod:`crunner_gym.gait.pattern`)
    switches primitives only at step boundaries; its timing was fixed at its lift-off.

Observation Space
    ``Box(-inf, inf, (48,), float64)``: the per-tick env's 43 entries, then

    ===== ======================= ============================================= ==========
    index name                    observation                                   unit
    ===== ======================= ============================================= ==========
    43    velocity_error          CoM x velocity minus the target speed         m/s
    44    capture_point           instantaneous capture point relative to the   m
                                  stance sole point, x_CoM - x_stance +
                                  v_x / omega, omega = sqrt(g / z_CoM), z_CoM
                                  the CoM height above the stance sole, at
                                  least 0.1 m (Pratt et al. 2006)
    45    swing_foot              swing foot sole x relative to the stance sole m
    46    time_to_touchdown       time left to the planned touchdown of the     s
                                  current step (0 in double support)
    47    damping_ratio           the CoM damping ratio in effect (the last     1
                                  decision's; the configured one without the
                                  damping residual)
    ===== ======================= ============================================= ==========

    ``observation_structure`` maps each name (the per-tick env's and these) to its index or
    slice. The gait phase (``gait_phase``, 33-34: sin, cos) is about (0, 1) at a lift-off
    decision.

Rewards
    The per-tick env's four terms, each over the ticks of the env step: ``reward_alive`` is
    ``w_alive`` times the env step's simulated duration, so that a return means the same per
    second of walking as there.

Starting State
    As the per-tick env (the start primitive's lift-off, seeded noise, fresh controller, pushes
    drawn at the reset); the reset is the first decision point, a lift-off.

Episode End
    Terminated on a fall (the env step ends at the falling tick); truncated when ``episode_s``
    (default 20 s) of simulated time have passed: the env step in progress is cut there, so
    that an episode lasts ``episode_s`` at most whatever the step durations.

Info
    The per-tick env's keys (:data:`~crunner_gym.envs.task.INFO_KEYS`), then

    - ``duration_s``: the env step's simulated duration [s] (0 at reset);
    - ``decision``: why the env step ended, the kind of decision point the observation is at:
      ``"lift-off"`` (reset too), ``"push"``, ``"fall"`` or ``"time-limit"``.

Arguments
    The per-tick env's, without ``control_rate_hz`` (giving it is a ``TypeError``), with these
    defaults changed or added:

    ===================== ============================================= =====================
    keyword               meaning                                       default
    ===================== ============================================= =====================
    ``residuals``         as the per-tick env                           ("landing", "timing")
    ``step_planner``      as the per-tick env                           "mpc-timing"
    ``library``           as the per-tick env                           ``optimization/data/
                                                                        timing`` if it has
                                                                        files, else the
                                                                        shipped 1-D library
    ``render_mode``       None, "rgb_array" (the frame at the decision) None
                          or "rgb_array_list" (frames every
                          1 / ``render_fps`` s of simulated time)
    ``render_fps``        frame rate of "rgb_array_list" [Hz]; divides  25
                          the 1 kHz physics
    ===================== ============================================= =====================

    Rendering: with ``"rgb_array_list"`` :meth:`render` returns the frames taken since the last
    call (at the reset, then every 1 / ``render_fps`` s of simulated time), so that writing
    them at ``metadata["render_fps"]`` is a video true to simulated time (``crunner video``
    does). Gymnasium's ``RecordVideo`` keeps only the last frame of each list per step, one
    frame per decision.

Version History
    v3: the default configuration of ``CRunner-v5`` (the double support held while the robot
    lags its reference, ``walking.hold``); v2 is this env on the ``v4`` profile, bit for bit.
    v2: the default configuration of ``CRunner-v4`` (the swing from the measured foot at each
    lift-off, eq. (17)'s bound 0.2 m); v1 is this env on the ``v3`` profile, bit for bit.
    v1: the default configuration of ``CRunner-v3`` (the ``default`` profile: CoM damping ratio
    0.7, the velocity command at 0.95 of the drive's speed limit); v0 is this env on the
    ``paper`` profile, bit for bit.
    v0: initial release; it replaces ``CRunnerStep*-v1`` (residuals ``("landing", "timing")``)
    and ``CRunnerStep*-v2`` (``("landing", "timing", "damping")``) with the same dynamics, the
    observation always the 48 entries (entry 47 the damping ratio in effect), and
    ``render_mode="rgb_array_list"``.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crunner_gym.envs.arguments import TIME_TOL_S, whole_ticks
from crunner_gym.envs.task import (INFO_KEYS as TASK_INFO_KEYS, OBS_SIZE as TASK_OBS_SIZE, OBSERVATION_STRUCTURE,
                                   REWARD_TERMS, WalkingTask, default_timing_library, task_attributes)

OBS_SIZE = TASK_OBS_SIZE + 5
FOOTSTEP_OBSERVATION = {"velocity_error": 43, "capture_point": 44, "swing_foot": 45, "time_to_touchdown": 46,
                        "damping_ratio": 47}
INFO_KEYS = TASK_INFO_KEYS + ("duration_s", "decision")
DECISIONS = ("lift-off", "push", "fall", "time-limit")
RENDER_MODES = ("rgb_array", "rgb_array_list")
Z_MIN_M = 0.1               # the CoM height the capture point's omega takes at least [m]


@task_attributes
class CRunnerFootstepEnv(gym.Env):
    """The walking C-Runner deciding at every lift-off and after a push (see the module docstring)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 25}
    observation_structure = {**OBSERVATION_STRUCTURE, **FOOTSTEP_OBSERVATION}

    def __init__(self, residuals=("landing", "timing"), step_planner: str | None = "mpc-timing", library=None,
                 render_mode: str | None = None, render_fps: float = 25.0, **kwargs: Any):
        if "control_rate_hz" in kwargs:
            raise TypeError("control_rate_hz is not an argument of the footstep env: it decides at every "
                            "lift-off and after a push, not at a fixed rate")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.task = WalkingTask(residuals, step_planner=step_planner,
                                library=library if library is not None else default_timing_library(), **kwargs)
        self.frame_ticks = whole_ticks("render_fps", render_fps, self.task.timestep_s)
        fps = 1.0 / (self.frame_ticks * self.task.timestep_s)
        self.metadata = {"render_modes": list(RENDER_MODES),
                         "render_fps": int(round(fps)) if abs(fps - round(fps)) < 1e-9 else fps}
        self.action_space = self.task.action_space
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_SIZE,), dtype=np.float64)
        self._duration_s, self._decision = 0.0, "lift-off"
        self._frames: list[np.ndarray] = []
        self._ticks = 0                 # ticks since the reset (the frame clock)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.task.reset(self.np_random, options)
        self._duration_s, self._decision = 0.0, "lift-off"
        self._ticks = 0
        self._frames = [self.task.frame()] if self.render_mode == "rgb_array_list" else []
        return self._observation(), self._info({k: 0.0 for k in REWARD_TERMS})

    def step(self, action):
        task = self.task
        task.act(action)
        start = task.progress()
        self._advance()
        fell = bool(task.rollout.fell)
        reward, terms = task.reward(start, fell, self._duration_s)
        obs = self._observation()
        truncated = not fell and task.sim.time >= task.episode_s - TIME_TOL_S
        return obs, reward, fell, truncated, self._info(terms)

    def _advance(self) -> None:
        """Tick until the next decision point (module docstring) or the episode's end; records the
        simulated time it ran and why it stopped, and with ``rgb_array_list`` the frames."""
        task = self.task
        rollout, sim = task.rollout, task.sim
        step0 = task.walker.pattern.step_index
        t0 = sim.time
        push_ends = sorted(p.start_s + p.duration_s for p in rollout.pushes.pushes
                           if p.start_s + p.duration_s > t0 + TIME_TOL_S)
        collect = self.render_mode == "rgb_array_list"
        n = 0
        while True:
            if collect:
                task.tick()
                n += 1
                self._ticks += 1
                if self._ticks % self.frame_ticks == 0:
                    self._frames.append(task.frame())
            else:       # the ticks up to the next tick that can be a decision point: an event, a push's end, the limit
                k = task.advance(sys.maxsize, min([task.episode_s, *push_ends[:1]]) - TIME_TOL_S)
                n += k
                self._ticks += k
            info = task.last_tick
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
            if t >= task.episode_s - TIME_TOL_S:
                decision = "time-limit"
                break
        self._decision = decision
        self._duration_s = n * task.timestep_s

    def _observation(self) -> np.ndarray:
        task = self.task
        sim, walker = task.sim, task.walker
        pattern = walker.pattern
        gait = walker.gait()
        com, vcom = sim.com(), sim.com_velocity()
        stance = sim.foot_pose(gait.stance)
        swing = sim.foot_pose(1 - gait.stance)                    # sides 0 right, 1 left
        g = -float(sim.model.opt.gravity[2])                      # [m/s^2]
        # at least Z_MIN_M: while falling, the pattern's stance foot can swing up to the CoM
        omega = math.sqrt(g / max(com[1] - stance[1], Z_MIN_M))  # [1/s]
        capture = com[0] - stance[0] + vcom[0] / omega            # [m]
        cur = pattern.current
        to_touchdown = max(cur.t_ssp_s - gait.phase * cur.duration_s, 0.0)
        return np.concatenate([task.observation(), [vcom[0] - task.system.walking.target_speed_mps, capture,
                                                    swing[0] - stance[0], to_touchdown, walker.damping_ratio]])

    def _info(self, terms: dict[str, float]) -> dict[str, Any]:
        return {**self.task.info(terms), "duration_s": self._duration_s, "decision": self._decision}

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: make the env with render_mode='rgb_array' or "
                            "'rgb_array_list'")
            return None
        if self.render_mode == "rgb_array":
            return self.task.frame()
        frames, self._frames = self._frames, []
        return frames

    def close(self):
        self.task.camera.close()
