"""The walking C-Runner acting at a fixed control rate: :class:`CRunnerEnv`, registered as
``CRunner-v5``, ``CRunnerPush-v5`` and ``CRunnerSeesaw-v5`` (and their previous versions, the same
on a profile: ``CRunner*-v4`` on ``v4``, ``CRunner*-v3`` on ``v3``, ``CRunner*-v2`` on ``paper``).

Description
    The DLR C-Runner SEA biped (67 kg, six series-elastic joints) walks in the sagittal plane
    under the paper's model-based system: primitives from the optimal-control library, eq. (14)
    blends, the step planner at every touchdown (the MPC of eq. (15)-(16) by default), the
    swing-foot adjustment of eq. (17), the passivity-based balancer of eq. (18)-(22) and the SEA
    cascade of eq. (30)-(31), all at 1 kHz inside :meth:`CRunnerEnv.step`. The env is a
    :class:`~crunner_gym.system.WalkingSystem` run by the one closed loop,
    :class:`~crunner_gym.rollout.Rollout` (both held by a
    :class:`~crunner_gym.envs.task.WalkingTask`); it has no loop of its own. The agent acts
    every ``1 / control_rate_hz`` seconds with residuals on what the system decides (by default
    the landing position of the current swing foot, added to what the planner proposes): a zero
    action is the model-based system alone.

    With ``library`` a 2-D library (a folder of ``ssp_*.npz``, primitives over step length x
    step duration, :mod:`crunner_gym.primitives.grid`) and ``step_planner="mpc-timing"``
    (:class:`~crunner_gym.planning.planners.TimingMpcPlanner`, the next step's length and single
    support chosen together), the step timing adapts too; steps of different durations are
    blended by the time-warped eq. (14) of :mod:`crunner_gym.gait.pattern`.

    ``CRunner-v5`` walks on a flat floor; ``CRunnerPush-v5`` adds random pushes on the trunk
    (:class:`~crunner_gym.pushes.RandomPushes` defaults: one every 3 s on average after the
    first 2 s, 5 - 20 N s over 0.1 s, forward or backward); ``CRunnerSeesaw-v5`` puts the
    see-saw of :mod:`crunner_gym.terrain` (100 mm high, unknown to the controller) in the way.

Action Space
    ``Box(-1, 1, (len(residuals),), float32)``, one entry per name of ``residuals``, in the
    order given (default ``("landing",)``: shape (1,)):

    - ``"landing"``: the landing residual of the current swing foot, times ``max_residual_m``
      (default 0.1 m) [m], + forward, added to eq. (17)'s shift (the sum is bounded by the
      planner's landing bounds, ``walking.adjustment.max_m`` for the MPC);
    - ``"timing"``: a residual on the next step's single support, times
      ``max_timing_residual_s`` (default 0.1 s) [s], added to the planner's choice at the next
      touchdown and clipped into the library's durations (double support ssp / 3); no effect
      with a library of one duration;
    - ``"damping"``: the damping ratio xi of the balancer's CoM compliance (D_CoM of eq. (18),
      by the generalized-eigenvalue design of eq. (29)), piecewise linear over
      ``damping_range`` (xi_lo, xi_hi): -1 is xi_lo, 0 the configured
      ``balancer.com_damping_ratio`` xi_0, +1 xi_hi.

    A residual the agent does not act on stays at zero (the configured damping). Out-of-bound
    actions are clipped; a non-finite action or another shape is a ``ValueError``. With
    ``residual_gate_mps`` v_gate the clipped action is scaled by a gate on the CoM velocity error
    at the step, g = clip(|v_x - target speed| / v_gate - 1, 0, 1): zero while the robot walks
    within v_gate of its speed (undisturbed walking is the model-based system's, bit for bit),
    the whole action from 2 v_gate (``task.gate`` is the last step's).

Observation Space
    ``Box(-inf, inf, (43,), float64)``; ``observation_structure`` maps each name to its index
    or slice:

    ===== ======================= ============================================= ==========
    index name                    observation                                   unit
    ===== ======================= ============================================= ==========
    0     base_height             base (hip axis) height z                      m
    1     base_pitch              base pitch                                    rad
    2-4   base_velocity           base velocity dx, dz, dpitch                  m/s, rad/s
    5-10  joint_angles            joint angles q: hip, knee, ankle right, then  rad
                                  left
    11-16 joint_rates             joint rates dq (same order)                   rad/s
    17-22 spring_torques          spring torques K (theta - q) / 100            100 N m
    23-28 motor_rates             motor (rotor) rates dtheta, link side         rad/s
    29-30 com_from_stance         CoM relative to the stance sole point, x, z   m
    31-32 com_velocity            CoM velocity, x and z                         m/s
    33-34 gait_phase              gait phase of the step (0 at lift-off), sin,  1
                                  cos
    35    stance_leg              stance leg: +1 right, -1 left                 1
    36-37 feet_in_contact         feet in contact, right and left: 1 or 0       1
    38    next_step_length        the step length the planner chose for the     m
                                  next step
    39    landing_shift           the current landing shift of the swing foot   m
                                  (eq. (17) + residual)
    40    target_speed            target walking speed                          m/s
    41    step_duration           duration T of the current step (single +      s
                                  double support)
    42    next_single_support     single support requested for the next step    s
    ===== ======================= ============================================= ==========

Rewards
    The reward is the sum of four named terms, each also in ``info``:

    - ``reward_progress`` = ``w_progress`` * (CoM x after the step - before) (default 10 per m);
    - ``reward_alive`` = ``w_alive`` * the step's simulated duration for a step that does not
      fall (default 1 per s);
    - ``reward_effort`` = -``w_effort`` * int tau_m' tau_m dt over the step, eq. (5)
      (default 1e-6 per N^2 m^2 s);
    - ``reward_fall`` = -``w_fall`` on the step that falls, else 0 (default 50).

Starting State
    The lift-off state of the start primitive (in-place stepping, right foot standing), exact:
    positions, velocities and the springs' preload. Then, in the style of Walker2d-v5, uniform
    noise in [-``reset_noise_scale``, ``reset_noise_scale``] (default 5e-3) is added to every
    position of the robot (base x, z, pitch [m, m, rad], joints and rotors [rad]) and every
    velocity, so that seeds matter; ``reset_noise_scale=0`` starts exactly. With
    ``randomization`` on, a randomized robot (:mod:`crunner_gym.envs.randomize`) is built first.
    Every reset starts a fresh controller (no warm start carried over from the last episode), so
    ``reset(seed=s)`` and the actions determine the episode. Random pushes are drawn at reset for
    the whole episode; ``reset(options={"pushes": [Push, ...]})`` adds given ones (the only
    option; another key is a ``ValueError``), :meth:`CRunnerEnv.schedule_push` adds one during
    the episode. The draws come from ``np_random`` in this order: robot, pushes, noise, and with
    noisy sensing (``realism``) the seed of the sensors' noise.

Episode End
    Terminated on a fall (``configs/walking.yaml``'s ``fall``, one criterion for every rollout):
    a robot part other than a foot touching floor or terrain, the base below
    ``fall.base_height_min_m`` (0.55 m), or a diverged simulation. Truncated when ``episode_s``
    (default 20 s) of simulated time have passed: after ``ceil(episode_s / dt)`` steps, at any
    control rate; the env truncates itself (no ``TimeLimit`` wrapper is registered).

Info
    ``reset`` and ``step`` return the same keys (:data:`~crunner_gym.envs.task.INFO_KEYS`; at
    reset the reward terms are 0):

    - ``reward_progress``, ``reward_alive``, ``reward_effort``, ``reward_fall``: the reward
      terms above (they sum to the reward) [1];
    - ``time_s``: simulated time since the reset [s];
    - ``com_x_m``: CoM x [m]; ``com_velocity_mps``: CoM x velocity [m/s];
    - ``step_length_m``: the step length k of the step being walked [m];
    - ``foot_wrenches``: floor-on-foot wrenches [f_x, f_z, tau_y] of the right and left foot,
      shape (2, 3) [N, N, N m] (moment at the sole point, see :mod:`crunner_gym.robot.sim`);
    - ``motor_power_W``: motor mechanical power theta_dot * tau_m per joint, shape (6,) [W];
    - ``limit_counts``: ticks since the reset at which an actuator limit was met,
      ``{"motor_torque", "motor_speed", "link_torque"}`` [ticks];
    - ``planner_failures``: step-planner solves that failed since the reset (the nominal step
      stood in) [count];
    - ``qp_infeasible_ticks``: ticks since the reset at which the balancer's force QP took its
      fallback [ticks];
    - ``push_force_N``: the push on the trunk at ``time_s``, + forward [N].

Arguments
    ``gym.make("CRunner-v5", **kwargs)`` (or :class:`CRunnerEnv` directly) takes:

    ========================= ============================================= ===================
    keyword                   meaning                                       default
    ========================= ============================================= ===================
    ``residuals``             names from ("landing", "timing", "damping"):  ("landing",)
                              what the agent acts on, in the action's order
    ``step_planner``          "mpc", "heuristic", "none" or "mpc-timing"    None: walking.yaml's
    ``target_speed_mps``      walking speed [m/s], within the library's     None: walking.yaml's
                              step lengths over the step duration
                              (0 - 0.46875 on the shipped library)
    ``control_rate_hz``       agent rate [Hz]; divides the 1 kHz physics    10
    ``max_residual_m``        landing residual at action 1 [m], > 0         0.1
    ``max_timing_residual_s`` single-support residual at action 1 [s], > 0  0.1
    ``damping_range``         (xi_lo, xi_hi) of the damping at -1, +1, with (0.1, 1.0)
                              0 < xi_lo <= xi_0 <= xi_hi
    ``residual_gate_mps``     v_gate of the action's gate [m/s], > 0, or    None (no gate)
                              None (Action Space)
    ``episode_s``             episode length [s], > 0                       20
    ``pushes``                :class:`~crunner_gym.pushes.RandomPushes`, a  None (Push-v4: the
                              mapping of its fields (the others its         defaults)
                              defaults, not the id's), or None
    ``randomization``         :class:`~crunner_gym.envs.randomize.          None
                              Randomization` or None
    ``reset_noise_scale``     start-state noise, >= 0 [m, rad, m/s, rad/s]  5e-3
    ``terrain``               "flat", "seesaw" or a                         "flat" (Seesaw-v4:
                              :class:`~crunner_gym.terrain.Seesaw`          "seesaw")
    ``generator``             a learned primitive generator or its folder   None: interpolation
    ``library``               a PrimitiveLibrary or its .npz file, or a 2-D None: the shipped
                              library folder (``ssp_*.npz``)                1-D one
    ``realism``               actuator and sensing non-idealities           None: "ideal" (none)
                              (:mod:`crunner_gym.robot.realism`): a
                              profile of configs/realism.yaml ("ideal",
                              "realistic"), a mapping of the fields to
                              change from the ideal robot, or a Realism
    ``walking``               WalkingConfig or mapping of fields to change  configs/walking.yaml
    ``controller``            ControllerConfig or mapping                   configs/controller.yaml
    ``planner``               PlannerConfig or mapping                      configs/planner.yaml
    ``profile``               a named configuration of                      None: "default" (the
                              configs/profiles.yaml beneath ``walking``     files; -v2: "paper")
                              and ``controller`` ("paper": the paper's
                              inner loop)
    ``w_progress``,           reward weights, >= 0                          10, 1, 1e-6, 50
    ``w_alive``,
    ``w_effort``,
    ``w_fall``
    ``render_mode``           None or "rgb_array" (headless)                None
    ``width``, ``height``     frame size [px], up to 1920 x 1080            480, 320
    ========================= ============================================= ===================

    Every argument is checked at construction: a wrong type is a ``TypeError``, a value outside
    its range a ``ValueError`` naming the argument and the range, a bad configuration field a
    :class:`~crunner_gym.config.ConfigError` (a ``ValueError``) naming the dotted key; the
    target speed's range is :class:`~crunner_gym.system.WalkingSystem`'s check. ``step_planner`` and
    ``target_speed_mps`` override the same fields of ``walking``. The fall height is
    ``walking={"fall": {"base_height_min_m": ...}}``.

    Rendering: ``rgb_array`` frames from the ``side`` camera, which tracks the robot's CoM and
    frames the whole robot (:mod:`crunner_gym.envs.rendering`); ``metadata["render_fps"]`` is
    1 / dt, so that one frame per step is a video true to simulated time
    (``gym.make(..., render_mode="rgb_array_list")`` collects them through Gymnasium's
    ``RenderCollection``).

    Attributes: ``task`` (the :class:`~crunner_gym.envs.task.WalkingTask`), ``system`` (the
    :class:`~crunner_gym.system.WalkingSystem`), ``rollout`` (its
    :class:`~crunner_gym.rollout.Rollout`), ``sim``, ``walker``, ``model``, ``data`` (the
    current episode's; a randomized reset builds new ones), ``pushes`` (the episode's
    :class:`~crunner_gym.pushes.PushSchedule`), ``dt`` [s], ``observation_structure``. A force
    written into ``data.xfrc_applied`` after a reset acts until changed: the pushes add and take
    back only their own share. The env pickles and deep-copies at any time, and a copy taken
    mid-episode continues exactly as the original.

Version History
    - v5: the double support is held while the robot lags its reference (``walking.hold``,
      :class:`~crunner_gym.gait.walker.Hold`: the pattern's clock slows in the double support
      by the capture point's lag, so that a robot pushed back keeps both feet down until it has
      caught up): on push-eval's protocol every controller recovers 5 N s more backward, the MPC
      25 / 25 N s instead of 15 / 20 (``optimization/data/README.md``, the sixth round); undisturbed
      the clock never stops. Everything else as v4; v4 is this env on the ``v4`` profile
      (``gym.make("CRunner-v5", profile="v4")``, bit for bit).
    - v4: the swing foot's target starts at its measured pose at each lift-off and joins the
      primitive's over half the single support (``walking.liftoff_blend_fraction`` 0.5: a stance
      foot that tipped onto its toe after a push is no longer yanked back flat, and the trunk
      with it), and eq. (17)'s landing shift is bounded at 0.2 m instead of 0.1 m; with both, the
      planners recover 5 N s more forward (the push-recovery ablation in
      ``optimization/data/README.md``). Everything else as v3; v3 is this env on the ``v3``
      profile (``gym.make("CRunner-v4", profile="v3")``, bit for bit).
    - v3: the default configuration is this benchmark's best at push recovery (the ``default``
      profile; the push-recovery ablation in ``optimization/data/README.md``): the balancer's CoM
      damping ratio 0.7 instead of the paper's 0.3 and the SEA cascade's velocity command held
      at 0.95 of the drive's speed limit. Everything else as v2; v2 is this env on the ``paper``
      profile (``gym.make("CRunner-v3", profile="paper")``, bit for bit).
    - v2: one env class for every action: the ``residuals`` keyword names what the agent acts
      on (``("landing",)`` by default: v0's action; ``("landing", "timing")`` with
      ``step_planner="mpc-timing"`` and a 2-D ``library`` is v1); the observation is v1's 43
      entries whatever the residuals (v0's 41 and the step timing, indices 41-42), with
      ``observation_structure``; ``pushes`` takes a mapping of RandomPushes fields; the damping
      residual is new for the per-tick env. With the same keywords the states are those of
      v0 / v1.
    - v1: the action gained the step-duration residual, the observation the current step's
      duration and the next single support; the default planner was ``mpc-timing`` on the 2-D
      library.
    - v0: initial release: the landing residual, a 41-entry observation, the MPC on the 1-D
      library.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crunner_gym.envs.arguments import whole_ticks
from crunner_gym.envs.task import OBS_SIZE, OBSERVATION_STRUCTURE, REWARD_TERMS, WalkingTask, task_attributes

RENDER_MODES = ("rgb_array",)


@task_attributes
class CRunnerEnv(gym.Env):
    """The walking C-Runner, residuals at ``control_rate_hz`` (see the module docstring)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 10}
    observation_structure = dict(OBSERVATION_STRUCTURE)

    def __init__(self, residuals=("landing",), control_rate_hz: float = 10.0, render_mode: str | None = None,
                 **kwargs: Any):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.task = WalkingTask(residuals, **kwargs)
        self.ticks_per_step = whole_ticks("control_rate_hz", control_rate_hz, self.task.timestep_s)
        self.control_rate_hz = float(control_rate_hz)
        self.dt = self.ticks_per_step * self.task.timestep_s
        self.max_episode_steps = int(math.ceil(self.task.episode_s / self.dt - 1e-9))
        fps = 1.0 / self.dt
        self.metadata = {"render_modes": list(RENDER_MODES),
                         "render_fps": int(round(fps)) if abs(fps - round(fps)) < 1e-9 else fps}
        self.action_space = self.task.action_space
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_SIZE,), dtype=np.float64)
        self._elapsed_steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.task.reset(self.np_random, options)
        self._elapsed_steps = 0
        return self.task.observation(), self.task.info({k: 0.0 for k in REWARD_TERMS})

    def step(self, action):
        task = self.task
        task.act(action)
        start = task.progress()
        n = 0
        while n < self.ticks_per_step and not task.rollout.fell:     # the 1 kHz loop of one env step, or less on a fall
            n += task.advance(self.ticks_per_step - n)
        fell = bool(task.rollout.fell)
        self._elapsed_steps += 1
        reward, terms = task.reward(start, fell, n * task.timestep_s)
        obs = task.observation()
        truncated = not fell and self._elapsed_steps >= self.max_episode_steps
        return obs, reward, fell, truncated, task.info(terms)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: make the env with render_mode='rgb_array'")
            return None
        return self.task.frame()

    def close(self):
        self.task.camera.close()
