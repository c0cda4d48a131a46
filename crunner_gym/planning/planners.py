"""Step planners behind one interface: at each touchdown, the next step task k [m].

Every planner starts from the nominal step the walking configuration asks for
(the target speed times the step duration, approached by at most
``max_step_change_m`` per step); they differ in what they add:

- ``none`` (:class:`NominalPlanner`): the nominal step, nothing else;
- ``heuristic`` (:class:`HeuristicPlanner`): the nominal step, and the swing-foot
  landing shift of eq. (17) during every swing;
- ``mpc`` (:class:`MpcPlanner`): the MPC of eq. (15)-(16) corrects the nominal step,
  and eq. (17) shifts the landing.

:func:`make_planner` builds one by name; :data:`PLANNERS` lists the names.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

from crunner_gym.planning.mpc import FootstepMpc, PlannerConfig, StepPlan
from crunner_gym.robot.params import Foot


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
    nominal_step_m: float        # the nominal next step task k [m]


class StepPlanner(ABC):
    """One planner: :meth:`next_step` at every touchdown; eq. (17) on when ``adjusts_landing``."""

    name: str
    adjusts_landing: bool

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


PLANNERS = ("mpc", "heuristic", "none")


def make_planner(name: str, config: PlannerConfig, mass_kg: float, foot: Foot) -> StepPlanner:
    """The planner called ``name`` (one of :data:`PLANNERS`); ``config``, the robot's mass [kg]
    and feet serve the MPC."""
    if name == "mpc":
        return MpcPlanner(FootstepMpc(config, mass_kg, foot))
    simple = {"heuristic": HeuristicPlanner, "none": NominalPlanner}
    if name not in simple:
        raise ValueError(f"unknown step planner {name!r}; choose one of {PLANNERS}")
    return simple[name]()
