"""Actuator and sensing non-idealities of the real robot (``configs/realism.yaml``), off by default.

The configuration (:class:`Realism`, one frozen block per non-ideality, loaded by
:func:`load_realism` from a named profile, or :func:`resolve_realism` from a name, a mapping of
the fields to change from the ideal robot, or the object itself) and the two per-tick pieces that
put it where it acts physically, both run compiled (:mod:`crunner_gym.fast.tick`):

- :class:`Actuation`, in the plant (:meth:`crunner_gym.robot.sim.CRunnerSim.step`): the motor
  torque command passes a delay line of ``latency.ticks`` control ticks and a first-order lag of
  ``torque_lag.time_constant_s`` (the current loop), then the drive limits; friction
  ``tau_f = -(c sign(theta-dot) + b theta-dot)`` acts on each rotor beside the motor torque;
- :class:`Sensors`, between the plant and the controller
  (:meth:`~crunner_gym.robot.sim.CRunnerSim.sensed`): what the controller reads is the state with
  noise on the base estimate (pose and velocity; white or with a correlation time), the link
  and motor positions quantized to their encoders' resolution (to the nearest step), and the
  spring-torque error (bias + white noise) in the measured deflection,
  theta_meas = Q(theta) + (bias + noise) / K, so the measured torque K (theta_meas - q_meas)
  carries it. The joint and rotor velocities are read exact.

``power_electronics`` acts on no dynamics: it is the loss model of the electric cost of
transport (:class:`crunner_gym.metrics.EnergyMeter`).

The noise comes from one generator per simulated robot, seeded (:meth:`Sensors.seed`): the
same seed gives the same rollout, and a pickled robot continues bit for bit. With every
non-ideality off the simulated robot takes none of these paths (the default benchmark's
results are those without this module).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from crunner_gym.config import CONFIG_DIR, ConfigError, from_mapping, load_yaml, nonnegative, with_overrides
from crunner_gym.fast import tick as kernels

DEFAULT_REALISM_YAML = CONFIG_DIR / "realism.yaml"


@dataclass(frozen=True)
class MotorFriction:
    """Friction on each rotor, opposing its motion: tau_f = -(coulomb sign(theta-dot) + viscous theta-dot)."""

    coulomb_Nm: float = nonnegative(default=0.0)
    viscous_Nms_per_rad: float = nonnegative(default=0.0)

    @property
    def enabled(self) -> bool:
        return self.coulomb_Nm > 0.0 or self.viscous_Nms_per_rad > 0.0


@dataclass(frozen=True)
class TorqueSensing:
    """Error of the measured spring torque, per joint: a bias plus white noise per tick [N m]."""

    noise_std_Nm: float = nonnegative(default=0.0)
    bias_Nm: float = 0.0

    @property
    def enabled(self) -> bool:
        return self.noise_std_Nm > 0.0 or self.bias_Nm != 0.0


@dataclass(frozen=True)
class Encoders:
    """Position readings rounded to the nearest multiple of the resolution [rad] (0: exact)."""

    link_resolution_rad: float = nonnegative(default=0.0)
    motor_resolution_rad: float = nonnegative(default=0.0)

    @property
    def enabled(self) -> bool:
        return self.link_resolution_rad > 0.0 or self.motor_resolution_rad > 0.0


@dataclass(frozen=True)
class Latency:
    """The motor torque command takes effect this many control ticks after it is computed."""

    ticks: int = nonnegative(default=0)

    @property
    def enabled(self) -> bool:
        return self.ticks > 0


@dataclass(frozen=True)
class TorqueLag:
    """First-order lag of the motor torque behind its command (the current loop) [s] (0: none)."""

    time_constant_s: float = nonnegative(default=0.0)

    @property
    def enabled(self) -> bool:
        return self.time_constant_s > 0.0


@dataclass(frozen=True)
class BaseEstimate:
    """Noise on the base state the controller reads (x and z, pitch, their rates): per component a
    first-order Gauss-Markov process of the given standard deviation and correlation time (an
    estimator's output), n_k = a n_(k-1) + sqrt(1 - a^2) std w_k, a = exp(-dt / correlation_time_s);
    correlation time 0: white noise, a fresh draw each tick."""

    position_std_m: float = nonnegative(default=0.0)
    pitch_std_rad: float = nonnegative(default=0.0)
    velocity_std_mps: float = nonnegative(default=0.0)
    pitch_rate_std_rad_s: float = nonnegative(default=0.0)
    correlation_time_s: float = nonnegative(default=0.0)

    @property
    def enabled(self) -> bool:
        return any(v > 0.0 for v in self.stds)

    @property
    def stds(self) -> tuple[float, ...]:
        """Standard deviations of [x, z, pitch] and [dx, dz, dpitch] [m, m, rad, m/s, m/s, rad/s]."""
        p, v = self.position_std_m, self.velocity_std_mps
        return p, p, self.pitch_std_rad, v, v, self.pitch_rate_std_rad_s


@dataclass(frozen=True)
class PowerElectronics:
    """Losses between the supply and each motor: (1 / drive_efficiency - 1) |P_el,j| + standby_W_per_drive."""

    drive_efficiency: float = 1.0
    standby_W_per_drive: float = nonnegative(default=0.0)

    def __post_init__(self) -> None:
        if not 0.0 < self.drive_efficiency <= 1.0:
            raise ValueError(f"drive_efficiency: must be in (0, 1], got {self.drive_efficiency}")

    @property
    def enabled(self) -> bool:
        return self.drive_efficiency < 1.0 or self.standby_W_per_drive > 0.0


@dataclass(frozen=True)
class Realism:
    """Every non-ideality; the defaults (all off) are the ideal robot of the default benchmark."""

    motor_friction: MotorFriction = field(default_factory=MotorFriction)
    torque_sensing: TorqueSensing = field(default_factory=TorqueSensing)
    encoders: Encoders = field(default_factory=Encoders)
    latency: Latency = field(default_factory=Latency)
    torque_lag: TorqueLag = field(default_factory=TorqueLag)
    base_estimate: BaseEstimate = field(default_factory=BaseEstimate)
    power_electronics: PowerElectronics = field(default_factory=PowerElectronics)

    @property
    def senses(self) -> bool:
        """The controller reads something other than the true state."""
        return self.torque_sensing.enabled or self.encoders.enabled or self.base_estimate.enabled

    @property
    def actuates(self) -> bool:
        """The motor torque is other than the drive-limited command, or friction acts."""
        return self.latency.enabled or self.torque_lag.enabled or self.motor_friction.enabled

    @property
    def noisy(self) -> bool:
        """Some reading carries random noise (drawn from the seeded generator)."""
        return self.torque_sensing.noise_std_Nm > 0.0 or self.base_estimate.enabled

    @property
    def blocks_on(self) -> tuple[str, ...]:
        """The names of the blocks that are on."""
        return tuple(f.name for f in dataclasses.fields(self) if getattr(self, f.name).enabled)

    def only(self, name: str) -> "Realism":
        """This configuration with every block but ``name`` off."""
        if name not in BLOCKS:
            raise ConfigError(f"realism: unknown non-ideality {name!r}; choose from {', '.join(BLOCKS)}")
        return Realism(**{name: getattr(self, name)})


BLOCKS = tuple(f.name for f in dataclasses.fields(Realism))
# the blocks that change the closed loop (power_electronics changes only the electric energy)
DYNAMIC_BLOCKS = tuple(b for b in BLOCKS if b != "power_electronics")


def profiles(path: str | Path = DEFAULT_REALISM_YAML) -> dict[str, dict]:
    """Profile name -> its mapping, from ``configs/realism.yaml`` (or ``path``)."""
    data = load_yaml(path)
    unknown = sorted(set(data) - {"profiles"})
    if unknown:
        raise ConfigError(f"realism: unknown key(s) {', '.join(f'realism.{u}' for u in unknown)}")
    found = data.get("profiles")
    if not isinstance(found, dict) or not found:
        raise ConfigError("realism.profiles: expected a mapping of profile names to their blocks")
    return found


def load_realism(profile: str = "ideal", path: str | Path = DEFAULT_REALISM_YAML) -> Realism:
    """Profile ``profile`` of ``configs/realism.yaml`` (or ``path``), validated; an unknown name is
    a :class:`~crunner_gym.config.ConfigError` listing the profiles."""
    found = profiles(path)
    if profile not in found:
        raise ConfigError(f"realism: unknown profile {profile!r}; choose from {', '.join(found)}")
    return from_mapping(Realism, found[profile] or {}, f"realism.profiles.{profile}")


def resolve_realism(value: Realism | str | dict | None, key: str = "realism") -> Realism:
    """A :class:`Realism` from a profile name, a mapping of the fields to change from the ideal
    robot (``{"latency": {"ticks": 2}}``), the object itself, or None (ideal)."""
    if isinstance(value, str):
        return load_realism(value)
    return with_overrides(Realism(), value, key)


class Actuation:
    """Delay line, torque lag and rotor friction of one simulated robot (compiled:
    :func:`crunner_gym.fast.tick.delay_lag`, :func:`crunner_gym.fast.tick.rotor_friction`).

    The lag is the exact discretization of ``T u' = cmd - u`` with the command held over a tick:
    u_k = u_(k-1) + (1 - exp(-dt / T)) (cmd_(k - N) - u_(k-1)), so a step reaches 1 - exp(-n dt / T)
    after n ticks. At the first tick after :meth:`reset` the line and the lag hold that tick's
    command (the robot held its torque before it started)."""

    def __init__(self, realism: Realism, dt_s: float, n_joints: int = 6):
        self.delay_ticks = realism.latency.ticks
        T = realism.torque_lag.time_constant_s
        self.alpha = 1.0 if T == 0.0 else -math.expm1(-dt_s / T)     # 1: no lag
        f = realism.motor_friction
        self.has_friction = f.enabled
        self.coulomb_Nm, self.viscous_Nms_per_rad = f.coulomb_Nm, f.viscous_Nms_per_rad
        self._line = np.zeros((self.delay_ticks + 1, n_joints))      # ring of the last N + 1 commands
        self._lag = np.zeros(n_joints)                               # the lag's output u [N m]
        self._slot = np.zeros(2, dtype=np.int64)                     # [write index, primed]
        self.friction_Nm = np.zeros(n_joints)                        # this tick's rotor friction [N m]

    def reset(self) -> None:
        self._slot[:] = 0
        self.friction_Nm[:] = 0.0

    def command(self, tau_m_cmd: np.ndarray) -> np.ndarray:
        """The torque the drive receives this tick for the controller's command [N m]."""
        cmd = np.asarray(tau_m_cmd, dtype=float)
        out = np.empty(self._lag.shape)
        if cmd.shape != out.shape or not kernels.delay_lag(cmd, self._line, self._slot, self.alpha, self._lag, out):
            raise ValueError(f"motor torque must be {len(out)} finite numbers, got {tau_m_cmd!r}")
        return out

    def friction(self, qvel: np.ndarray, rotor_dof: np.ndarray) -> np.ndarray:
        """The rotors' friction torques at the velocities ``qvel[rotor_dof]`` [N m] (kept in
        :attr:`friction_Nm`)."""
        kernels.rotor_friction(qvel, rotor_dof, self.coulomb_Nm, self.viscous_Nms_per_rad, self.friction_Nm)
        return self.friction_Nm


class Sensors:
    """What the controller reads: copies of the simulation's qpos and qvel with the sensing
    non-idealities (compiled: :func:`crunner_gym.fast.tick.sense`), fresh noise each call."""

    def __init__(self, realism: Realism, nq: int, nv: int, base_qpos: np.ndarray, base_dof: np.ndarray,
                 joint_qpos: np.ndarray, rotor_qpos: np.ndarray, stiffness: np.ndarray, dt_s: float, seed: int = 0):
        e, t = realism.encoders, realism.torque_sensing
        self.link_resolution_rad, self.motor_resolution_rad = e.link_resolution_rad, e.motor_resolution_rad
        self.torque_std_Nm, self.torque_bias_Nm = t.noise_std_Nm, t.bias_Nm
        b = realism.base_estimate
        self.base_std = np.array(b.stds)
        a = 0.0 if b.correlation_time_s == 0.0 else math.exp(-dt_s / b.correlation_time_s)
        self.base_ab = np.array([a, math.sqrt(1.0 - a * a)])       # n_k = a n_(k-1) + b w_k
        self.base_noise = np.zeros(6)                              # n, in standard deviations
        self._idx = (base_qpos, base_dof, joint_qpos, rotor_qpos)      # indices into qpos, qvel
        self._K = np.asarray(stiffness, dtype=float)
        self._draw = np.zeros(6 + len(self._K))          # base (6), then one per joint
        self._stochastic = realism.noisy
        self.qpos, self.qvel = np.zeros(nq), np.zeros(nv)
        self.seed(seed)

    def seed(self, seed: int) -> None:
        """Restart the noise from ``seed`` (a correlated base noise from its stationary distribution)."""
        self.rng = np.random.default_rng(seed)
        self.base_noise[:] = self.rng.standard_normal(6) if self.base_ab[0] > 0.0 else 0.0

    def read(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measured (qpos, qvel) of the true ones (arrays of this object, overwritten next call)."""
        if self._stochastic:
            self.rng.standard_normal(out=self._draw)
        kernels.sense(qpos, qvel, *self._idx, self._K, self._draw, self.base_ab, self.base_noise, self.base_std,
                      self.torque_std_Nm,
                      self.torque_bias_Nm, self.link_resolution_rad, self.motor_resolution_rad, self.qpos, self.qvel)
        return self.qpos, self.qvel
