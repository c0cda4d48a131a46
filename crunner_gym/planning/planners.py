"""Step planners behind one interface: at each touchdown, the next step task k [m].

Every planner starts from the nominal step the walking configuration asks for
(the target speed times the step duration, approached by at most
``max_step_change_m`` per step); they differ in what they add:

- ``none`` (:class:`NominalPlanner`): the nominal step, nothing else;
- ``heuristic`` (:class:`HeuristicPlanner`): the nominal step, and the swing-foot
  landing shift of eq. (17) during every swing;
- ``mpc`` (:class:`MpcPlanner`): the MPC of eq. (15)-(16) corrects the nominal step,
  and eq. (17) shifts the landing;
- ``mpc-timing`` (:class:`TimingMpcPlanner`): the same, solved for a few candidate
  durations of the next step, choosing its length and timing together inside the
  primitives' feasible (k, T) region; eq. (17) bounded by that region (backward landings).

:func:`make_planner` builds one by name; :data:`PLANNERS` lists the names.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from crunner_gym.planning.mpc import FootstepMpc, PlannerConfig, StepPlan, StepTiming
from crunner_gym.primitives.grid import FeasibleRegion
from crunner_gym.robot.params import GRAVITY_M_S2, Foot


@dataclass(frozen=True)
class Touchdown:
    """What a planner is told at a touchdown (world x [m], velocities [m/s]).

    ``measured``: the robot's CoM state, its height above the landed sole, the old stance
    sole and the landed sole. ``reference``: the same quantities as the pattern generator
    planned them (its CoM, its anchor of the stance foot, the anchor plus the step length).
    """

    com_x_m: float
    com_vx_mps: float
    com_height_m: float
    stance_x_m: float
    landed_x_m: float
    ref_com_x_m: float
    ref_com_vx_mps: float
    ref_com_height_m: float
    ref_stance_x_m: float
    ref_landed_x_m: float
    target_speed_mps: float
    nominal_step_m: float        # the nominal next step task k [m] (at the nominal duration)
    dsp_s: float | None = None   # the double support that began at this touchdown [s] (None: the planner's)


@dataclass(frozen=True)
class StepTask:
    """A planner's decision for the next step: its length [m] and single support [s] (None: nominal)."""

    k_m: float
    ssp_s: float | None = None


class StepPlanner(ABC):
    """One planner: :meth:`next_step` at every touchdown; eq. (17) on when ``adjusts_landing``."""

    name: str
    adjusts_landing: bool
    replans_at_liftoff = False      # decides the next step again at its lift-off (the walker asks)

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the episode: solve times [s], failures, the last plan."""
        self.times_s: list[float] = []
        self.failures = 0
        self.plan: StepPlan | None = None

    @abstractmethod
    def next_step(self, touchdown: Touchdown) -> float:
        """The step task k [m] of the next step."""

    def next_task(self, touchdown: Touchdown) -> StepTask:
        """The next step's length and timing (fixed-timing planners: :meth:`next_step`, nominal timing)."""
        return StepTask(self.next_step(touchdown))

    def landing_bounds_m(self, k_m: float, ssp_s: float, max_m: float) -> tuple[float, float]:
        """Eq. (17)'s bounds [m] on the landing shift of a step of length ``k_m`` and single
        support ``ssp_s``: +-``max_m`` (the walking configuration's)."""
        return -max_m, max_m


class NominalPlanner(StepPlanner):
    """``none``: the nominal step; no landing shift."""

    name, adjusts_landing = "none", False

    def next_step(self, touchdown: Touchdown) -> float:
        return touchdown.nominal_step_m


class HeuristicPlanner(StepPlanner):
    """``heuristic``: the nominal step, the landing shifted by eq. (17)."""

    name, adjusts_landing = "heuristic", True

    def next_step(self, touchdown: Touchdown) -> float:
        return touchdown.nominal_step_m


class MpcPlanner(StepPlanner):
    """``mpc``: the nominal step corrected by the MPC of eq. (15)-(16); eq. (17) on.

    The point-mass MPC and the multi-body primitives disagree on the nominal gait (in
    steady walking at 0.175 m/s the CoM is slowest at touchdown, which the point mass reads
    as a need for shorter steps: ~0.115 m instead of the primitives' 0.14 m). So the MPC
    is solved twice, from the measured state and from the reference's (CoM state and
    footholds the pattern generator planned), and its difference is the correction:
    k = k_nominal + k_MPC(measured) - k_MPC(reference). Without a disturbance the robot
    walks its primitives; a disturbance moves the next foothold as the MPC says. If either
    solve fails, the nominal step stands and the failure is counted."""

    name, adjusts_landing = "mpc", True

    def __init__(self, mpc: FootstepMpc):
        self.mpc = mpc
        super().__init__()

    def next_step(self, td: Touchdown) -> float:
        measured = self.mpc.plan(td.com_x_m, td.com_vx_mps, td.com_height_m, td.stance_x_m, td.landed_x_m,
                                 td.target_speed_mps, warm_start=self.plan)
        reference = self.mpc.plan(td.ref_com_x_m, td.ref_com_vx_mps, td.ref_com_height_m, td.ref_stance_x_m,
                                  td.ref_landed_x_m, td.target_speed_mps, warm_start=self.plan)
        self.times_s.append(measured.solve_time_s + reference.solve_time_s)
        self.plan = measured
        if measured.success and reference.success:
            return td.nominal_step_m + measured.step_length_m - reference.step_length_m
        self.failures += 1
        return td.nominal_step_m


class TimingMpcPlanner(StepPlanner):
    """``mpc-timing``: the next step's length and duration together.

    For every candidate single support ssp_c (``planner.timing.candidates_ssp_s`` taken onto the
    primitives' walkable durations, :meth:`~crunner_gym.primitives.grid.FeasibleRegion.quantize`,
    so a 1-D library leaves only its own), with T_c = ssp_c (1 + dsp ratio), the MPC of eq.
    (15)-(16) on that timing (:class:`~crunner_gym.planning.mpc.StepTiming`: the double support
    in progress, the next step of ssp_c, the later steps at the nominal timing; the CoP of the
    double support in progress anywhere between both feet with ``timing.first_dsp_hull``) is
    solved from the reference's and the measured state, as :class:`MpcPlanner` does, the next
    step held inside the feasible range [k_lo(ssp_c), k_hi(ssp_c)] and the later ones inside the
    nominal duration's:

        k_c = clip(k_nom T_c / T_nom + k_MPC,c(measured) - k_MPC,c(reference), k_lo, k_hi),
        J_c = Gamma_c(measured) - Gamma_c(reference) + w ((T_c - T_nom) / T_nom)^2,

    Gamma the eq. (15) cost at the solution (with the regularization, in its own units), w
    ``timing.timing_weight``; the candidate of least J_c is kept (undisturbed,
    the Gamma difference vanishes and the nominal timing wins). Candidates whose solve fails are
    dropped; with none left the QPs are solved again with ``timing.recovery_cop_fraction`` of
    the foot (the planning margin given up), and with none left then the step is
    :meth:`capture_step`'s, counted as a failure.

    It decides at the touchdown and again at the lift-off that begins the step
    (``replans_at_liftoff``: the walker asks, with a double support of
    :data:`crunner_gym.gait.walker.LIFTOFF_DSP_S`), so a push in the double support is answered by
    the step it precedes, not one step later.
    Eq. (17)'s shift is bounded by ``timing.landing_max_m`` and by the step's feasible range, so
    a pushed robot may land up to k_lo (behind the stance foot) or k_hi."""

    name, adjusts_landing, replans_at_liftoff = "mpc-timing", True, True

    def __init__(self, config: PlannerConfig, mass_kg: float, foot: Foot, region: FeasibleRegion):
        self.config, self.mass_kg, self.foot, self.region = config, float(mass_kg), foot, region
        self.candidates_ssp_s = tuple(sorted({region.quantize(c)
                                              for c in (*config.timing.candidates_ssp_s, region.nominal_ssp_s)}))
        self._mpcs: OrderedDict = OrderedDict()
        super().__init__()

    def reset(self) -> None:
        super().reset()
        self.chosen_ssp_s: list[float] = []

    def mpc(self, first_dsp_s: float, ssp_s: float, recovery: bool = False) -> FootstepMpc:
        """The MPC of this timing (built once, kept for the 32 latest timings); ``recovery``: with
        ``timing.recovery_cop_fraction`` of the foot instead of the planning margin."""
        key = (round(first_dsp_s, 6), round(ssp_s, 6), recovery)
        hit = self._mpcs.get(key)
        if hit is None:
            config = self.config if not recovery else dataclasses.replace(
                self.config, contact=dataclasses.replace(self.config.contact,
                                                         cop_fraction=self.config.timing.recovery_cop_fraction))
            hit = FootstepMpc(config, self.mass_kg, self.foot,
                              StepTiming(first_dsp_s, ssp_s, ssp_s * self.region.dsp_ratio, self.region.nominal_ssp_s,
                                         self.region.nominal_ssp_s * self.region.dsp_ratio),
                              self.config.timing.first_dsp_hull)
            self._mpcs[key] = hit
            if len(self._mpcs) > 32:
                self._mpcs.popitem(last=False)
        self._mpcs.move_to_end(key)
        return hit

    def next_step(self, td: Touchdown) -> float:
        return self.next_task(td).k_m

    def next_task(self, td: Touchdown) -> StepTask:
        best, elapsed = self._cheapest(td, recovery=False)
        if best is None:        # no candidate feasible at the planning margins: the whole foot
            best, more = self._cheapest(td, recovery=True)
            elapsed += more
        self.times_s.append(elapsed)
        if best is None:
            self.failures += 1
            task = self.capture_step(td)
        else:
            self.plan, task = best[2], best[1]
        self.chosen_ssp_s.append(task.ssp_s)
        return task

    def _first_dsp_s(self, td: Touchdown) -> float:
        """The double support ahead at this decision [s] (not told: the nominal step's)."""
        return td.dsp_s if td.dsp_s is not None else self.region.nominal_ssp_s * self.region.dsp_ratio

    def _cheapest(self, td: Touchdown, recovery: bool) -> tuple[tuple | None, float]:
        """The candidate of least J_c (score, task, plan), or None; and the solve time [s]."""
        region, w = self.region, self.config.timing.timing_weight
        first_dsp = self._first_dsp_s(td)
        T_nom = region.duration_s(region.nominal_ssp_s)
        later_lo, later_hi = region.k_range(region.nominal_ssp_s)
        elapsed, best = 0.0, None
        for ssp in (region.nominal_ssp_s, *[c for c in self.candidates_ssp_s if c != region.nominal_ssp_s]):
            mpc = self.mpc(first_dsp, ssp, recovery)
            T = region.duration_s(ssp)
            lo, hi = region.k_range(ssp)
            k_nom = td.nominal_step_m * T / T_nom
            ref = mpc.plan(td.ref_com_x_m, td.ref_com_vx_mps, td.ref_com_height_m, td.ref_stance_x_m,
                           td.ref_landed_x_m, td.target_speed_mps)
            elapsed += ref.solve_time_s
            if not ref.success:
                continue
            offset = k_nom - ref.step_length_m
            meas = mpc.plan(td.com_x_m, td.com_vx_mps, td.com_height_m, td.stance_x_m, td.landed_x_m,
                            td.target_speed_mps, next_step_bounds_m=(lo - offset, hi - offset),
                            later_step_bounds_m=(later_lo - offset, later_hi - offset))
            elapsed += meas.solve_time_s
            if not meas.success:
                continue
            score = meas.cost - ref.cost + w * ((T - T_nom) / T_nom) ** 2
            if best is None or score < best[0]:
                best = (score, StepTask(float(np.clip(k_nom + meas.step_length_m - ref.step_length_m, lo, hi)), ssp),
                        meas)
        return best, elapsed

    def capture_step(self, td: Touchdown) -> StepTask:
        """The step when no candidate's QP is feasible, not even with the whole foot: towards the
        instantaneous capture point of the linear inverted pendulum (Koolen et al. 2012),
        xi = x + x-dot / omega, omega = sqrt(g / z), relative to the landed foot. With the CoP
        held at the foot's edge r on xi's side (xi itself while it lies on the foot), xi at the
        next touchdown t_c = d_0 + ssp_c is r + (xi - r) e^(omega t_c); the step of each candidate
        is that, clipped into its feasible range, and the candidate that misses it by the least
        is kept (ties: the nearest to the nominal timing)."""
        region = self.region
        omega = float(np.sqrt(GRAVITY_M_S2 / td.com_height_m))
        xi = td.com_x_m + td.com_vx_mps / omega - td.landed_x_m
        r = float(np.clip(xi, *self.foot.cop_range_m))
        first_dsp = self._first_dsp_s(td)
        best = None
        for ssp in self.candidates_ssp_s:
            want = r + (xi - r) * np.exp(omega * (first_dsp + ssp))
            k = float(np.clip(want, *region.k_range(ssp)))
            key = (abs(want - k), abs(ssp - region.nominal_ssp_s))
            if best is None or key < best[0]:
                best = (key, StepTask(k, ssp))
        return best[1]

    def landing_bounds_m(self, k_m: float, ssp_s: float, max_m: float) -> tuple[float, float]:
        """Eq. (17) extended: +-``timing.landing_max_m``, and the landed step k + shift inside the
        feasible range [k_lo, k_hi] at this single support."""
        m = self.config.timing.landing_max_m
        lo, hi = self.region.k_range(ssp_s)
        return max(-m, min(lo - k_m, 0.0)), min(m, max(hi - k_m, 0.0))


PLANNERS = ("mpc", "heuristic", "none", "mpc-timing")


def make_planner(name: str, config: PlannerConfig, mass_kg: float, foot: Foot,
                 region: FeasibleRegion | None = None) -> StepPlanner:
    """The planner called ``name`` (one of :data:`PLANNERS`); ``config``, the robot's mass [kg]
    and feet serve the MPC; ``region``: the primitives' feasible (k, ssp) region
    (:func:`crunner_gym.primitives.grid.feasible_region`), which ``mpc-timing`` needs."""
    if name == "mpc-timing":
        if region is None:
            raise ValueError("the mpc-timing planner needs the primitives' feasible region (a library source)")
        return TimingMpcPlanner(config, mass_kg, foot, region)
    if name == "mpc":
        return MpcPlanner(FootstepMpc(config, mass_kg, foot))
    simple = {"heuristic": HeuristicPlanner, "none": NominalPlanner}
    if name not in simple:
        raise ValueError(f"unknown step planner {name!r}; choose one of {PLANNERS}")
    return simple[name]()
