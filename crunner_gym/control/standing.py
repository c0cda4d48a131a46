"""Standing controllers for :class:`crunner_gym.rollout.Rollout` (paper sec. VI-VII).

:class:`Stander` balances through the inner loop (balancer eq. (18)-(22), QP (20)-(21)
under eq. (6), SEA cascade eq. (30)-(31)) along a plan of :class:`Phase` s: timed
references made by its reference generator (minimum-jerk posture blends, planned foot
wrenches by the lever rule): :meth:`Stander.hold`, :meth:`Stander.shift_onto`,
:meth:`Stander.lift`. :class:`PositionHold` stands without a balancer: every motor held
at the position that preloads the springs to the posture's static torques.

Both have ``reset()`` (put the robot in its start state at rest) and ``tick()`` (the
motor torques of this tick, with ``tau_m`` and ``qp_feasible`` in the tick info).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from crunner_gym.control.balancer import ComplianceGains, compliance_gains
from crunner_gym.control.inner_loop import InnerLoop
from crunner_gym.control.params import ControllerConfig, SeaGains
from crunner_gym.control.sea import SeaCascade
from crunner_gym.control.statics import preload_standing
from crunner_gym.primitives.reference import Reference
from crunner_gym.control.posture import double_support_pose, leg_ik
from crunner_gym.robot.sim import CRunnerSim

WRENCH_TOL = 1e-6     # a balancing wrench beyond eq. (6) by more than this [N, N m] is a violation


# ---- the reference generator -----------------------------------------------------------------

def min_jerk(t: float, duration: float) -> tuple[float, float, float]:
    """Minimum-jerk profile 0 -> 1 over ``duration`` [s]: (p, dp/dt, d2p/dt2) at time t."""
    s = float(np.clip(t / duration, 0.0, 1.0))
    if not 0.0 < t < duration:
        return s, 0.0, 0.0
    return (10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / duration,
            (60 * s - 180 * s**2 + 120 * s**3) / duration**2)


def blend(y_a: np.ndarray, y_b: np.ndarray, t: float, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk blend y_a -> y_b: (y, dy, ddy) at time t."""
    p, dp, ddp = min_jerk(t, duration)
    d = y_b - y_a
    return y_a + p * d, dp * d, ddp * d


def lever_share(com_x: float, sole_x: np.ndarray, cop_range: tuple[float, float]) -> float:
    """Share of the weight on the right foot that the lever rule between the sole centres
    gives for a CoM at ``com_x`` [m] (1/2 for feet side by side)."""
    centre = 0.5 * sum(cop_range)
    if sole_x[0] == sole_x[1]:
        return 0.5
    return float(np.clip((com_x - sole_x[1] - centre) / (sole_x[0] - sole_x[1]), 0.0, 1.0))


def planned_wrenches(com_x: float, share_r: float, sole_x: np.ndarray, cop_range: tuple[float, float],
                     weight_N: float, f_min_N: float) -> np.ndarray:
    """Static foot wrenches (2, 3) holding the weight with a CoM at ``com_x`` [m], the share
    ``share_r`` on the right foot (the other keeps at least ``f_min_N``): both CoPs at the sole
    centre shifted alike until the moments about the CoM cancel (as far as the soles allow)."""
    lo, hi = cop_range
    shares = np.array([share_r, 1.0 - share_r])
    fz = np.maximum(weight_N * shares, f_min_N)
    cop = np.clip(com_x - shares @ sole_x, lo, hi)
    return np.column_stack([np.zeros(2), fz, -cop * fz])


@dataclass(frozen=True)
class Phase:
    """A part of a standing plan: ``reference(t)`` for t [s] from the phase's start, tracked
    with ``gains`` for ``ticks`` control ticks; ``y_end`` is its final posture."""

    name: str
    ticks: int
    reference: Callable[[float], Reference]
    gains: ComplianceGains
    y_end: np.ndarray


@dataclass(frozen=True)
class StandTick:
    """What one :class:`Stander` tick computed."""

    phase: str
    reference: Reference
    tau_m: np.ndarray            # (6,) motor torque command [N m]
    tau_d: np.ndarray            # (6,) balancer's desired link torques [N m]
    W_bal: np.ndarray            # (2, 3) commanded balancing wrenches
    com_error: np.ndarray        # (3,) x - x_d [m, m, rad]
    qp_feasible: bool
    wrench_violation: bool       # a commanded balancing wrench outside eq. (6)
    compute_s: float             # wall time of the inner loop's computation [s]


class Stander:
    """Standing balance on the inner loop, following a plan of :class:`Phase` s
    (:meth:`follow`; the plan's last reference is held once it is through)."""

    def __init__(self, sim: CRunnerSim, config: ControllerConfig, feet_x: Sequence[float] = (0.1, -0.1)):
        """``feet_x``: the sole points (right, left) of the double-support postures [m]."""
        self.sim, self.config = sim, config
        self.loop = InnerLoop(config, sim)
        self.planner = CRunnerSim(sim.params)      # scratch model for posture planning
        self.dt = sim.params.simulation.timestep_s
        self.contact = self.loop.balancer.contact
        self.weight_N = self.loop.balancer.weight_N
        self.sole_x = np.asarray(feet_x, dtype=float)
        self.plan: tuple[Phase, ...] = ()
        self.violation_ticks = 0     # ticks with a wrench violation since the reset
        self._phase, self._start, self._k = 0, 0, 0

    # ---- planning ----------------------------------------------------------------------------
    @property
    def cop_range(self) -> tuple[float, float]:
        return (self.contact.cop_min_m, self.contact.cop_max_m)

    def pose(self, com_x: float | None = None) -> np.ndarray:
        """Double-support posture y (9,) on the soles, the CoM at ``com_x`` (default: the
        middle of the support polygon)."""
        base, q = double_support_pose(self.planner, feet_x=tuple(self.sole_x), com_x_target=com_x)
        return np.concatenate([base, q])

    def com_of(self, y: np.ndarray) -> np.ndarray:
        self.planner.set_state(y[:3], y[3:])
        return self.planner.com()

    def gains(self, y: np.ndarray, balancing: tuple[bool, bool]) -> ComplianceGains:
        return compliance_gains(self.config.balancer, self.loop.model, y, balancing, self.sim.stiffness)

    def _ticks(self, seconds: float) -> int:
        return int(round(seconds / self.dt))

    def _wrenches(self, com_x: float, share_r: float) -> np.ndarray:
        return planned_wrenches(com_x, share_r, self.sole_x, self.cop_range, self.weight_N,
                                self.config.contact.f_min_N)

    def hold(self, y: np.ndarray, seconds: float, name: str = "hold") -> Phase:
        """Hold ``y`` on both feet, the weight shared by the lever rule."""
        com_x = self.com_of(y)[0]
        ref = Reference.hold(y, self._wrenches(com_x, lever_share(com_x, self.sole_x, self.cop_range)))
        return Phase(name, self._ticks(seconds), lambda t: ref, self.gains(y, (True, True)), y)

    def shift_onto(self, y: np.ndarray, stance: int, seconds: float, name: str = "shift") -> Phase:
        """From ``y``, move the CoM over the sole centre of foot ``stance`` (0 right, 1 left)
        while the planned wrenches move the whole load onto it."""
        com_a = self.com_of(y)[0]
        share_a = lever_share(com_a, self.sole_x, self.cop_range)
        com_b, share_b = self._stance_com(stance), (1.0, 0.0)[stance]
        y_b = self.pose(com_b)

        def reference(t: float) -> Reference:
            yt, dyt, ddyt = blend(y, y_b, t, seconds)
            p = min_jerk(t, seconds)[0]
            W = self._wrenches(com_a + (com_b - com_a) * p, share_a + (share_b - share_a) * p)
            return Reference(yt, dyt, ddyt, W, (True, True))

        return Phase(name, self._ticks(seconds), reference, self.gains(y_b, (True, True)), y_b)

    def lift(self, y: np.ndarray, stance: int, lift_m: float, lift_s: float, seconds: float,
             name: str = "lift") -> Phase:
        """From ``y`` (the CoM over foot ``stance``), switch the other foot to interaction mode
        and lift it ``lift_m`` [m] in ``lift_s`` [s]; ``seconds`` in all."""
        swing = 1 - stance
        p = self.sim.params
        y_lift = y.copy()
        y_lift[3 + 3 * swing:6 + 3 * swing] = leg_ik(
            p, y[:2], y[2], np.array([self.sole_x[swing], p.foot.ankle_height_m + lift_m]))
        W = self._wrenches(self._stance_com(stance), (1.0, 0.0)[stance])
        W[swing] = 0.0
        balancing = (stance == 0, stance == 1)

        def reference(t: float) -> Reference:
            yt, dyt, ddyt = blend(y, y_lift, t, lift_s)
            return Reference(yt, dyt, ddyt, W, balancing)

        return Phase(name, self._ticks(seconds), reference, self.gains(y_lift, balancing), y_lift)

    def _stance_com(self, stance: int) -> float:
        return self.sole_x[stance] + 0.5 * sum(self.cop_range)

    # ---- the controller ----------------------------------------------------------------------
    def follow(self, plan: Sequence[Phase]) -> None:
        """The plan from the next :meth:`reset` on."""
        if not plan:
            raise ValueError("a standing plan needs at least one phase")
        self.plan = tuple(plan)

    def reset(self) -> None:
        """The plan's first posture at rest, springs preloaded (:meth:`InnerLoop.precompensate`)."""
        if not self.plan:
            raise RuntimeError("Stander.reset: no plan (call follow() first)")
        first = self.plan[0]
        self.loop.precompensate(first.reference(0.0), first.gains)
        self.violation_ticks = 0
        self._phase, self._start, self._k = 0, 0, 0

    def tick(self) -> StandTick:
        while self._phase < len(self.plan) - 1 and self._k - self._start >= self.plan[self._phase].ticks:
            self._start += self.plan[self._phase].ticks
            self._phase += 1
        phase = self.plan[self._phase]
        ref = phase.reference((self._k - self._start) * self.dt)
        t0 = time.perf_counter()
        tau_m, out = self.loop.compute(ref, phase.gains)
        compute_s = time.perf_counter() - t0
        violation = any(self.contact.violation(out.W_bal[s]) > WRENCH_TOL for s in (0, 1) if ref.balancing[s])
        self.violation_ticks += int(violation)
        self._k += 1
        return StandTick(phase.name, ref, tau_m, out.tau, out.W_bal, out.com_error, out.feasible,
                         violation, compute_s)


@dataclass(frozen=True)
class HoldTick:
    tau_m: np.ndarray            # (6,) motor torque command [N m]
    qp_feasible: bool = True     # no QP in a position hold


class PositionHold:
    """Motor position hold: both feet flat in a double-support posture, the posture's static
    torques (eq. (2) at rest) preloaded into the springs, every motor held at
    theta_d = q_0 + K^-1 tau_static by the SEA cascade of eq. (30) with the desired link
    position fixed (no balancer: the robot stands on its intrinsic stiffness alone)."""

    def __init__(self, sim: CRunnerSim, sea: SeaGains, hip_height_m: float = 0.80, pitch: float = 0.1):
        p, a = sim.params, sim.params.actuators
        self.sim, self.hip_height_m, self.pitch = sim, hip_height_m, pitch
        self.cascade = SeaCascade(sea, sim.stiffness, sim.motor_inertia, a.motor_torque_max_Nm,
                                  a.motor_speed_max_rad_s, p.simulation.timestep_s)
        self.q0 = self.tau_static = None     # the held posture and its static torques (after reset)
        self._zero = np.zeros(6)

    def reset(self) -> None:
        self.q0, self.tau_static = preload_standing(self.sim, hip_height_m=self.hip_height_m, pitch=self.pitch)
        self.cascade.reset()

    def tick(self) -> HoldTick:
        s = self.sim
        return HoldTick(self.cascade.compute(self.tau_static, self.q0, self._zero, s.theta(), s.dtheta()))
