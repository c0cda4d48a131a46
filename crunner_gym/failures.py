"""Why a walking trial fell: per-tick failure detectors and the first cause.

:class:`FailureWatch` observes a :class:`~crunner_gym.envs.task.WalkingTask` tick by tick
(``task.observers``) from ``start_s`` on (a push's onset), reads a few named quantities of the
sim and the walker (:func:`signals`: no change of the simulation, some 20 us a tick beside the
tick's ~120 us; nothing before :data:`PREROLL_S` ahead of ``start_s``) and records, for each cause of :data:`CAUSES`, the first time its criterion held, as seconds after
``start_s``. The first cause of a fall is the cause with the earliest onset (ties: the order of
:data:`CAUSES`); ``fall`` (the fall criterion of ``configs/walking.yaml`` itself) when no other
came first.

The causes (thresholds: the module constants, units in their names). "Stance" and "swing" are
the walker's plan: the stance foot carries the robot in the single support, t_in the time
since the step's planned lift-off, t_ssp its planned single support (touchdown at t_ssp):

- ``stance_tip``: the stance sole rotates about its toe or heel edge: in contact, the measured
  centre of pressure within :data:`TIP_EDGE_M` of the edge, the sole pitched more than
  :data:`TIP_ANGLE_RAD` from level (the benchmark's floor is flat) and turning faster than
  :data:`TIP_RATE_RAD_S` (the CoP, a constraint solve, is computed only where angle and rate say so);
- ``stance_lift``: the stance foot without contact in the single support for
  :data:`LIFT_S` in a row (before its planned lift-off);
- ``stance_slip``: the stance sole point (below the ankle) in contact moves horizontally faster
  than :data:`SLIP_SPEED_MPS` for :data:`SLIP_S` in a row (sliding, or rolling fast on an edge);
- ``trunk_pitch``: the base pitch beyond +-:data:`TRUNK_PITCH_MAX_RAD`;
- ``scuff``: the swing foot touches the floor mid-swing: between :data:`LIFTOFF_S` after the
  lift-off and the middle of the single support;
- ``early_touchdown``: the swing foot touches between the middle of the single support and
  :data:`EARLY_S` before the planned touchdown;
- ``late_touchdown``: the swing foot has not touched :data:`LATE_S` after the planned touchdown;
- ``drive_limit``: a motor speed, motor torque or link torque limit tick
  (:class:`~crunner_gym.robot.sim.LimitCounts` grows);
- ``qp_infeasible``: the balancer's force QP infeasible for :data:`QP_INFEASIBLE_TICKS`
  ticks in a row;
- ``landing_out_of_reach``: the swing foot's landing shift (eq. (17) + residual) at a nonzero
  bound of the planner's (:meth:`~crunner_gym.planning.planners.StepPlanner.landing_bounds_m`)
  in the single support;
- ``planner_failure``: the step planner's failure count grows;
- ``fall``: the fall criterion.

The thresholds sit above what the undisturbed walk shows (0.175 m/s, every planner, 8 s from
the start, no reset noise): the stance foot there loses contact for up to 33 ms in mid single
support, rocks on its heel with the sole up to 0.07 rad pitched and turning at up to 2.7 rad/s,
slides at 0.1 m/s for up to 7 ms; the swing foot touches up to 50 ms early, leaves the floor
up to 37 ms after the lift-off and lands up to 61 ms late; the QP is infeasible for up to 56
ticks in a row; the trunk pitches 0.06 - 0.17 rad. None of the causes fires there
(``tests/test_failures.py``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np

CAUSES = ("stance_tip", "stance_lift", "stance_slip", "trunk_pitch", "scuff", "early_touchdown", "late_touchdown",
          "drive_limit", "qp_infeasible", "landing_out_of_reach", "planner_failure", "fall")

TIP_EDGE_M = 0.005            # CoP this near the toe or heel edge of the sole [m]
TIP_ANGLE_RAD = 0.15          # ... the sole pitched more than this from the floor [rad]
TIP_RATE_RAD_S = 1.0          # ... and turning faster than this [rad/s]
LIFT_S = 0.06                 # stance foot without contact in the single support this long [s]
SLIP_SPEED_MPS = 0.1          # stance sole sliding faster than this ... [m/s]
SLIP_S = 0.03                 # ... this long [s]
TRUNK_PITCH_MAX_RAD = 0.4     # base pitch bound [rad]
LIFTOFF_S = 0.08              # the swing foot leaves the floor within this after the lift-off [s]
EARLY_S = 0.1                 # a touchdown this much before the planned one is early [s]
LATE_S = 0.1                  # no touchdown this long after the planned one is late [s]
QP_INFEASIBLE_TICKS = 100     # consecutive QP-infeasible ticks [ticks]
BOUND_TOL_M = 1e-6            # the landing shift this near its bound is at it [m]
PREROLL_S = 0.2               # a watch reads the ticks from this long before its start on [s] (> QP_INFEASIBLE_TICKS)

_SITE = mujoco.mjtObj.mjOBJ_SITE
_VELOCITY = np.zeros(6)       # mj_objectVelocity's output, reused


class TickSignals(NamedTuple):
    """What the detectors read at one tick (units in the names; ``stance`` 0 right, 1 left)."""

    time_s: float
    step_index: int
    stance: int
    t_in_step_s: float             # time since the step's planned lift-off
    t_ssp_s: float                 # the step's planned single support
    contact: tuple[bool, bool]     # per foot (right, left)
    sole_pitch_rad: float          # stance sole pitch (0: flat on the floor)
    sole_pitch_rate_rad_s: float
    sole_speed_mps: float          # stance sole's horizontal speed
    cop_edge_m: float | None       # stance CoP's distance to the nearer sole edge (None: not needed)
    base_pitch_rad: float
    limit_ticks: int               # actuator limit ticks since the reset, all kinds
    qp_feasible: bool
    landing_shift_m: float
    landing_bounds_m: tuple[float, float]
    planner_failures: int
    fell: bool


def signals(task, info) -> TickSignals:
    """The :class:`TickSignals` of ``task`` (a :class:`~crunner_gym.envs.task.WalkingTask`) after
    the tick that gave ``info`` (its :class:`~crunner_gym.gait.walker.TickInfo`). The CoP needs
    the contact wrenches (a constraint solve): it is computed only where the sole tips by angle
    and rate; nothing here changes the simulation."""
    sim, walker = task.sim, task.walker
    d = sim.data
    gait, cur = info.gait, walker.pattern.current
    stance = gait.stance
    site = sim.sole_site[stance]
    R = d.site_xmat[site]
    pitch = math.atan2(R[2], R[0])              # R[0, 2], R[0, 0] of the row-major 3 x 3, as foot_pose
    vel = _VELOCITY
    mujoco.mj_objectVelocity(sim.model, d, _SITE, site, vel, 0)   # [rot xyz, lin xyz], world axes
    right, left = sim.in_contact().tolist()
    edge = None
    if (left if stance else right) and abs(pitch) > TIP_ANGLE_RAD and abs(vel[1]) > TIP_RATE_RAD_S:
        f_x, f_z, tau_y = sim.foot_wrenches()[stance]
        heel, toe = sim.params.foot.cop_range_m
        cop = -tau_y / f_z if f_z > 0.0 else 0.5 * (heel + toe)
        edge = float(min(cop - heel, toe - cop))
    counts = sim.limit_counts
    return TickSignals(d.time, gait.step_index, stance, gait.phase * cur.duration_s, cur.t_ssp_s, (right, left),
                       pitch, float(vel[1]), float(vel[3]), edge, float(d.qpos[sim.base_qpos[2]]),
                       counts.motor_torque + counts.motor_speed + counts.link_torque, info.qp_feasible,
                       info.swing_offset_m, walker.landing_bounds_m, task.system.planner.failures, task.rollout.fell)


class FailureDetector:
    """The criteria of :data:`CAUSES` over a sequence of :class:`TickSignals` (one per tick,
    :meth:`update`), from ``start_s`` on; :attr:`causes` {cause: onset [s after ``start_s``]},
    each cause once, at the first tick its criterion began to hold (for those that must hold a
    while, the start of that while)."""

    def __init__(self, start_s: float = 0.0):
        self.start_s = float(start_s)
        self.causes: dict[str, float] = {}
        self._last: TickSignals | None = None
        self._since: dict[str, float] = {}      # a criterion that must hold a while: since when [s]
        self._landed = False                    # the swing foot has touched in this step's landing window
        self._qp_run = 0

    @property
    def fell(self) -> bool:
        return "fall" in self.causes

    @property
    def first_cause(self) -> str | None:
        """None while not fallen; else the cause with the earliest onset (``fall`` if no other)."""
        if not self.fell:
            return None
        return min(self.causes, key=lambda c: (self.causes[c], CAUSES.index(c)))

    def _record(self, cause: str, t_s: float) -> None:
        if cause not in self.causes:
            self.causes[cause] = round(max(t_s, self.start_s) - self.start_s, 6)

    def _held(self, cause: str, now: bool, t_s: float, for_s: float) -> None:
        """``cause`` once ``now`` has held ``for_s`` [s] in a row (onset: where it began)."""
        if not now:
            if cause in self._since:
                del self._since[cause]
            return
        since = self._since.setdefault(cause, t_s)
        if t_s - since >= for_s - 1e-9:
            self._record(cause, since)

    def update(self, s: TickSignals) -> None:
        """The detectors at the tick of ``s`` (ticks in time order)."""
        (t, step, stance, t_in, t_ssp, contact, _, _, speed, edge, base_pitch, limits, qp_ok, shift, (lo, hi),
         failures, fell) = s
        last, self._last = self._last, s
        if last is None or step != last.step_index:     # the stance foot's runs end with its step
            self._since.pop("stance_lift", None)
            self._since.pop("stance_slip", None)
            self._landed = False
        if fell:
            self._record("fall", t)
        self._qp_run = 0 if qp_ok else self._qp_run + 1
        if t < self.start_s or last is None:
            return
        ssp, half, on_stance, on_swing = t_in < t_ssp, 0.5 * t_ssp, contact[stance], contact[1 - stance]
        if edge is not None and edge < TIP_EDGE_M:
            self._record("stance_tip", t)
        self._held("stance_lift", ssp and not on_stance, t, LIFT_S)
        self._held("stance_slip", on_stance and abs(speed) > SLIP_SPEED_MPS, t, SLIP_S)
        if abs(base_pitch) > TRUNK_PITCH_MAX_RAD:
            self._record("trunk_pitch", t)
        if on_swing and t_in >= half:
            self._landed = True
        if ssp and on_swing:
            if LIFTOFF_S <= t_in < half:
                self._record("scuff", t)
            elif half <= t_in < t_ssp - EARLY_S:
                self._record("early_touchdown", t)
        if not self._landed and t_in >= t_ssp + LATE_S:
            self._record("late_touchdown", t)
        if limits > last.limit_ticks:
            self._record("drive_limit", t)
        if self._qp_run >= QP_INFEASIBLE_TICKS:
            self._record("qp_infeasible", t - (QP_INFEASIBLE_TICKS - 1) * (t - last.time_s))
        if ssp and ((lo != 0.0 and abs(shift - lo) <= BOUND_TOL_M) or (hi != 0.0 and abs(shift - hi) <= BOUND_TOL_M)):
            self._record("landing_out_of_reach", t)
        if failures > last.planner_failures:
            self._record("planner_failure", t)


class FailureWatch(FailureDetector):
    """A :class:`FailureDetector` on a task's ticks: add it to ``task.observers`` (after the
    reset that starts the episode); it reads :func:`signals` each tick from :data:`PREROLL_S`
    before ``start_s`` on (the runs that must hold a while can begin before ``start_s``) and
    ignores the ticks that end earlier (``starts_s``: the task runs them compiled,
    :meth:`crunner_gym.envs.task.WalkingTask.advance`)."""

    def __init__(self, task, start_s: float = 0.0):
        super().__init__(start_s)
        self.task = task
        self.starts_s = start_s - PREROLL_S       # [s] simulated time

    def __call__(self, info) -> None:
        if self.task.sim.data.time >= self.starts_s:
            self.update(signals(self.task, info))


__all__ = ["CAUSES", "FailureDetector", "FailureWatch", "TickSignals", "signals"]
