"""The whole model-based walking system, one control tick at a time (paper Fig. 2).

Per tick (the physics rate, 1 kHz): the pattern generator's reference
(primitives, eq. (14)), the swing-foot adjustment of eq. (17) plus an
optional external residual (the RL action), the balancer of eq. (18)-(22)
with its QP, and the SEA cascade of eq. (30)-(31). At each touchdown the
step planner (:mod:`crunner_gym.planning.planners`) chooses the next step task k. The
pattern is sampled at its own clock (:attr:`Walker.clock_s`): the simulation's, but held back
while a double support is held for a robot that lags its reference (:class:`Hold`).

The per-tick arithmetic runs in compiled kernels (:mod:`crunner_gym.fast`): the pattern
sample, the balancer's kinematics pass (which also gives eq. (17)'s CoM terms, so the
reference's and the robot's CoM are computed once per tick), the QP data, the cascade; the
planner, the gains of a new contact state and the touchdown logic stay in Python (rare).
:meth:`Walker.tick` is one tick in Python; between events the rollout runs many ticks in one
compiled call (:func:`crunner_gym.fast.loop.run`, the same states bit for bit) on
:meth:`Walker.loop_arguments`, and hands the events' ticks back to :meth:`Walker.tick`.

Step timing: with a primitive source over durations
(:class:`~crunner_gym.primitives.source.PrimitiveSource`) the planner's
:class:`~crunner_gym.planning.planners.StepTask` carries the next step's single support, plus
an external timing residual (the envs' ``timing`` residual), clipped into the source's durations; with
a source of one duration every step has that duration, as before.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from crunner_gym.config import CONFIG_DIR, load, nonnegative, positive
from crunner_gym.control.balancer import NO_LANDING, compliance_gains
from crunner_gym.control.inner_loop import InnerLoop
from crunner_gym.control.params import ControllerConfig
from crunner_gym.fast import loop
from crunner_gym.fast.planar import L_ADJUST, L_B0, L_B1, L_MAX, L_MIN, L_RESIDUAL, L_S, L_SIZE, L_SWING, O_SIZE
from crunner_gym.fast.tick import P_DDTAU, P_DDY, P_DTAU, P_DY, P_SIZE, P_Y, ROW
from crunner_gym.gait.pattern import RIGHT, GaitPhase, PatternGenerator, reference
from crunner_gym.planning.planners import StepPlanner, Touchdown
from crunner_gym.primitives.grid import feasible_region
from crunner_gym.primitives.protocol import PrimitiveFor
from crunner_gym.primitives.reference import Reference
from crunner_gym.robot.sim import CRunnerSim

DEFAULT_WALKING_YAML = CONFIG_DIR / "walking.yaml"
HOLD_HEIGHT_MIN_M = 0.3   # [m] the CoM height Hold's omega assumes at least (a robot already falling)
LIFTOFF_DSP_S = 0.01    # [s] the double support a lift-off re-plan tells the planner (none left: a short one)
_A = {name: i for i, name in enumerate(loop.WALKER_ARGS)}     # loop_arguments' positions
_NO_ERROR = np.zeros(3)     # the lift-off error's place before the lift-off


@dataclass(frozen=True)
class Adjustment:
    """Eq. (17): landing shift b0 dx_CoM + b1 dx_CoM-dot, bounded."""

    b0: float = nonnegative()     # [m/m]
    b1: float = nonnegative()     # [s]
    max_m: float = nonnegative()


@dataclass(frozen=True)
class Reach:
    """A foot that is planned down but feels no contact keeps reaching for the floor."""

    speed_mps: float = positive()   # its target descends at this speed below the planned sole
    max_m: float = positive()       # by at most this much


@dataclass(frozen=True)
class Hold:
    """The double support held while the robot lags its reference: the pattern's clock (the time
    at which the primitives are sampled) runs at a rate r in [0, 1] in the double support, 1 in the
    single support. With the measured capture point xi = x + x-dot / omega (omega = sqrt(g / h), h
    the CoM's height above the stance sole) and the reference's at rate r, xi_ref(r) = x_ref +
    r v_ref / omega (its velocity scaled with the clock), the lag e(r) = xi_ref(r) - xi sets
    r = clip(1 - (e(r) - dead_band_m) / band_m, 0, 1), solved for r in closed form; x_ref moves by
    the landed foot's error against its planned foothold (eq. (17)'s shift with it), as the next
    step's anchor (eq. (14)) will move it. A robot pushed back (or landed short) so stays in the
    double support, both feet down and its balancer pulling towards the paused reference, until
    its capture point has caught up; then the rear foot lifts. A foot landed ahead of its plan (eq.
    (17) after a forward push, or a landing residual) holds it too, until the capture point has
    reached the landed foot's reference. The reference's velocities scale with r, its
    accelerations with r^2; its wrenches stay the primitive's."""

    band_m: float = nonnegative()        # lag over the dead band that stops the clock [m]; 0: off
    dead_band_m: float = nonnegative()   # lag the clock ignores [m]


@dataclass(frozen=True)
class Fall:
    """When the walking robot has fallen (:meth:`crunner_gym.robot.sim.CRunnerSim.fallen`): any
    robot part but a foot touching floor or terrain, or the base (hip axis) below this height."""

    base_height_min_m: float = positive()


@dataclass(frozen=True)
class WalkingConfig:
    target_speed_mps: float
    step_planner: Literal["mpc", "heuristic", "none", "mpc-timing"]    # crunner_gym.planning.planners.PLANNERS
    start_step_length_m: float
    max_step_change_m: float = positive()
    anchor_blend_fraction: float = positive()   # (0, 1]: PatternGenerator's; 1: the anchor with eq. (14)'s blend
    liftoff_blend_fraction: float = nonnegative()   # [0, 1]: the swing foot's target starts at its measured pose
                                                    # and joins the primitive's over this share of the single
                                                    # support (0: the primitive's from the lift-off on)
    adjustment: Adjustment
    reach: Reach
    hold: Hold
    fall: Fall

    def __post_init__(self) -> None:
        if not self.anchor_blend_fraction <= 1.0:
            raise ValueError(f"anchor_blend_fraction must lie in (0, 1], got {self.anchor_blend_fraction}")
        if not self.liftoff_blend_fraction <= 1.0:
            raise ValueError(f"liftoff_blend_fraction must lie in [0, 1], got {self.liftoff_blend_fraction}")


def load_walking(path: str | Path = DEFAULT_WALKING_YAML) -> WalkingConfig:
    """``configs/walking.yaml`` (or ``path``), validated; change fields with
    :func:`crunner_gym.config.with_overrides`."""
    return load(WalkingConfig, path, "walking")


@dataclass(slots=True)
class TickInfo:
    """What one tick computed (for logging, observations and metrics)."""

    reference: Reference
    gait: GaitPhase
    tau_m: np.ndarray          # motor torque command [N m]
    tau_d: np.ndarray          # balancer's desired link torque [N m]
    W_bal: np.ndarray          # commanded balancing wrenches (2, 3)
    qp_feasible: bool
    swing_offset_m: float      # current landing shift of the swing foot (eq. (17) + residual)
    touchdown: bool            # a touchdown happened this tick (the planner ran)


class Walker:
    """Pattern generator + planner + inner loop for one simulated robot."""

    def __init__(self, sim: CRunnerSim, primitive_for: PrimitiveFor, config: WalkingConfig,
                 controller: ControllerConfig, planner: StepPlanner):
        """``primitive_for(k)``: step length [m] -> :class:`~crunner_gym.primitives.protocol.StepPrimitive`
        (e.g. a :class:`~crunner_gym.primitives.source.PrimitiveSource`); ``planner``: one of
        :mod:`crunner_gym.planning.planners`. :class:`crunner_gym.system.WalkingSystem` builds
        all of them from the configuration files."""
        self.sim = sim
        self.config = config
        self.controller = controller
        self.primitive_for = primitive_for
        self.planner = planner
        self.inner = InnerLoop(controller, sim)
        self.pattern = PatternGenerator(primitive_for, config.anchor_blend_fraction)
        self.region = feasible_region(primitive_for)     # None: a fixed-timing source
        self.residual_m = 0.0
        self.timing_residual_s = 0.0
        self.damping_ratio = controller.balancer.com_damping_ratio
        self._gains = None
        a = config.adjustment      # eq. (17) parameters of the balancer's landing-shift pass
        self._landing = np.zeros(L_SIZE)
        self._landing[[L_B0, L_B1, L_MAX, L_ADJUST]] = a.b0, a.b1, a.max_m, float(planner.adjusts_landing)

    # ---- episode -------------------------------------------------------------------------
    def reset(self) -> None:
        """Put the robot in the start primitive's lift-off state, exactly (positions, velocities,
        spring preload theta = q + K^-1 tau, dtheta = dq + K^-1 dtau from the planned link
        torque, K the simulated springs), right foot standing."""
        prim = self.primitive_for(self.config.start_step_length_m)
        s = prim.sample(0.0)
        y, dy = s.y, s.dy
        K = self.sim.stiffness
        theta = y[3:] if s.tau is None else y[3:] + s.tau / K
        dtheta = dy[3:] if s.dtau is None else dy[3:] + s.dtau / K
        self.sim.set_state(y[:3], y[3:], theta=theta, dbase=dy[:3], dq=dy[3:], dtheta=dtheta)
        self.inner.sea.reset()
        self.planner.reset()
        self.pattern.start(self.sim.time, prim.step_length_m, RIGHT, 0.0)
        self._nominal_T = prim.duration_s
        self.pattern.request(self.nominal_next(prim.step_length_m))
        self._bound_landing()
        self.residual_m = 0.0
        self.timing_residual_s = 0.0
        self.damping_ratio = self.controller.balancer.com_damping_ratio
        self._landed = None        # measured sole (x, z) of the foot that touched down last
        self._in_dsp = False
        self._felt = True          # the foot planned down has felt the floor
        self._t_touchdown = 0.0
        self._shift = 0.0          # landing shift of the current swing foot [m]
        self._lift_error = None    # the swing foot's pose less its reference's at the lift-off (liftoff_blend_fraction)
        self._balancing = None
        self._gains = self._gains_y = None     # the compliance gains and the posture they were made for
        self.held_s = 0.0          # simulated time the pattern's clock stood still (Hold) [s]

    def set_residual(self, dx_m: float) -> None:
        """An external shift [m] of the current swing foot's landing (added to eq. (17))."""
        if not np.isfinite(dx_m):
            raise ValueError(f"residual must be finite, got {dx_m}")
        self.residual_m = float(dx_m)

    def set_timing_residual(self, dssp_s: float) -> None:
        """An external change [s] of the next step's single support (added to the planner's, then
        clipped into the source's durations; no effect with a source of one duration)."""
        if not np.isfinite(dssp_s):
            raise ValueError(f"timing residual must be finite, got {dssp_s}")
        self.timing_residual_s = float(dssp_s)

    def set_damping_ratio(self, xi: float) -> None:
        """The damping ratio of the CoM compliance (eq. (29)'s design, configured
        ``balancer.com_damping_ratio``) from the next tick on; > 0."""
        if not (np.isfinite(xi) and xi > 0.0):
            raise ValueError(f"damping ratio must be finite and > 0, got {xi}")
        if float(xi) != self.damping_ratio:
            self.damping_ratio = float(xi)
            if self._gains is not None:    # the contact state's gains again, at the posture they were made for
                self._gains = self._compliance_gains(self._gains_y, self._balancing)

    @property
    def adapts_timing(self) -> bool:
        """The source offers more than one step duration."""
        return self.region is not None and len(self.region.ssp_s) > 1

    @property
    def landing_bounds_m(self) -> tuple[float, float]:
        """Eq. (17)'s bounds (lo, hi) [m] on the current step's landing shift (the planner's)."""
        return float(self._landing[L_MIN]), float(self._landing[L_MAX])

    def _bound_landing(self) -> None:
        """Eq. (17)'s bounds for the step that began (the planner's, from its length and timing)."""
        cur = self.pattern.current
        lo, hi = self.planner.landing_bounds_m(cur.step_length_m, cur.t_ssp_s, self.config.adjustment.max_m)
        self._landing[L_MIN], self._landing[L_MAX] = lo, hi

    @property
    def clock_s(self) -> float:
        """The pattern's clock [s]: the simulation time less the time the double support was held
        (:class:`Hold`); the primitives are sampled at it."""
        return self.sim.time - self.held_s

    def gait(self) -> GaitPhase:
        """Stance leg, phase and step index now (at the pattern's clock)."""
        return self.pattern.gait(self.clock_s)

    # ---- per tick ------------------------------------------------------------------------
    def tick(self) -> TickInfo:
        sim, pattern = self.sim, self.pattern
        t = self.clock_s
        if self.planner.replans_at_liftoff and self._landed is not None and pattern.step_over(t):
            # the step that begins now, decided again from the state at its lift-off (a push in the
            # double support, which the touchdown's decision did not know)
            self.plan(pattern.sample(t), pattern.gait(t), LIFTOFF_DSP_S, self._landed)
        if pattern.advance(t, self._landed):
            self._landed = None
            self._lift_error = None
            self._bound_landing()
        ref = pattern.sample(t)
        gait = pattern.gait(t)
        swing = 1 - gait.stance
        in_dsp = all(ref.balancing)
        sensed = sim.sensed()
        if in_dsp and self.config.hold.band_m > 0.0:
            rate = self._hold_rate(sensed, ref)
            if rate < 1.0:
                self.held_s += (1.0 - rate) * sim.model.opt.timestep
                ref = reference(ref.y, ref.dy * rate, ref.ddy * rate ** 2, ref.wrenches, ref.balancing,
                                dtau=None if ref.dtau is None else ref.dtau * rate,
                                ddtau=None if ref.ddtau is None else ref.ddtau * rate ** 2)
        touchdown = in_dsp and not self._in_dsp
        self._in_dsp = in_dsp
        offset = np.zeros((2, 3))
        balancing = ref.balancing
        if touchdown:
            self._landed = sim.foot_pose(swing)[:2]
            self._t_touchdown, self._felt = sim.time, False
            cur = pattern.current
            self.plan(ref, gait, cur.duration_s - cur.t_ssp_s, self._landed)
        if in_dsp and not self._felt:
            # planned down: balance on it once it feels the floor; until then it reaches lower
            # (an unmodelled step down), landing shift kept, the other foot carrying the robot
            if sim.in_contact()[swing]:
                self._felt = True
                self._landed = sim.foot_pose(swing)[:2]
            else:
                r = self.config.reach
                balancing = (True, False) if swing == 1 else (False, True)
                offset[swing] = [self._shift, -min(r.speed_mps * (sim.time - self._t_touchdown), r.max_m), 0.0]
        if balancing != self._balancing:       # contact state changed: gains of eq. (25)-(29)
            self._balancing, self._gains_y = balancing, ref.y
            self._gains = self._compliance_gains(ref.y, balancing)
        landing = None
        if not in_dsp:      # eq. (17) + residual, from the balancer's kinematics pass (planar.balance)
            s = min(1.0, gait.phase * pattern.current.duration_s / pattern.current.t_ssp_s)
            if self._lift_error is not None:    # the swing starts where the foot was: that error fades out
                u = min(1.0, s / self.config.liftoff_blend_fraction)
                offset[swing] = self._lift_error * (1.0 - u * u * (3.0 - 2.0 * u))
            landing = self._landing
            landing[L_SWING], landing[L_S], landing[L_RESIDUAL] = swing, 3 * s ** 2 - 2 * s ** 3, self.residual_m
        wrenches = ref.wrenches if balancing == ref.balancing else np.where(
            np.array(balancing)[:, None], ref.wrenches, 0.0)
        bref = reference(ref.y, ref.dy, ref.ddy, wrenches, balancing, dtau=ref.dtau, ddtau=ref.ddtau,
                         foot_offset=offset)
        tau_m, out = self.inner.compute(bref, self._gains, landing, sensed)
        if landing is not None:
            self._shift = self.inner.balancer.landing_shift()
            if self._lift_error is None and self.config.liftoff_blend_fraction > 0.0:     # the lift-off's tick
                self._lift_error = self.inner.balancer.foot_error()
        return TickInfo(ref, gait, tau_m, out.tau, out.W_bal, out.feasible, self._shift, touchdown)

    # ---- the compiled loop's ticks (crunner_gym.fast.loop) -------------------------------------
    def loop_arguments(self, state: np.ndarray) -> tuple | None:
        """The walker's arguments of the compiled loop (:func:`crunner_gym.fast.loop.run`'s
        ``t0`` to ``offset``, with fresh output buffers) for the ticks from now on, its scalars
        written into ``state``; None where the next tick must run in Python: before the first
        tick, with a primitive that has no table (:meth:`PatternGenerator.loop_arguments`)."""
        pattern = self.pattern.loop_arguments()
        if pattern is None or self._balancing is None or self._gains is None:
            return None
        state[loop.S_HELD], state[loop.S_IN_DSP], state[loop.S_SHIFT] = self.held_s, self._in_dsp, self._shift
        inner, h = self.inner, self.config.hold
        bal, sea, sim = inner.balancer, inner.sea, self.sim
        n = 1 + (self._balancing[0] and self._balancing[1])
        lift = self._lift_error
        return (*pattern, h.band_m, h.dead_band_m, HOLD_HEIGHT_MIN_M, bal.gravity_m_s2, self._landed is not None,
                0.0 if self._landed is None else float(self._landed[0]), self._felt, sim.foot_geom, self._t_touchdown,
                self.config.reach.speed_mps, self.config.reach.max_m, *self._balancing,
                lift is not None, _NO_ERROR if lift is None else lift, self.config.liftoff_blend_fraction,
                self.residual_m, self._landing, NO_LANDING,
                *bal.model_arrays, inner.y_adr, sim.link_dof, bal.packed_gains(self._gains), bal.weight_N,
                np.empty(O_SIZE), bal.G, np.empty((2, 3)), *bal.qp_arguments(n), np.empty(3), np.empty((2, 3)),
                np.empty((loop.LOG_ROWS, 27)),
                sea.K, sea.B, sea.gains.K_P, sea.gains.K_VP, sea.gains.K_VI, sea.speed_max, sea.torque_max, sea.dt,
                sea.integral, sea.velocity_command, np.empty(6),
                np.empty(P_SIZE), np.empty((2, 3)), np.empty((2, 3)), np.empty(ROW), np.empty(ROW), np.empty(3),
                np.empty((2, 3)))

    def loop_returned(self, state: np.ndarray, ticks: int, args: tuple) -> TickInfo | None:
        """After the compiled loop ran ``ticks`` ticks on ``args`` (:meth:`loop_arguments`): the
        walker's scalars and the QP's warm-start log from ``state``; the last tick's info (None
        for none)."""
        self.held_s, self._in_dsp, self._shift = float(state[loop.S_HELD]), bool(state[loop.S_IN_DSP]), \
            float(state[loop.S_SHIFT])
        n = 1 + (self._balancing[0] and self._balancing[1])
        rows = int(state[loop.S_LOG_N])
        if state[loop.S_LOG_CLEARED] or rows:
            self.inner.balancer.qp.extend_log(n, bool(state[loop.S_LOG_CLEARED]), args[_A["log"]][:rows, :12 * n + 3],
                                               bool(state[loop.S_FRESH]))
        if ticks == 0:
            return None
        out = args[_A["out"]]
        self.inner.balancer.keep_output(out)
        return self._loop_info(state, args, out[:6], args[_A["W_bal"]], True)

    def loop_fallback(self, state: np.ndarray, args: tuple) -> TickInfo:
        """The rest of the tick the compiled loop left after its exact QP was not feasible (its
        code in ``state``): the QP's fallback, the SEA cascade, the landing shift, as :meth:`tick`."""
        self.loop_returned(state, 0, args)
        bal = self.inner.balancer
        out = bal.settle(int(state[loop.S_CODE]), self._balancing, args[_A["out"]], args[_A["W_int"]], args[_A["W_bal"]],
                         args[_A["r"]])
        if not self._in_dsp:
            self._shift = bal.landing_shift()
        ref = self._loop_reference(args, self._balancing, args[_A["W_des"]], args[_A["offset"]])    # the balancer's
        tau_m = self.inner.motor_torque(out.tau, ref, self.sim.sensed())
        return self._loop_info(state, args, out.tau, out.W_bal, out.feasible, tau_m)

    def _loop_reference(self, args: tuple, balancing: tuple[bool, bool], wrenches: np.ndarray,
                        offset: np.ndarray | None = None) -> Reference:
        """The reference of the compiled loop's last tick (its buffers) with this contact state."""
        r = args[_A["ref"]]
        return reference(r[P_Y:P_Y + 9], r[P_DY:P_DY + 9], r[P_DDY:P_DDY + 9], wrenches, balancing,
                         dtau=r[P_DTAU:P_DTAU + 6], ddtau=r[P_DDTAU:P_DDTAU + 6], foot_offset=offset)

    def _loop_info(self, state, args, tau_d, W_bal, feasible, tau_m=None) -> TickInfo:
        """:meth:`tick`'s info of the compiled loop's last tick: the pattern's reference (its
        contact state, not a reaching foot's)."""
        p = self.pattern
        gait = GaitPhase(p.stance, float(state[loop.S_T_STEP]) / p.current.duration_s, p.step_index)
        stance_only = (True, False) if p.stance == RIGHT else (False, True)
        ref = self._loop_reference(args, (True, True) if self._in_dsp else stance_only, args[_A["W"]])
        return TickInfo(ref, gait, args[_A["tau_m"]] if tau_m is None else tau_m, tau_d, W_bal, feasible, self._shift,
                        False)

    def _hold_rate(self, sensed: tuple[np.ndarray, np.ndarray], ref: Reference) -> float:
        """The pattern clock's rate in the double support (:class:`Hold`), at the sensed state."""
        h = self.config.hold
        lag0, v_term = self.inner.capture_lag(sensed, ref, self.pattern.anchor_z_m, HOLD_HEIGHT_MIN_M)   # e(0) [m]
        if self._landed is not None:      # the reference as the landed foot will re-anchor it
            lag0 += self._landed[0] - (self.pattern.anchor_x_m + self.pattern.current_k)
        return min(max((h.band_m + h.dead_band_m - lag0) / (h.band_m + v_term), 0.0), 1.0)   # scalar: no np.clip

    def _compliance_gains(self, y: np.ndarray, balancing: tuple[bool, bool]):
        return compliance_gains(self.controller.balancer, self.inner.model, y, balancing, self.sim.stiffness,
                                self.damping_ratio)

    def reference_com(self, ref: Reference) -> tuple[np.ndarray, float]:
        """The reference's CoM [x, z] [m] and horizontal CoM velocity [m/s] (link model)."""
        cx, cz, vx, _ = self.inner.balancer.reference_com(ref.y, ref.dy)
        return np.array([cx, cz]), vx

    @property
    def gains(self):
        """The CoM compliance gains in effect (K_CoM, D_CoM of eq. (18), eq. (25)-(29)); None
        before the first tick."""
        return self._gains

    def nominal_next(self, k_now: float) -> float:
        """The next step length [m] of the target speed, at most ``max_step_change_m`` from ``k_now``."""
        c = self.config
        k_target = c.target_speed_mps * self._nominal_T
        return float(np.clip(k_target, k_now - c.max_step_change_m, k_now + c.max_step_change_m))

    def plan(self, ref: Reference, gait: GaitPhase, dsp_s: float, landed_m: np.ndarray) -> None:
        """The next step task from the planner, given the measured and the planned state with the
        double support of ``dsp_s`` [s] ahead and the landed sole at ``landed_m`` (x, z) [m]: at
        the touchdown (the whole DSP) and, for a planner that ``replans_at_liftoff``, again at the
        lift-off (:data:`LIFTOFF_DSP_S`). A state with
        the CoM not above the landed sole (the robot tumbling, before the fall criterion sees
        it) is no state to plan from: the nominal step, counted as a planner failure."""
        sim = self.sim
        com, vcom = sim.com(), sim.com_velocity()
        if not com[1] > landed_m[1]:
            self.planner.failures += 1
            self.pattern.request(self.nominal_next(self.pattern.current_k))
            return
        c_ref, v_ref = self.reference_com(ref)
        stance_ref = self.pattern.anchor_x_m
        task = self.planner.next_task(Touchdown(
            com[0], vcom[0], com[1] - landed_m[1], float(sim.foot_pose(gait.stance)[0]), float(landed_m[0]),
            c_ref[0], v_ref, c_ref[1] - self.pattern.anchor_z_m, stance_ref, stance_ref + self.pattern.current_k,
            self.config.target_speed_mps, self.nominal_next(self.pattern.current_k), dsp_s))
        ssp = None
        if self.adapts_timing and (task.ssp_s is not None or self.timing_residual_s != 0.0):
            base = self.region.nominal_ssp_s if task.ssp_s is None else task.ssp_s
            ssp = self.region.quantize(base + self.timing_residual_s)
        self.pattern.request(task.k_m, ssp)
