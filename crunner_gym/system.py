"""The walking system, built from configuration in one place (paper Fig. 2).

:class:`WalkingSystem` holds the simulated robot, the primitive source (library entries
through a generator: interpolation by default, or a learned one), the step planner, the
controller configuration and the :class:`~crunner_gym.gait.walker.Walker` that ties them
together. Every configuration comes from ``configs/*.yaml`` unless given; a given one is
either a whole config object or a nested mapping of the fields to change
(:func:`crunner_gym.config.with_overrides`). The simulated robot must be the one the
library's primitives were optimized for (:meth:`PrimitiveLibrary.check_robot`), and the
target speed one the library walks (:attr:`WalkingSystem.speed_range_mps`); a randomized
variant of the robot is made by :meth:`WalkingSystem.rebuild`, a fresh controller on the same
robot by :meth:`WalkingSystem.new_walker`.

Run it with :class:`crunner_gym.rollout.Rollout`.
"""

from __future__ import annotations

from pathlib import Path
from crunner_gym.config import ConfigError, with_overrides
from crunner_gym.control.params import ControllerConfig, load_controller
from crunner_gym.gait.walker import Walker, WalkingConfig, load_walking
from crunner_gym.planning.mpc import PlannerConfig, load_planner_config
from crunner_gym.planning.planners import StepPlanner, make_planner
from crunner_gym.paths import PRIMITIVE_LIBRARY
from crunner_gym.primitives.generators import Generator
from crunner_gym.primitives.grid import LibraryGrid, feasible_region
from crunner_gym.primitives.library import PrimitiveLibrary
from crunner_gym.primitives.protocol import PrimitiveFor
from crunner_gym.primitives.source import PrimitiveSource
from crunner_gym.profiles import load_profile
from crunner_gym.robot.params import RobotParams, load_robot
from crunner_gym.robot.realism import Realism, resolve_realism
from crunner_gym.robot.sim import CRunnerSim
from crunner_gym.terrain import Seesaw


class WalkingSystem:
    """Robot, primitives, planner and controller of one walking robot."""

    def __init__(self, walking: WalkingConfig | dict | None = None, controller: ControllerConfig | dict | None = None,
                 planner: PlannerConfig | dict | None = None, robot: RobotParams | None = None,
                 library: PrimitiveLibrary | LibraryGrid | str | Path | None = None,
                 generator: Generator | str | Path | None = None,
                 terrain: Seesaw | None = None, source: PrimitiveFor | None = None,
                 realism: Realism | str | dict | None = None, realism_seed: int = 0, profile: str | None = None):
        """``walking``, ``controller``, ``planner``: configurations (objects, or mappings of the
        fields to change in ``configs/walking.yaml``, ``controller.yaml``, ``planner.yaml``);
        ``robot``: the simulated robot (default ``configs/robot.yaml``), checked against the
        library's; ``library``: a library or its file (default the shipped one), or a 2-D library
        over step durations (a :class:`~crunner_gym.primitives.grid.LibraryGrid` or its folder of
        ``ssp_*.npz``), served by a :class:`~crunner_gym.primitives.source.PrimitiveSource`; ``generator``:
        a learned generator or its folder (default: interpolation between the library's
        entries), over k for a library of one duration, over (k, ssp) (or any ``predict(k_m, ssp_s)``)
        for a 2-D library (default the grid's interpolation); ``source``: any step length -> primitive callable instead of library and
        generator (e.g. a test's stand-in); ``terrain``: unmodelled terrain (the see-saw);
        ``realism``: the plant's and the sensors' non-idealities (a profile of
        ``configs/realism.yaml``, a mapping of the fields to change from the ideal robot, or a
        :class:`~crunner_gym.robot.realism.Realism`; default ideal), their noise seeded by
        ``realism_seed``; ``profile``: a named configuration of ``configs/profiles.yaml``
        (:mod:`crunner_gym.profiles`; None: ``default``, the files as they are) beneath the
        ``walking`` and ``controller`` changes (a whole config object replaces it)."""
        self.profile = load_profile(profile)
        self.walking = with_overrides(load_walking(), self.profile.overrides("walking", walking), "walking")
        self.controller = with_overrides(load_controller(), self.profile.overrides("controller", controller),
                                         "controller")
        self.planner_config = with_overrides(load_planner_config(), planner, "planner")
        if source is not None and (library is not None or generator is not None):
            raise ValueError("give either a primitive source or a library/generator, not both")
        self.library = None
        if source is None:
            source = PrimitiveSource(PRIMITIVE_LIBRARY if library is None else library, generator)
            self.library = source.library
        self.source = source
        self.terrain = terrain
        self.realism = resolve_realism(realism)
        self.realism_seed = realism_seed
        self.nominal_robot = robot if robot is not None else load_robot()
        if self.library is not None:
            self.library.check_robot(self.nominal_robot)
            self._check_speed()
        self.rebuild(self.nominal_robot)

    @property
    def speed_range_mps(self) -> tuple[float, float] | None:
        """The target speeds the library walks [m/s]: its step lengths over its (nominal) step
        duration; None for a given primitive source (no library)."""
        if self.library is None:
            return None
        k_lo, k_hi = self.source.k_range
        T = self.library.par.duration_s
        return k_lo / T, k_hi / T

    def _check_speed(self) -> None:
        """``walking.target_speed_mps`` inside :attr:`speed_range_mps`, else a ConfigError (a
        ValueError) naming the key and the range."""
        lo, hi = self.speed_range_mps
        v = self.walking.target_speed_mps
        if not lo <= v <= hi:
            k_lo, k_hi = self.source.k_range
            raise ConfigError(f"walking.target_speed_mps must lie in [{lo:.6g}, {hi:.6g}] m/s (the library's step "
                              f"lengths {k_lo:.6g} - {k_hi:.6g} m over the step duration "
                              f"{self.library.par.duration_s:.6g} s), got {v}")

    def rebuild(self, robot: RobotParams) -> None:
        """(Re)build the plant and everything derived from it (controller model, gains, planner,
        walker) for ``robot``, e.g. a randomized variant of the nominal one; the primitives stay."""
        self.sim = CRunnerSim(robot, self.terrain.xml() if self.terrain is not None else "", self.realism,
                              self.realism_seed)
        self.planner: StepPlanner = make_planner(self.walking.step_planner, self.planner_config,
                                                 self.sim.total_mass_kg, robot.foot, feasible_region(self.source))
        self.new_walker()

    def new_walker(self) -> Walker:
        """A fresh walker (controller state, planner warm start and all) on the current plant and
        planner; it replaces :attr:`walker` and is returned."""
        self.walker = Walker(self.sim, self.source, self.walking, self.controller, self.planner)
        return self.walker
