"""The walking task both C-Runner envs are made of: the system, its closed loop, the residual
action, the observation, the reward terms and the info.

:class:`WalkingTask` builds a :class:`~crunner_gym.system.WalkingSystem` from the env keywords
(every default from ``configs/*.yaml``), runs it with the one closed loop,
:class:`~crunner_gym.rollout.Rollout`, and holds an episode's state: the random pushes, the
reset noise, the residuals the agent acts on (:data:`RESIDUALS`) and the last control tick. The
envs (:class:`~crunner_gym.envs.per_tick.CRunnerEnv`,
:class:`~crunner_gym.envs.footstep.CRunnerFootstepEnv`) differ only in how many ticks one
``step()`` runs and in their extra observation and info entries; their docstrings document the
spaces, the reward and the arguments.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from crunner_gym.config import merge, with_overrides
from crunner_gym.control.params import ControllerConfig
from crunner_gym.envs.arguments import instance, nonnegative, number, positive
from crunner_gym.envs.randomize import Randomization
from crunner_gym.envs.rendering import SideCamera
from crunner_gym.gait.pattern import RIGHT
from crunner_gym.gait.walker import Walker, WalkingConfig
from crunner_gym.planning.mpc import PlannerConfig
from crunner_gym.primitives.generators import Generator
from crunner_gym.paths import PRIMITIVE_LIBRARY_2D
from crunner_gym.primitives.library import PrimitiveLibrary
from crunner_gym.pushes import Push, PushSchedule, RandomPushes
from crunner_gym.robot.realism import Realism
from crunner_gym.rollout import Rollout
from crunner_gym.system import WalkingSystem
from crunner_gym.terrain import Seesaw

RESIDUALS = ("landing", "timing", "damping")
# the observation of every env: name -> index or slice (units in the envs' docstring tables)
OBSERVATION_STRUCTURE: dict[str, int | slice] = {
    "base_height": 0, "base_pitch": 1, "base_velocity": slice(2, 5), "joint_angles": slice(5, 11),
    "joint_rates": slice(11, 17), "spring_torques": slice(17, 23), "motor_rates": slice(23, 29),
    "com_from_stance": slice(29, 31), "com_velocity": slice(31, 33), "gait_phase": slice(33, 35),
    "stance_leg": 35, "feet_in_contact": slice(36, 38), "next_step_length": 38, "landing_shift": 39,
    "target_speed": 40, "step_duration": 41, "next_single_support": 42,
}
OBS_SIZE = 43
INFO_KEYS = ("reward_progress", "reward_alive", "reward_effort", "reward_fall", "time_s", "com_x_m",
             "com_velocity_mps", "step_length_m", "foot_wrenches", "motor_power_W", "limit_counts",
             "planner_failures", "qp_infeasible_ticks", "push_force_N")
REWARD_TERMS = ("reward_progress", "reward_alive", "reward_effort", "reward_fall")
RESET_OPTIONS = ("pushes",)
TERRAINS = ("flat", "seesaw")


def default_timing_library() -> str | None:
    """The 2-D library folder where it holds libraries, else None (the shipped 1-D library)."""
    return str(PRIMITIVE_LIBRARY_2D) if any(PRIMITIVE_LIBRARY_2D.glob("ssp_*.npz")) else None


def check_residuals(residuals: Any) -> tuple[str, ...]:
    """A non-empty tuple of distinct names of :data:`RESIDUALS`."""
    if isinstance(residuals, str) or not isinstance(residuals, Sequence):
        raise TypeError(f"residuals must be a tuple of names from {RESIDUALS}, got {type(residuals).__name__} "
                        f"{residuals!r}")
    names = tuple(residuals)
    if not names:
        raise ValueError(f"residuals must name at least one of {RESIDUALS}, got an empty {type(residuals).__name__}")
    for name in names:
        if not isinstance(name, str):
            raise TypeError(f"residuals must be names (strings) from {RESIDUALS}, got {type(name).__name__} {name!r}")
        if name not in RESIDUALS:
            raise ValueError(f"residuals: unknown residual {name!r}; allowed: {RESIDUALS}")
    if len(set(names)) != len(names):
        raise ValueError(f"residuals must name each residual once, got {names}")
    return names


def check_pushes(pushes: Any) -> RandomPushes | None:
    """None, a RandomPushes, or a mapping of RandomPushes fields to change from its defaults."""
    if pushes is None or isinstance(pushes, RandomPushes):
        return pushes
    if not isinstance(pushes, Mapping):
        raise TypeError("pushes must be a crunner_gym.pushes.RandomPushes, a mapping of its fields or None, "
                        f"got {type(pushes).__name__} {pushes!r}")
    fields = RandomPushes.__dataclass_fields__
    unknown = sorted(set(pushes) - set(fields))
    if unknown:
        raise ValueError(f"pushes: unknown field(s) {unknown}; allowed: {sorted(fields)}")
    for key, value in pushes.items():
        if not (key == "max_pushes" and value is None):
            number(f"pushes.{key}", value)
    try:
        return RandomPushes(**pushes)
    except ValueError as exc:
        raise ValueError(f"pushes: {exc}") from None


class WalkingTask:
    """The walking system, its loop and an episode's state, built from the env keywords (the
    envs' Arguments sections); ``render`` frames of ``width`` x ``height`` px. ``observers``:
    callables that see every tick's TickInfo (the fall's too; e.g.
    :class:`~crunner_gym.failures.FailureWatch`), kept over resets; they must not change the
    simulation."""

    def __init__(self, residuals: Sequence[str], step_planner: str | None = None,
                 target_speed_mps: float | None = None, max_residual_m: float = 0.1,
                 max_timing_residual_s: float = 0.1, damping_range: tuple[float, float] = (0.1, 1.0),
                 residual_gate_mps: float | None = None, episode_s: float = 20.0,
                 pushes: RandomPushes | Mapping | None = None,
                 randomization: Randomization | None = None, reset_noise_scale: float = 5e-3,
                 terrain: str | Seesaw = "flat", generator: Generator | str | Path | None = None,
                 library: PrimitiveLibrary | str | Path | None = None,
                 walking: WalkingConfig | dict | None = None, controller: ControllerConfig | dict | None = None,
                 planner: PlannerConfig | dict | None = None, realism: Realism | str | dict | None = None,
                 profile: str | None = None, w_progress: float = 10.0, w_alive: float = 1.0,
                 w_effort: float = 1e-6, w_fall: float = 50.0, width: int = 480, height: int = 320):
        # -- types and ranges that need no model
        self.residuals = check_residuals(residuals)
        self.max_residual_m = positive("max_residual_m", max_residual_m, " m")
        self.max_timing_residual_s = positive("max_timing_residual_s", max_timing_residual_s, " s")
        try:
            lo, hi = (float(v) for v in damping_range)
        except (TypeError, ValueError):
            raise TypeError(f"damping_range must be two numbers (xi_lo, xi_hi), got {damping_range!r}") from None
        self.damping_range = (lo, hi)
        self.residual_gate_mps = None if residual_gate_mps is None else positive("residual_gate_mps",
                                                                                 residual_gate_mps, " m/s")
        self.gate = 1.0               # the last action's gate (1 without residual_gate_mps)
        self.episode_s = positive("episode_s", episode_s, " s")
        self.random_pushes = check_pushes(pushes)
        self.randomization = instance("randomization", randomization, (Randomization,),
                                      "a crunner_gym.envs.randomize.Randomization") or Randomization()
        self.reset_noise_scale = nonnegative("reset_noise_scale", reset_noise_scale)
        if isinstance(terrain, str):
            if terrain not in TERRAINS:
                raise ValueError(f"terrain must be one of {TERRAINS} or a crunner_gym.terrain.Seesaw, got {terrain!r}")
            terrain_obj = Seesaw() if terrain == "seesaw" else None
        elif isinstance(terrain, Seesaw):
            terrain_obj = terrain
        else:
            raise TypeError(f"terrain must be one of {TERRAINS} or a crunner_gym.terrain.Seesaw, "
                            f"got {type(terrain).__name__}")
        instance("generator", generator, (Generator, str, Path), "a Generator or a generator folder (str or Path)")
        instance("library", library, (PrimitiveLibrary, str, Path),
                 "a PrimitiveLibrary, a library file or a 2-D library folder (str or Path)")
        instance("walking", walking, (WalkingConfig, dict), "a WalkingConfig or a mapping of fields to change")
        instance("controller", controller, (ControllerConfig, dict),
                 "a ControllerConfig or a mapping of fields to change")
        instance("planner", planner, (PlannerConfig, dict), "a PlannerConfig or a mapping of fields to change")
        instance("realism", realism, (Realism, str, dict),
                 "a profile name of configs/realism.yaml, a mapping of fields to change or a Realism")
        self.weights = {name: nonnegative(f"w_{name}", w) for name, w in
                        (("progress", w_progress), ("alive", w_alive), ("effort", w_effort), ("fall", w_fall))}

        instance("profile", profile, (str,), "a profile name of configs/profiles.yaml")

        # -- the walking system: every default from configs/*.yaml (under the profile), the speed checked there
        changes = {k: v for k, v in (("step_planner", step_planner), ("target_speed_mps", target_speed_mps))
                   if v is not None}
        if isinstance(walking, WalkingConfig):
            walking = with_overrides(walking, changes or None, "walking")
        elif changes:
            walking = merge(walking or {}, changes)
        self.system = WalkingSystem(walking=walking, controller=controller, planner=planner, library=library,
                                    generator=generator, terrain=terrain_obj, realism=realism, profile=profile)
        self.rollout = Rollout.of(self.system)
        xi_0 = self.system.controller.balancer.com_damping_ratio
        if "damping" in self.residuals and not (np.isfinite(hi) and 0.0 < lo <= xi_0 <= hi):
            raise ValueError(f"damping_range must satisfy 0 < xi_lo <= {xi_0:g} (the configured "
                             f"balancer.com_damping_ratio) <= xi_hi < inf, got {damping_range!r}")
        self.camera = SideCamera(width, height, self.system.sim.model)
        self.action_space = spaces.Box(-1.0, 1.0, (len(self.residuals),), dtype=np.float32)
        self.last_tick = None         # the last tick's TickInfo (the landing shift of the observation)
        self.observers: list = []     # callables seeing every tick's TickInfo, the fall's too (kept over resets)
        self.needs_reset = True

    # ---- the current episode's parts -----------------------------------------------------------
    @property
    def sim(self):
        return self.system.sim

    @property
    def walker(self) -> Walker:
        return self.system.walker

    @property
    def pushes(self) -> PushSchedule:
        return self.rollout.pushes

    @property
    def timestep_s(self) -> float:
        return float(self.system.sim.model.opt.timestep)

    # ---- the episode -------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator, options: Mapping | None) -> None:
        """A new episode: a randomized robot or a fresh controller, the pushes (``options``' and
        random ones), the start-state noise; draws from ``rng`` in this order: robot, pushes,
        noise, the sensors' noise seed."""
        options = {} if options is None else options
        if not isinstance(options, Mapping):
            raise TypeError(f"options must be a mapping or None, got {type(options).__name__}")
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: {list(RESET_OPTIONS)}")
        given = options.get("pushes", ())
        if not isinstance(given, (list, tuple)) or not all(isinstance(p, Push) for p in given):
            raise TypeError("options['pushes'] must be a list of crunner_gym.pushes.Push")
        if self.randomization.enabled:
            self.system.rebuild(self.randomization.apply(self.system.nominal_robot, rng))
        else:       # a fresh controller: no solver warm start carried over from the last episode
            self.system.new_walker()
        self.rollout = Rollout.of(self.system)
        pushes = list(given)
        if self.random_pushes is not None:
            pushes += self.random_pushes.sample(rng, self.episode_s)
        self.rollout.reset(pushes)
        self._reset_noise(rng)
        if self.system.realism.noisy:
            self.sim.seed_realism(int(rng.integers(2 ** 63)))
        self.last_tick = None
        self.needs_reset = False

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
        if self.needs_reset:
            raise ResetNeeded("call reset() before schedule_push(): a reset starts a new push schedule")
        self.rollout.pushes.add(push)

    def damping_ratio(self, a: float) -> float:
        """The CoM damping ratio of the damping residual ``a`` in [-1, 1]: piecewise linear,
        -1 xi_lo, 0 the configured ratio xi_0, +1 xi_hi."""
        lo, hi = self.damping_range
        xi_0 = self.system.controller.balancer.com_damping_ratio
        return xi_0 + a * (hi - xi_0) if a >= 0.0 else xi_0 + a * (xi_0 - lo)

    def residual_gate(self) -> float:
        """The gate g in [0, 1] the action is scaled by now: 1 without ``residual_gate_mps``, else
        g = clip(|v_err| / v_gate - 1, 0, 1), v_err the CoM x velocity less the target speed
        [m/s]: 0 (the model-based system alone) while |v_err| <= v_gate, full from 2 v_gate."""
        if self.residual_gate_mps is None:
            return 1.0
        v_err = float(self.sim.com_velocity()[0]) - self.system.walking.target_speed_mps
        return min(max(abs(v_err) / self.residual_gate_mps - 1.0, 0.0), 1.0)

    def act(self, action) -> None:
        """Check the action (shape, finite), clip it into [-1, 1], scale it by the gate
        (:meth:`residual_gate`) and set the residuals it names in the walker; the others keep the
        reset's zero (the configured damping)."""
        if self.needs_reset:
            raise ResetNeeded("call reset() before step()")
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        walker = self.walker
        self.gate = self.residual_gate()
        for name, v in zip(self.residuals, self.gate * np.clip(a, -1.0, 1.0) + 0.0):     # + 0.0: no -0.0
            if name == "landing":
                walker.set_residual(float(v) * self.max_residual_m)
            elif name == "timing":
                walker.set_timing_residual(float(v) * self.max_timing_residual_s)
            else:
                walker.set_damping_ratio(self.damping_ratio(float(v)))

    def tick(self):
        """One control tick of the loop; the :attr:`observers` see its TickInfo; returns it."""
        self.last_tick = self.rollout.tick()
        for observe in self.observers:
            observe(self.last_tick)
        return self.last_tick

    def advance(self, max_ticks: int, until_s: float = math.inf) -> int:
        """Up to ``max_ticks`` ticks while the simulated time is below ``until_s`` [s] (at least
        one), ending after a fall and after a tick that ran in Python (an event's: a touchdown, a
        new step, ...); returns the ticks run. The ticks between events run compiled
        (:meth:`crunner_gym.rollout.Rollout.advance`; the states are those of :meth:`tick`) where
        no observer sees them: without :attr:`observers`, or before every observer's
        ``starts_s`` (an observer's promise to ignore the ticks that end before that simulated
        time [s]); otherwise one :meth:`tick` per call."""
        if self.observers:
            start = min(getattr(observe, "starts_s", -math.inf) for observe in self.observers)
            until_s = min(until_s, start - 1.5 * self.timestep_s)     # no tick that ends at or after the start
            if not self.sim.time < until_s:
                self.tick()
                return 1
        n, self.last_tick = self.rollout.advance(max_ticks, until_s)
        return n

    def progress(self) -> tuple[float, float]:
        """(CoM x [m], effort integral [N^2 m^2 s]) now: where an env step's reward starts."""
        return float(self.sim.com()[0]), self.rollout.effort_Nm2s

    def reward(self, start: tuple[float, float], fell: bool, duration_s: float) -> tuple[float, dict[str, float]]:
        """The reward and its terms of an env step that began at ``start`` (:meth:`progress`) and
        ran ``duration_s`` [s] of simulated time."""
        com_x0, effort0 = start
        w = self.weights
        terms = {"reward_progress": w["progress"] * (float(self.sim.com()[0]) - com_x0),
                 "reward_alive": 0.0 if fell else w["alive"] * duration_s,
                 "reward_effort": -w["effort"] * (self.rollout.effort_Nm2s - effort0),
                 "reward_fall": -w["fall"] if fell else 0.0}
        return float(sum(terms.values())), terms

    def observation(self) -> np.ndarray:
        """The :data:`OBS_SIZE` entries of :data:`OBSERVATION_STRUCTURE`."""
        sim, walker = self.sim, self.walker
        pattern = walker.pattern
        gait = walker.gait()
        com, vcom = sim.com(), sim.com_velocity()
        foot = sim.foot_pose(gait.stance)
        phase = 2 * np.pi * gait.phase
        shift = 0.0 if self.last_tick is None else self.last_tick.swing_offset_m
        nxt = pattern.next_ssp_s
        if nxt is None:
            nxt = walker.region.nominal_ssp_s if walker.region is not None else pattern.current.t_ssp_s
        obs = np.concatenate([
            sim.base_pose()[1:], sim.base_velocity(), sim.q(), sim.dq(), sim.spring_torque() / 100.0,
            sim.dtheta(), [com[0] - foot[0], com[1] - foot[1]], vcom, [np.sin(phase), np.cos(phase)],
            [1.0 if gait.stance == RIGHT else -1.0], sim.in_contact().astype(float),
            [pattern.next_k, shift], [self.system.walking.target_speed_mps],
            [pattern.current.duration_s, nxt],
        ])
        if not np.all(np.isfinite(obs)):
            raise FloatingPointError("the simulation produced a non-finite state")
        return obs

    def info(self, terms: Mapping[str, float]) -> dict[str, Any]:
        """:data:`INFO_KEYS`: the reward ``terms``, then the state of the walk."""
        sim, rollout = self.sim, self.rollout
        return {**terms, "time_s": sim.time, "com_x_m": float(sim.com()[0]),
                "com_velocity_mps": float(sim.com_velocity()[0]), "step_length_m": float(self.walker.pattern.current_k),
                "foot_wrenches": sim.foot_wrenches(), "motor_power_W": sim.motor_power(),
                "limit_counts": sim.limit_counts.as_dict(), "planner_failures": int(self.system.planner.failures),
                "qp_infeasible_ticks": int(rollout.qp_infeasible_ticks),
                "push_force_N": rollout.pushes.force_at(sim.time)}

    def frame(self) -> np.ndarray:
        return self.camera.frame(self.sim.model, self.sim.data)


def task_attributes(cls: type) -> type:
    """Class decorator: an env's read-only views of its task's parts (``env.task``): ``system``,
    ``rollout``, ``sim``, ``walker``, ``model``, ``data``, ``pushes``, ``residuals`` and the
    action scales, and :meth:`schedule_push`."""
    views = {"system": lambda t: t.system, "rollout": lambda t: t.rollout, "sim": lambda t: t.sim,
             "walker": lambda t: t.walker, "model": lambda t: t.sim.model, "data": lambda t: t.sim.data,
             "pushes": lambda t: t.pushes, "residuals": lambda t: t.residuals,
             "max_residual_m": lambda t: t.max_residual_m, "max_timing_residual_s": lambda t: t.max_timing_residual_s,
             "damping_range": lambda t: t.damping_range, "residual_gate_mps": lambda t: t.residual_gate_mps,
             "episode_s": lambda t: t.episode_s,
             "target_speed_mps": lambda t: t.system.walking.target_speed_mps,
             "step_planner": lambda t: t.system.walking.step_planner,
             "speed_range_mps": lambda t: t.system.speed_range_mps}
    for name, get in views.items():
        setattr(cls, name, property(lambda self, get=get: get(self.task)))
    cls.schedule_push = lambda self, push: self.task.schedule_push(push)
    cls.schedule_push.__doc__ = WalkingTask.schedule_push.__doc__
    cls.damping_ratio = lambda self, a: self.task.damping_ratio(a)
    cls.damping_ratio.__doc__ = WalkingTask.damping_ratio.__doc__
    return cls
