"""Gymnasium environments of the walking C-Runner: ``CRunner-v0``, ``CRunnerPush-v0``,
``CRunnerSeesaw-v0``.

Description
    The DLR C-Runner SEA biped (67 kg, six series-elastic joints) walks in the sagittal plane
    under the paper's model-based system: primitives from the optimal-control library, eq. (14)
    blends, the step planner at every touchdown (the MPC of eq. (15)-(16) by default), the
    swing-foot adjustment of eq. (17), the passivity-based balancer of eq. (18)-(22) and the SEA
    cascade of eq. (30)-(31), all at 1 kHz inside :meth:`CRunnerEnv.step`. The env is a
    :class:`~crunner_gym.system.WalkingSystem` run by the one closed loop,
    :class:`~crunner_gym.rollout.Rollout`; it has no loop of its own. The agent acts at
    ``control_rate_hz`` with a residual on the landing position of the current swing foot,
    added to what the planner proposes: a zero action is the model-based system alone.

    ``CRunner-v0`` walks on a flat floor; ``CRunnerPush-v0`` adds random pushes on the trunk
    (:class:`~crunner_gym.pushes.RandomPushes` defaults: one every 3 s on average after the
    first 2 s, 5 - 20 N s over 0.1 s, forward or backward); ``CRunnerSeesaw-v0`` puts the
    see-saw of :mod:`crunner_gym.terrain` (100 mm high, unknown to the controller) in the way.

Action Space
    ``Box(-1, 1, (1,), float32)``: the landing residual as a fraction of ``max_residual_m``
    (default 0.1 m): ``action[0] * max_residual_m`` [m], + forward, added to eq. (17)'s shift
    of the current swing foot (the sum is bounded by ``walking.adjustment.max_m``). Out-of-bound
    actions are clipped; a non-finite action or a shape other than (1,) is a ``ValueError``.

Observation Space
    ``Box(-inf, inf, (41,), float64)``, in this order:

    ===== ================================================================= ==========
    index observation                                                       unit
    ===== ================================================================= ==========
    0     base (hip axis) height z                                          m
    1     base pitch                                                        rad
    2-4   base velocity dx, dz, dpitch                                      m/s, rad/s
    5-10  joint angles q: hip, knee, ankle right, then left                 rad
    11-16 joint rates dq (same order)                                       rad/s
    17-22 spring torques K (theta - q) / 100                                100 N m
    23-28 motor (rotor) rates dtheta, link side                             rad/s
    29-30 CoM relative to the stance sole point, x and z                    m
    31-32 CoM velocity, x and z                                             m/s
    33-34 gait phase of the step (0 at lift-off), sin and cos               1
    35    stance leg: +1 right, -1 left                                     1
    36-37 feet in contact, right and left: 1 or 0                           1
    38    the step length the planner chose for the next step               m
    39    the current landing shift of the swing foot (eq. (17) + residual) m
    40    target walking speed                                              m/s
    ===== ================================================================= ==========

Rewards
    The reward is the sum of four named terms, each also in ``info``:

    - ``reward_progress`` = ``w_progress`` * (CoM x after the step - before) (default 10 per m);
    - ``reward_alive`` = ``w_alive`` * dt for a step that does not fall (default 1 per s);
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
    ``reset`` and ``step`` return the same keys (:data:`INFO_KEYS`; at reset the reward terms are
    0):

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
    ``gym.make("CRunner-v0", **kwargs)`` (or :class:`CRunnerEnv` directly) takes:

    ===================== ============================================= ===================
    keyword               meaning                                       default
    ===================== ============================================= ===================
    ``step_planner``      "mpc", "heuristic", "none" or "mpc-timing"    None: walking.yaml's
    ``target_speed_mps``  walking speed [m/s], within the library's     None: walking.yaml's
                          step lengths over the step duration (0 - 0.5625)
    ``control_rate_hz``   agent rate [Hz]; divides the 1 kHz physics    10
    ``max_residual_m``    landing residual at action 1 [m], > 0         0.1
    ``episode_s``         episode length [s], > 0                       20
    ``pushes``            :class:`~crunner_gym.pushes.RandomPushes`     None (Push-v0: the
                          or None                                       defaults)
    ``randomization``     :class:`~crunner_gym.envs.randomize.          None
                          Randomization` or None
    ``reset_noise_scale`` start-state noise, >= 0 [m, rad, m/s, rad/s]  5e-3
    ``terrain``           "flat", "seesaw" or a                         "flat" (Seesaw-v0:
                          :class:`~crunner_gym.terrain.Seesaw`          "seesaw")
    ``generator``         a learned primitive generator or its folder   None: interpolation
    ``library``           a PrimitiveLibrary or its .npz file (or a     None: the shipped one
                          2-D library folder: see CRunner-v1)
    ``realism``           actuator and sensing non-idealities           None: "ideal" (none)
                          (:mod:`crunner_gym.robot.realism`): a
                          profile of configs/realism.yaml ("ideal",
                          "realistic"), a mapping of the fields to
                          change from the ideal robot, or a Realism
    ``walking``           WalkingConfig or mapping of fields to change  configs/walking.yaml
    ``controller``        ControllerConfig or mapping                   configs/controller.yaml
    ``planner``           PlannerConfig or mapping                      configs/planner.yaml
    ``w_progress``,       reward weights, >= 0                          10, 1, 1e-6, 50
    ``w_alive``,
    ``w_effort``,
    ``w_fall``
    ``render_mode``       None or "rgb_array" (headless)                None
    ``width``, ``height`` frame size [px], up to 1920 x 1080            480, 320
    ===================== ============================================= ===================

    Every argument is checked at construction: a wrong type is a ``TypeError``, a value outside
    its range a ``ValueError`` naming the argument and the range, a bad configuration field a
    :class:`~crunner_gym.config.ConfigError` naming the dotted key. ``step_planner`` and
    ``target_speed_mps`` override the same fields of ``walking``. The fall height is
    ``walking={"fall": {"base_height_min_m": ...}}``.

    Rendering: ``rgb_array`` frames from the ``side`` camera, which tracks the robot's CoM and
    frames the whole robot; sky, floor grid (0.25 m squares) and colours (right leg orange, left
    leg blue) are in the MJCF (:mod:`crunner_gym.robot.mjcf`). Headless through EGL:
    ``import crunner_gym`` sets ``MUJOCO_GL=egl`` unless set, which takes effect only if mujoco
    is not imported before it. ``metadata["render_fps"]`` is 1 / dt.

    Attributes: ``system`` (the :class:`~crunner_gym.system.WalkingSystem`), ``rollout`` (its
    :class:`~crunner_gym.rollout.Rollout`), ``sim``, ``walker``, ``model``, ``data`` (the
    current episode's; a randomized reset builds new ones), ``pushes`` (the episode's
    :class:`~crunner_gym.pushes.PushSchedule`), ``dt`` [s]. A force written into
    ``data.xfrc_applied`` after a reset acts until changed: the pushes add and take back only
    their own share, nothing else in the env touches it (a reset clears it, as it does the
    whole state). The env pickles and deep-copies at any time, and a copy taken mid-episode
    continues exactly as the original.

Version History
    v0: initial release. Changed since, with the same action and observation:

    - the env runs :class:`~crunner_gym.system.WalkingSystem` through
      :class:`~crunner_gym.rollout.Rollout` (the closed loop every command uses; with a zero
      action and no pushes or noise the states are those of the first release);
    - seeded reset noise (``reset_noise_scale``, default 5e-3; 0 restores the exact start);
    - every reset starts a fresh controller, so the same seed gives the same episode whatever
      ran before;
    - the episode length is ``episode_s`` seconds at every control rate, the env truncating
      itself: the registrations no longer carry ``max_episode_steps=200`` (which was 20 s only
      at 10 Hz);
    - the fall criterion is ``walking.fall.base_height_min_m`` (the ``fall_height_m`` argument
      is gone; same 0.55 m);
    - ``walking``, ``controller`` and ``planner`` configuration arguments; ``terrain`` also takes
      a :class:`~crunner_gym.terrain.Seesaw`; arguments checked at construction;
    - ``metadata["render_fps"]`` = 1 / dt per instance (was 25 at every rate);
    - ``info`` adds ``time_s``, ``qp_infeasible_ticks`` and ``push_force_N``, and reset's
      ``info`` has the same keys as step's; unknown ``reset`` options are an error;
    - forces written into ``data.xfrc_applied`` act (pushes no longer overwrite them);
    - pickling and deep copies (mid-episode too); ``step`` before ``reset`` raises
      ``ResetNeeded``;
    - rendering: sky gradient, coloured legs, a closer tracking camera;
    - ``realism``: motor friction, torque-sensing noise and bias, encoder quantization, control
      latency, torque lag, base-estimate noise (default none: the states are those without it);
    - ``step_planner="mpc-timing"`` and 2-D library folders are accepted (with a zero action and
      the defaults the states are unchanged); ``CRunner-v1`` (:mod:`crunner_gym.envs.walk_v1`) adds
      the step-duration residual to the action and the step timing to the observation.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from crunner_gym.config import with_overrides
from crunner_gym.control.params import ControllerConfig
from crunner_gym.envs.randomize import Randomization
from crunner_gym.gait.pattern import RIGHT
from crunner_gym.gait.walker import Walker, WalkingConfig, load_walking
from crunner_gym.planning.mpc import PlannerConfig
from crunner_gym.planning.planners import PLANNERS
from crunner_gym.primitives.generators import Generator
from crunner_gym.primitives.library import PrimitiveLibrary
from crunner_gym.pushes import Push, PushSchedule, RandomPushes
from crunner_gym.robot.realism import Realism
from crunner_gym.rollout import Rollout
from crunner_gym.system import WalkingSystem
from crunner_gym.terrain import Seesaw

OBS_SIZE = 41
INFO_KEYS = ("reward_progress", "reward_alive", "reward_effort", "reward_fall", "time_s", "com_x_m",
             "com_velocity_mps", "step_length_m", "foot_wrenches", "motor_power_W", "limit_counts",
             "planner_failures", "qp_infeasible_ticks", "push_force_N")
REWARD_TERMS = ("reward_progress", "reward_alive", "reward_effort", "reward_fall")
RESET_OPTIONS = ("pushes",)
TERRAINS = ("flat", "seesaw")
RENDER_MODES = ("rgb_array",)


# ---- argument checks ----------------------------------------------------------------------
def _number(name: str, value: Any) -> float:
    """A finite real number (not a bool), else TypeError / ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def _positive(name: str, value: Any, unit: str = "") -> float:
    v = _number(name, value)
    if not v > 0.0:
        raise ValueError(f"{name} must be > 0{unit} (allowed: (0, inf)), got {v}")
    return v


def _nonnegative(name: str, value: Any) -> float:
    v = _number(name, value)
    if not v >= 0.0:
        raise ValueError(f"{name} must be >= 0 (allowed: [0, inf)), got {v}")
    return v


def _instance(name: str, value: Any, types: tuple, what: str) -> Any:
    if value is not None and not isinstance(value, types):
        raise TypeError(f"{name} must be {what} or None, got {type(value).__name__} {value!r}")
    return value


class CRunnerEnv(gym.Env):
    """The walking C-Runner with a landing residual as the action (see the module docstring)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(self, step_planner: str | None = None, target_speed_mps: float | None = None,
                 control_rate_hz: float = 10.0, max_residual_m: float = 0.1, episode_s: float = 20.0,
                 pushes: RandomPushes | None = None, randomization: Randomization | None = None,
                 reset_noise_scale: float = 5e-3, terrain: str | Seesaw = "flat",
                 generator: Generator | str | Path | None = None,
                 library: PrimitiveLibrary | str | Path | None = None,
                 walking: WalkingConfig | dict | None = None, controller: ControllerConfig | dict | None = None,
                 planner: PlannerConfig | dict | None = None, realism: Realism | str | dict | None = None,
                 w_progress: float = 10.0, w_alive: float = 1.0, w_effort: float = 1e-6, w_fall: float = 50.0,
                 render_mode: str | None = None, width: int = 480, height: int = 320):
        # -- types and ranges that need no model
        if step_planner is not None:
            if not isinstance(step_planner, str):
                raise TypeError(f"step_planner must be a string or None, got {type(step_planner).__name__}")
            if step_planner not in PLANNERS:
                raise ValueError(f"step_planner must be one of {PLANNERS} or None, got {step_planner!r}")
        if target_speed_mps is not None:
            target_speed_mps = _number("target_speed_mps", target_speed_mps)
        control_rate_hz = _positive("control_rate_hz", control_rate_hz, " Hz")
        self.max_residual_m = _positive("max_residual_m", max_residual_m, " m")
        self.episode_s = _positive("episode_s", episode_s, " s")
        self.random_pushes = _instance("pushes", pushes, (RandomPushes,), "a crunner_gym.pushes.RandomPushes")
        self.randomization = _instance("randomization", randomization, (Randomization,),
                                       "a crunner_gym.envs.randomize.Randomization") or Randomization()
        self.reset_noise_scale = _nonnegative("reset_noise_scale", reset_noise_scale)
        if isinstance(terrain, str):
            if terrain not in TERRAINS:
                raise ValueError(f"terrain must be one of {TERRAINS} or a crunner_gym.terrain.Seesaw, got {terrain!r}")
            terrain_obj = Seesaw() if terrain == "seesaw" else None
        elif isinstance(terrain, Seesaw):
            terrain_obj = terrain
        else:
            raise TypeError(f"terrain must be one of {TERRAINS} or a crunner_gym.terrain.Seesaw, "
                            f"got {type(terrain).__name__}")
        self.terrain = terrain
        _instance("generator", generator, (Generator, str, Path), "a Generator or a generator folder (str or Path)")
        _instance("library", library, (PrimitiveLibrary, str, Path), "a PrimitiveLibrary or a library file (str or Path)")
        _instance("walking", walking, (WalkingConfig, dict), "a WalkingConfig or a mapping of fields to change")
        _instance("controller", controller, (ControllerConfig, dict),
                  "a ControllerConfig or a mapping of fields to change")
        _instance("planner", planner, (PlannerConfig, dict), "a PlannerConfig or a mapping of fields to change")
        _instance("realism", realism, (Realism, str, dict),
                  "a profile name of configs/realism.yaml, a mapping of fields to change or a Realism")
        self.weights = {name: _nonnegative(f"w_{name}", w) for name, w in
                        (("progress", w_progress), ("alive", w_alive), ("effort", w_effort), ("fall", w_fall))}
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                raise TypeError(f"{name} must be an integer number of pixels, got {type(v).__name__} {v!r}")
        self.render_mode, self.width, self.height = render_mode, int(width), int(height)

        # -- the walking system: every default from configs/*.yaml
        walking_cfg = with_overrides(load_walking(), walking, "walking")
        changes = {k: v for k, v in (("step_planner", step_planner), ("target_speed_mps", target_speed_mps))
                   if v is not None}
        walking_cfg = with_overrides(walking_cfg, changes, "walking") if changes else walking_cfg
        self.system = WalkingSystem(walking=walking_cfg, controller=controller, planner=planner,
                                    library=library, generator=generator, terrain=terrain_obj, realism=realism)
        self.rollout = Rollout.of(self.system)

        # -- ranges that need the model
        lo, hi = self.speed_range_mps
        v = self.system.walking.target_speed_mps
        if not lo <= v <= hi:
            k_lo, k_hi = self.system.source.k_range
            raise ValueError(f"target_speed_mps must lie in [{lo:.6g}, {hi:.6g}] m/s (the library's step lengths "
                             f"{k_lo:.6g} - {k_hi:.6g} m over the step duration "
                             f"{self.system.library.par.duration_s:.6g} s), got {v}")
        timestep = float(self.system.sim.model.opt.timestep)
        ticks = round(1.0 / (control_rate_hz * timestep))
        if ticks < 1 or abs(ticks * control_rate_hz * timestep - 1.0) > 1e-9:
            physics_hz = 1.0 / timestep
            raise ValueError(f"control_rate_hz must be in (0, {physics_hz:.6g}] Hz and divide the physics rate "
                             f"{physics_hz:.6g} Hz into whole ticks (e.g. 10, 20, 25, 50, 100), got {control_rate_hz}")
        self.control_rate_hz = control_rate_hz
        self.ticks_per_step = int(ticks)
        self.dt = self.ticks_per_step * timestep
        self.max_episode_steps = int(math.ceil(self.episode_s / self.dt - 1e-9))
        fps = 1.0 / self.dt
        self.metadata = {"render_modes": list(RENDER_MODES),
                         "render_fps": int(round(fps)) if abs(fps - round(fps)) < 1e-9 else fps}
        vis = self.system.sim.model.vis.global_
        for name, v, v_max in (("width", self.width, vis.offwidth), ("height", self.height, vis.offheight)):
            if not 1 <= v <= v_max:
                raise ValueError(f"{name} must be in [1, {v_max}] px (the MJCF's offscreen buffer), got {v}")

        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_SIZE,), dtype=np.float64)
        self._renderer = None
        self._renderer_model = None
        self._last_tick = None        # the last tick's TickInfo (the landing shift of the observation)
        self._elapsed_steps = 0
        self._needs_reset = True

    # ---- the current episode's parts -----------------------------------------------------------
    @property
    def sim(self):
        return self.system.sim

    @property
    def walker(self) -> Walker:
        return self.system.walker

    @property
    def model(self) -> mujoco.MjModel:
        return self.system.sim.model

    @property
    def data(self) -> mujoco.MjData:
        return self.system.sim.data

    @property
    def pushes(self) -> PushSchedule:
        """The pushes of the running episode."""
        return self.rollout.pushes

    @property
    def target_speed_mps(self) -> float:
        return self.system.walking.target_speed_mps

    @property
    def step_planner(self) -> str:
        return self.system.walking.step_planner

    @property
    def speed_range_mps(self) -> tuple[float, float]:
        """The target speeds the library can walk [m/s]: its step lengths over the step duration."""
        k_lo, k_hi = self.system.source.k_range
        T = self.system.library.par.duration_s
        return k_lo / T, k_hi / T

    # ---- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = {} if options is None else options
        if not isinstance(options, Mapping):
            raise TypeError(f"options must be a mapping or None, got {type(options).__name__}")
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: {list(RESET_OPTIONS)}")
        given = options.get("pushes", ())
        if not isinstance(given, (list, tuple)) or not all(isinstance(p, Push) for p in given):
            raise TypeError("options['pushes'] must be a list of crunner_gym.pushes.Push")
        rng = self.np_random
        if self.randomization.enabled:
            self.system.rebuild(self.randomization.apply(self.system.nominal_robot, rng))
        else:       # a fresh controller: no solver warm start carried over from the last episode
            s = self.system
            s.walker = Walker(s.sim, s.source, s.walking, s.controller, s.planner)
        self.rollout = Rollout.of(self.system)
        pushes = list(given)
        if self.random_pushes is not None:
            pushes += self.random_pushes.sample(rng, self.episode_s)
        self.rollout.reset(pushes)
        self._reset_noise(rng)
        if self.system.realism.noisy:
            self.sim.seed_realism(int(rng.integers(2 ** 63)))
        self._last_tick = None
        self._elapsed_steps = 0
        self._needs_reset = False
        return self._get_obs(), self._get_info({k: 0.0 for k in REWARD_TERMS})

    def _reset_noise(self, rng: np.random.Generator) -> None:
        """Uniform noise of ``reset_noise_scale`` on the robot's positions and velocities."""
        sim, s = self.sim, self.reset_noise_scale
        qpos = np.concatenate([sim.base_qpos, sim.joint_qpos, sim.rotor_qpos])
        qvel = np.concatenate([sim.base_dof, sim.joint_dof, sim.rotor_dof])
        dq = rng.uniform(-s, s, size=len(qpos))
        dv = rng.uniform(-s, s, size=len(qvel))
        if s > 0.0:
            sim.data.qpos[qpos] += dq
            sim.data.qvel[qvel] += dv
            mujoco.mj_forward(sim.model, sim.data)

    def schedule_push(self, push: Push) -> None:
        """Add a push to the running episode (its ``start_s`` is simulated time since the reset)."""
        if not isinstance(push, Push):
            raise TypeError(f"push must be a crunner_gym.pushes.Push, got {type(push).__name__}")
        if self._needs_reset:
            raise ResetNeeded("call reset() before schedule_push(): a reset starts a new push schedule")
        self.rollout.pushes.add(push)

    def step(self, action):
        if self._needs_reset:
            raise ResetNeeded("call reset() before step()")
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        self._apply_action(np.clip(a, -1.0, 1.0))
        rollout, sim = self.rollout, self.sim
        com_x0, effort0 = float(sim.com()[0]), rollout.effort_Nm2s
        duration_s = self._advance()
        fell = bool(rollout.fell)
        self._elapsed_steps += 1
        reward, terms = self._get_rew(com_x0, effort0, fell, duration_s)
        obs = self._get_obs()
        if not np.all(np.isfinite(obs)):
            raise FloatingPointError("the simulation produced a non-finite state")
        truncated = not fell and self._out_of_time()
        return obs, reward, fell, truncated, self._get_info(terms)

    # ---- pieces ---------------------------------------------------------------------------
    def _advance(self) -> float:
        """The 1 kHz loop of one env step: ``ticks_per_step`` ticks, or fewer on a fall; returns
        the simulated time it ran [s]."""
        rollout = self.rollout
        for n in range(1, self.ticks_per_step + 1):
            self._last_tick = rollout.tick()
            if rollout.fell:
                break
        return n * float(self.model.opt.timestep)

    def _out_of_time(self) -> bool:
        """The episode's ``episode_s`` are over (after ``max_episode_steps`` steps)."""
        return self._elapsed_steps >= self.max_episode_steps

    def _apply_action(self, a: np.ndarray) -> None:
        """The clipped action into the walker: the landing residual [m]."""
        self.walker.set_residual(float(a[0]) * self.max_residual_m)

    def _get_rew(self, com_x0: float, effort0: float, fell: bool, duration_s: float) -> tuple[float, dict[str, float]]:
        """The reward terms of an env step that began with the CoM at ``com_x0`` [m] and the effort
        integral at ``effort0`` [N^2 m^2 s] and ran ``duration_s`` [s] of simulated time."""
        w = self.weights
        terms = {"reward_progress": w["progress"] * (float(self.sim.com()[0]) - com_x0),
                 "reward_alive": 0.0 if fell else w["alive"] * duration_s,
                 "reward_effort": -w["effort"] * (self.rollout.effort_Nm2s - effort0),
                 "reward_fall": -w["fall"] if fell else 0.0}
        return float(sum(terms.values())), terms

    def _get_obs(self) -> np.ndarray:
        sim, walker = self.sim, self.walker
        gait = walker.pattern.gait(sim.time)
        com, vcom = sim.com(), sim.com_velocity()
        foot = sim.foot_pose(gait.stance)
        phase = 2 * np.pi * gait.phase
        shift = 0.0 if self._last_tick is None else self._last_tick.swing_offset_m
        return np.concatenate([
            sim.base_pose()[1:], sim.base_velocity(), sim.q(), sim.dq(), sim.spring_torque() / 100.0,
            sim.dtheta(), [com[0] - foot[0], com[1] - foot[1]], vcom, [np.sin(phase), np.cos(phase)],
            [1.0 if gait.stance == RIGHT else -1.0], sim.in_contact().astype(float),
            [walker.pattern.next_k, shift], [self.target_speed_mps],
        ])

    def _get_info(self, terms: dict[str, float]) -> dict[str, Any]:
        sim, rollout = self.sim, self.rollout
        return {**terms, "time_s": sim.time, "com_x_m": float(sim.com()[0]),
                "com_velocity_mps": float(sim.com_velocity()[0]), "step_length_m": float(self.walker.pattern.current_k),
                "foot_wrenches": sim.foot_wrenches(), "motor_power_W": sim.motor_power(),
                "limit_counts": sim.limit_counts.as_dict(), "planner_failures": int(self.system.planner.failures),
                "qp_infeasible_ticks": int(rollout.qp_infeasible_ticks),
                "push_force_N": rollout.pushes.force_at(sim.time)}

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: make the env with render_mode='rgb_array'")
            return None
        if self._renderer is None or self._renderer_model is not self.model:
            self.close()
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            self._renderer_model = self.model
        self._renderer.update_scene(self.data, camera="side")
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
        self._renderer = None
        self._renderer_model = None

    # ---- pickling and copying: everything but the renderer (made again on the next render) ----
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_renderer"] = None
        state["_renderer_model"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
