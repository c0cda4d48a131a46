"""Gymnasium environments of the walking C-Runner: ``CRunner-v0``, ``CRunnerPush-v0``,
``CRunnerSeesaw-v0``.

Description
    The DLR C-Runner SEA biped (67 kg, six series-elastic joints) walks under
    the paper's model-based system: primitives from the optimal-control
    library, eq. (14) blends, the MPC step planner of eq. (15)-(16) at every
    touchdown, the swing-foot adjustment of eq. (17), the passivity-based
    balancer of eq. (18)-(22) and the SEA cascade of eq. (30)-(31), all at
    1 kHz inside :meth:`step`. The agent acts at ``control_rate_hz`` with a
    residual on the landing position of the current swing foot, added to what
    the chosen planner proposes; a zero action is the model-based system alone.

Action Space
    ``Box(-1, 1, (1,))``: the landing residual as a fraction of
    ``max_residual_m`` (default 0.1 m). Out-of-bound actions are clipped; a
    non-finite action or a wrong shape raises ``ValueError``.

Observation Space
    ``Box(-inf, inf, (41,))``, float64, in this order (SI units):
    base height z [m] and pitch [rad] (2); base velocity dx, dz [m/s], dpitch
    [rad/s] (3); joint angles q [rad] (6); joint rates dq [rad/s] (6); spring
    torques K (theta - q) / 100 [100 N m] (6); motor rates dtheta [rad/s] (6);
    CoM relative to the stance sole point x, z [m] (2); CoM velocity [m/s] (2);
    gait phase sin, cos (2); stance leg (+1 right, -1 left) (1); feet in
    contact, right and left (2); the planner's next step length [m] and the
    current landing shift [m] (2); target speed [m/s] (1).

Rewards
    ``reward_progress`` = w_progress * (CoM x advance) [per m]; ``reward_alive``
    = w_alive per second survived; ``reward_effort`` = -w_effort * int
    tau_m' tau_m dt (eq. (5)) [per N^2 m^2 s]; ``reward_fall`` = -w_fall on the
    step that falls. The reward is their sum; ``info`` holds each term.

Starting State
    The lift-off state of the start primitive (in-place stepping), exact:
    positions, velocities and the springs' preload. With domain
    randomization on, a randomized robot is built at every reset.

Episode End
    Terminated on a fall: any robot part other than a foot touching floor or
    terrain, or the base below ``fall_height_m``. Truncated by the
    ``TimeLimit`` (``max_episode_steps``).

Arguments
    ``step_planner`` ("mpc", "heuristic", "none"), ``target_speed_mps``,
    ``control_rate_hz``, ``max_residual_m``, ``pushes`` (a
    :class:`~crunner_gym.pushes.RandomPushes` or None), ``randomization``
    (a :class:`~crunner_gym.envs.randomize.Randomization` or None),
    ``terrain`` ("flat", "seesaw"), ``generator`` (folder of a learned
    primitive generator, or None for interpolation in the library), reward
    weights ``w_progress``, ``w_alive``, ``w_effort``, ``w_fall``,
    ``render_mode`` ("rgb_array", headless through EGL: ``import crunner_gym``
    sets ``MUJOCO_GL=egl`` unless set, which takes effect only if mujoco is
    not imported before it), ``width``, ``height``. ``reset(options=
    {"pushes": [Push, ...]})`` schedules pushes for that episode.

Version History
    v0: initial release.
"""

from __future__ import annotations

import numpy as np
import gymnasium as gym
from gymnasium import spaces

from crunner_gym.pushes import Push, PushSchedule, RandomPushes
from crunner_gym.envs.randomize import Randomization
from crunner_gym.gait.walker import Walker, load_walking
from crunner_gym.robot.params import load_robot
from crunner_gym.robot.sim import CRunnerSim

OBS_SIZE = 41


class CRunnerEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, step_planner: str = "mpc", target_speed_mps: float = 0.175,
                 control_rate_hz: float = 10.0, max_residual_m: float = 0.1,
                 pushes: RandomPushes | None = None, randomization: Randomization | None = None,
                 terrain: str = "flat", generator: str | None = None,
                 w_progress: float = 10.0, w_alive: float = 1.0, w_effort: float = 1e-6, w_fall: float = 50.0,
                 fall_height_m: float = 0.55, episode_s: float = 20.0,
                 render_mode: str | None = None, width: int = 480, height: int = 320):
        if terrain not in ("flat", "seesaw"):
            raise ValueError(f"terrain must be 'flat' or 'seesaw', got {terrain!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        for name, v in (("control_rate_hz", control_rate_hz), ("max_residual_m", max_residual_m),
                        ("episode_s", episode_s)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if not np.isfinite(target_speed_mps):
            raise ValueError(f"target_speed_mps must be finite, got {target_speed_mps}")
        self.step_planner, self.target_speed_mps = step_planner, float(target_speed_mps)
        self.max_residual_m, self.terrain = float(max_residual_m), terrain
        self.random_pushes = pushes
        self.randomization = randomization if randomization is not None else Randomization()
        self.weights = dict(progress=w_progress, alive=w_alive, effort=w_effort, fall=w_fall)
        self.fall_height_m, self.episode_s = float(fall_height_m), float(episode_s)
        self.render_mode, self.width, self.height = render_mode, int(width), int(height)
        self.nominal_params = load_robot()
        dt = self.nominal_params.simulation.timestep_s
        self.ticks_per_step = int(round(1.0 / (control_rate_hz * dt)))
        if self.ticks_per_step < 1:
            raise ValueError(f"control_rate_hz {control_rate_hz} is above the physics rate {1 / dt} Hz")
        self.dt = self.ticks_per_step * dt
        from crunner_gym.primitives.source import PrimitiveSource
        from crunner_gym.primitives.library import PrimitiveLibrary

        self._source = PrimitiveSource(PrimitiveLibrary(), generator)    # kept across rebuilds (its cache)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_SIZE,), dtype=np.float64)
        self._renderer = None
        self._build(self.nominal_params)

    # ---- construction --------------------------------------------------------------------
    def _build(self, params) -> None:
        """(Re)build the plant and everything derived from it (controller model, gains, planner)."""
        terrain_xml = ""
        if self.terrain == "seesaw":
            from crunner_gym.terrain import Seesaw
            terrain_xml = Seesaw().xml()
        self.sim = CRunnerSim(params, terrain_xml)
        walking = load_walking(target_speed_mps=self.target_speed_mps, step_planner=self.step_planner)
        self.walker = Walker(self.sim, self._source, walking)
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def model(self):
        return self.sim.model

    @property
    def data(self):
        return self.sim.data

    # ---- gym API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.randomization.enabled:
            self._build(self.randomization.apply(self.nominal_params, self.np_random))
        self.walker.reset()
        pushes = list((options or {}).get("pushes", []))
        if not all(isinstance(p, Push) for p in pushes):
            raise ValueError("options['pushes'] must be a list of crunner_gym.pushes.Push")
        if self.random_pushes is not None:
            pushes += self.random_pushes.sample(self.np_random, self.episode_s)
        self.pushes = PushSchedule(self.sim.trunk_body, pushes)
        self._last_info = None
        return self._obs(), self._info(0.0, {})

    def schedule_push(self, push: Push) -> None:
        """Add a push to the running episode."""
        self.pushes.add(push)

    def step(self, action):
        a = np.asarray(action, dtype=float)
        if a.shape != (1,):
            raise ValueError(f"action must have shape (1,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        a = np.clip(a, -1.0, 1.0)
        self.walker.set_residual(float(a[0]) * self.max_residual_m)
        sim, w = self.sim, self.weights
        x0 = sim.com()[0]
        effort = 0.0
        fell = False
        dt = sim.model.opt.timestep
        for _ in range(self.ticks_per_step):
            self.pushes.apply(sim.data, sim.time)
            info = self.walker.tick()
            self._last_info = info
            sim.step(info.tau_m)
            effort += float(info.tau_m @ info.tau_m) * dt
            if sim.fallen(self.fall_height_m):
                fell = True
                break
        terms = {"reward_progress": w["progress"] * (sim.com()[0] - x0),
                 "reward_alive": 0.0 if fell else w["alive"] * self.dt,
                 "reward_effort": -w["effort"] * effort,
                 "reward_fall": -w["fall"] if fell else 0.0}
        reward = float(sum(terms.values()))
        obs = self._obs()
        if not np.all(np.isfinite(obs)):
            raise FloatingPointError("the simulation produced a non-finite state")
        return obs, reward, fell, False, self._info(reward, terms)

    # ---- pieces --------------------------------------------------------------------------
    def _obs(self) -> np.ndarray:
        sim, walker = self.sim, self.walker
        ref = walker.pattern.sample(sim.time)
        stance = ref.stance
        com, vcom = sim.com(), sim.com_velocity()
        foot = sim.foot_pose(stance)
        info = self._last_info
        phase = 2 * np.pi * ref.phase
        return np.concatenate([
            sim.base_pose()[1:], sim.base_velocity(), sim.q(), sim.dq(), sim.spring_torque() / 100.0,
            sim.dtheta(), [com[0] - foot[0], com[1] - foot[1]], vcom, [np.sin(phase), np.cos(phase)],
            [1.0 if stance == 0 else -1.0], sim.in_contact().astype(float),
            [walker.pattern.next_k, 0.0 if info is None else info.swing_offset_m], [self.target_speed_mps],
        ])

    def _info(self, reward: float, terms: dict) -> dict:
        sim = self.sim
        return {**terms, "com_x_m": float(sim.com()[0]), "com_velocity_mps": float(sim.com_velocity()[0]),
                "step_length_m": self.walker.pattern.current_k, "foot_wrenches": sim.foot_wrenches(),
                "motor_power_W": sim.motor_power(), "limit_counts": sim.limit_counts.as_dict(),
                "planner_failures": self.walker.planner_failures}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        import mujoco

        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.sim.model, self.height, self.width)
        self._renderer.update_scene(self.sim.data, camera="side")
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
