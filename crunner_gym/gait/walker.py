"""The whole model-based walking system, one control tick at a time (paper Fig. 2).

Per tick (the physics rate, 1 kHz): the pattern generator's reference
(primitives, eq. (14)), the swing-foot adjustment of eq. (17) plus an
optional external residual (the RL action), the balancer of eq. (18)-(22)
with its QP, and the SEA cascade of eq. (30)-(31). At each touchdown the
step planner chooses the next step task k: the MPC of eq. (15)-(16)
(``mpc``), or the nominal step for the target speed (``heuristic``: with
eq. (17), ``none``: without).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np
import pinocchio as pin

from crunner_gym.config import CONFIG_DIR, load, nonnegative, positive
from crunner_gym.control.balancer import Reference, compliance_gains
from crunner_gym.control.inner_loop import InnerLoop
from crunner_gym.control.params import ControllerConfig, load_controller
from crunner_gym.gait.pattern import RIGHT, PatternGenerator, WalkReference
from crunner_gym.robot.sim import CRunnerSim

PLANNERS = ("mpc", "heuristic", "none")
DEFAULT_WALKING_YAML = CONFIG_DIR / "walking.yaml"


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
class WalkingConfig:
    target_speed_mps: float
    step_planner: Literal["mpc", "heuristic", "none"]
    start_step_length_m: float
    max_step_change_m: float = positive()
    adjustment: Adjustment
    reach: Reach


def load_walking(path: str | Path = DEFAULT_WALKING_YAML, target_speed_mps: float | None = None,
                 step_planner: str | None = None) -> WalkingConfig:
    """``configs/walking.yaml`` (or ``path``), with the target speed [m/s] and the step planner
    replaced where given (None keeps the file's)."""
    cfg = load(WalkingConfig, path, "walking")
    if step_planner is not None and step_planner not in PLANNERS:
        raise ValueError(f"step_planner must be one of {PLANNERS}, got {step_planner!r}")
    overrides = {"target_speed_mps": target_speed_mps, "step_planner": step_planner}
    return replace(cfg, **{k: v for k, v in overrides.items() if v is not None})


@dataclass
class TickInfo:
    """What one tick computed (for logging, observations and metrics)."""

    reference: WalkReference
    tau_m: np.ndarray          # motor torque command [N m]
    tau_d: np.ndarray          # balancer's desired link torque [N m]
    W_bal: np.ndarray          # commanded balancing wrenches (2, 3)
    qp_feasible: bool
    swing_offset_m: float      # current landing shift of the swing foot (eq. (17) + residual)
    touchdown: bool            # a touchdown happened this tick (the planner ran)


class Walker:
    """Pattern generator + planner + inner loop for one simulated robot."""

    def __init__(self, sim: CRunnerSim, primitive_for, config: WalkingConfig | None = None,
                 controller: ControllerConfig | None = None, planner=None):
        """``primitive_for(k)``: step length -> primitive (a learning.source.PrimitiveSource);
        ``planner``: an optimization.step_planner.StepPlanner for ``mpc`` (default: one from
        ``configs/planner.yaml`` for this robot's mass and feet)."""
        self.sim = sim
        self.config = config if config is not None else load_walking()
        if self.config.step_planner == "mpc" and planner is None:
            from optimization.step_planner import StepPlanner, load_planner_config
            planner = StepPlanner(load_planner_config(), sim.total_mass_kg, sim.params.foot)
        self.controller = controller if controller is not None else load_controller()
        self.primitive_for = primitive_for
        self.planner = planner
        self.inner = InnerLoop(self.controller, sim)
        self.pattern = PatternGenerator(primitive_for)
        self._pin_data = self.inner.model.createData()
        self.residual_m = 0.0
        self.plan = None
        self.planner_times_s: list[float] = []
        self.planner_failures = 0

    # ---- episode -------------------------------------------------------------------------
    def reset(self) -> None:
        """Put the robot in the start primitive's lift-off state, exactly (positions, velocities,
        spring preload theta = q + K^-1 tau, dtheta = dq + K^-1 dtau), right foot standing."""
        k0 = self.config.start_step_length_m
        prim = self.primitive_for(k0)
        s = prim.evaluate(0.0)
        y, dy = s["y"][0], s["dy"][0]
        self.sim.set_state(y[:3], y[3:], theta=s["theta"][0], dbase=dy[:3], dq=dy[3:], dtheta=s["dtheta"][0])
        self.inner.sea.reset()
        self.pattern.start(self.sim.time, prim.step_length_m, RIGHT, 0.0)
        self.pattern.request(self._nominal_next(prim.step_length_m))
        self.residual_m = 0.0
        self.plan = None
        self.planner_times_s, self.planner_failures = [], 0
        self._landed = None        # measured sole (x, z) of the foot that touched down last
        self._in_dsp = False
        self._felt = True          # the foot planned down has felt the floor
        self._t_touchdown = 0.0
        self._shift = 0.0          # landing shift of the current swing foot [m]
        self._balancing = None
        self._gains = None

    def set_residual(self, dx_m: float) -> None:
        """An external shift [m] of the current swing foot's landing (added to eq. (17))."""
        if not np.isfinite(dx_m):
            raise ValueError(f"residual must be finite, got {dx_m}")
        self.residual_m = float(dx_m)

    # ---- per tick ------------------------------------------------------------------------
    def tick(self) -> TickInfo:
        sim, pattern = self.sim, self.pattern
        t = sim.time
        if pattern.advance(t, self._landed):
            self._landed = None
        ref = pattern.sample(t)
        swing = 1 - ref.stance
        in_dsp = all(ref.balancing)
        touchdown = in_dsp and not self._in_dsp
        self._in_dsp = in_dsp
        offset = np.zeros((2, 3))
        balancing = ref.balancing
        if touchdown:
            self._landed = sim.foot_pose(swing)[:2]
            self._t_touchdown, self._felt = t, False
            self._on_touchdown(ref)
        if in_dsp and not self._felt:
            # planned down: balance on it once it feels the floor; until then it reaches lower
            # (an unmodelled step down), landing shift kept, the other foot carrying the robot
            if sim.in_contact()[swing]:
                self._felt = True
                self._landed = sim.foot_pose(swing)[:2]
            else:
                r = self.config.reach
                balancing = (True, False) if swing == 1 else (False, True)
                offset[swing] = [self._shift, -min(r.speed_mps * (t - self._t_touchdown), r.max_m), 0.0]
        if balancing != self._balancing:       # contact state changed: gains of eq. (25)-(29)
            self._balancing = balancing
            self._gains = compliance_gains(self.controller.balancer, self.inner.model, ref.y,
                                           balancing, sim.stiffness)
        if not in_dsp:
            self._shift = self._landing_shift(ref)
            s = min(1.0, ref.phase * pattern.current.duration_s / pattern.current.t_ssp_s)
            offset[swing, 0] = (3 * s ** 2 - 2 * s ** 3) * self._shift   # 0 at lift-off to the full shift
        wrenches = ref.wrenches if balancing == ref.balancing else np.where(
            np.array(balancing)[:, None], ref.wrenches, 0.0)
        bref = Reference(ref.y, ref.dy, ref.ddy, wrenches, balancing, foot_offset=offset)
        tau_m, out = self.inner.compute(bref, self._gains, ref.dtau, ref.ddtau)
        return TickInfo(ref, tau_m, out.tau, out.W_bal, out.feasible, self._shift, touchdown)

    def reference_com(self, ref: WalkReference) -> tuple[np.ndarray, float]:
        """The reference's CoM [x, z] [m] and horizontal CoM velocity [m/s] (link model)."""
        c = pin.centerOfMass(self.inner.model, self._pin_data, ref.y, ref.dy)
        return c[[0, 2]], float(self._pin_data.vcom[0][0])

    def _landing_shift(self, ref: WalkReference) -> float:
        """Eq. (17) (off for ``none``) plus the residual, bounded by ``adjustment.max_m``."""
        a = self.config.adjustment
        shift = self.residual_m
        if self.config.step_planner != "none":
            c_d, v_d = self.reference_com(ref)
            shift += a.b0 * (self.sim.com()[0] - c_d[0]) + a.b1 * (self.sim.com_velocity()[0] - v_d)
        return float(np.clip(shift, -a.max_m, a.max_m))

    def _nominal_next(self, k_now: float) -> float:
        c = self.config
        k_target = c.target_speed_mps * self.pattern.current.duration_s
        return float(np.clip(k_target, k_now - c.max_step_change_m, k_now + c.max_step_change_m))

    def _on_touchdown(self, ref: WalkReference) -> None:
        """The next step task: the nominal step for the target speed, corrected by the MPC of
        eq. (15)-(16) for ``mpc``.

        The point-mass MPC and the multi-body primitives disagree on the nominal gait (in
        steady walking at 0.175 m/s the CoM is slowest at touchdown, which the point mass reads
        as a need for shorter steps: ~0.115 m instead of the primitives' 0.14 m). So the MPC
        is solved twice, from the measured state and from the reference's (CoM state and
        footholds the pattern generator planned), and its difference is the correction:
        k = k_nominal + k_MPC(measured) - k_MPC(reference). Without a disturbance the robot
        walks its primitives; a disturbance moves the next foothold as the MPC says. If either
        solve fails, the nominal step stands and the failure is counted."""
        k_nominal = self._nominal_next(self.pattern.current_k)
        if self.config.step_planner != "mpc":
            self.pattern.request(k_nominal)
            return
        sim, target = self.sim, self.config.target_speed_mps
        com, vcom = sim.com(), sim.com_velocity()
        measured = self.planner.plan(com[0], vcom[0], com[1] - self._landed[1], float(sim.foot_pose(ref.stance)[0]),
                                     float(self._landed[0]), target, warm_start=self.plan)
        c_ref, v_ref = self.reference_com(ref)
        stance_ref = self.pattern.anchor_x_m
        reference = self.planner.plan(c_ref[0], v_ref, c_ref[1] - self.pattern.anchor_z_m, stance_ref,
                                      stance_ref + self.pattern.current_k, target, warm_start=self.plan)
        self.planner_times_s.append(measured.solve_time_s + reference.solve_time_s)
        self.plan = measured
        if measured.success and reference.success:
            k_nominal += measured.step_length_m - reference.step_length_m
        else:
            self.planner_failures += 1
        self.pattern.request(k_nominal)
