"""The one closed loop: a controller and the simulated robot, run tick by tick.

Per tick (1 kHz): the scheduled pushes act on the trunk (:mod:`crunner_gym.pushes`), the
controller computes the motor torques (the walker of a
:class:`~crunner_gym.system.WalkingSystem`, :meth:`~crunner_gym.gait.walker.Walker.tick`,
or any object with ``reset()`` and ``tick()`` giving ``tau_m`` and ``qp_feasible``), the
plant steps, the fall criterion of ``configs/walking.yaml`` (``fall``) is checked, and the
observers see the tick. The Gymnasium envs and every command (walk, see-saw,
rigid-compare, stand, push-eval, ...) run through it. :meth:`Rollout.advance` runs the ticks
between events compiled (:mod:`crunner_gym.fast.loop`) for the walker, with the same states.

:class:`Recorder` is an observer that keeps named channels per tick (:data:`CHANNELS`);
:class:`Progress` one that shows the simulated time on a progress bar.
"""

from __future__ import annotations

import math
import sys
from typing import Any, Callable, Iterable, Protocol, Sequence

import numpy as np
from tqdm import tqdm

from crunner_gym.errors import NotResetError
from crunner_gym.fast import loop
from crunner_gym.gait.walker import Fall, TickInfo
from crunner_gym.metrics import EnergyMeter
from crunner_gym.pushes import Push, PushSchedule
from crunner_gym.robot.sim import CRunnerSim
from crunner_gym.system import WalkingSystem

Observer = Callable[[Any], None]


class Controller(Protocol):
    """What the loop drives: ``reset()`` puts the robot in its start state, ``tick()`` returns
    an object with the motor torque command ``tau_m`` (6,) [N m] and ``qp_feasible``."""

    def reset(self) -> None: ...

    def tick(self) -> Any: ...


class Rollout:
    """Pushes, controller, plant and fall check; :meth:`run` ticks until a stop."""

    def __init__(self, sim: CRunnerSim, controller: Controller, fall: Fall):
        self.sim, self.controller, self.fall = sim, controller, fall
        self._dt = float(sim.model.opt.timestep)
        self.pushes = PushSchedule(sim.trunk_body)
        self.fell = False
        self.effort_Nm2s = 0.0      # int tau_m' tau_m dt since the reset (eq. (5)) [N^2 m^2 s]
        self.qp_infeasible_ticks = 0
        self._infeasible_run = False     # QP fallbacks in a row: the ticks run in Python until a feasible one
        self.started = False        # reset() has set the controller's start state

    @classmethod
    def of(cls, system: WalkingSystem) -> "Rollout":
        """The loop of a walking system (its walker, its fall criterion)."""
        return cls(system.sim, system.walker, system.walking.fall)

    def reset(self, pushes: Iterable[Push] = ()) -> None:
        """The controller's start state, with ``pushes`` scheduled."""
        self.controller.reset()
        self.pushes = PushSchedule(self.sim.trunk_body, list(pushes))
        self.fell = False
        self.effort_Nm2s = 0.0
        self.qp_infeasible_ticks = 0
        self._infeasible_run = False
        self.started = True

    def tick(self) -> Any:
        """One control tick; sets :attr:`fell`; returns the controller's tick info. Raises
        :class:`~crunner_gym.errors.NotResetError` before the first :meth:`reset`."""
        if not self.started:
            raise NotResetError("call Rollout.reset() before tick() or run(): it sets the controller's start state")
        d = self.sim.data
        self.pushes.apply(d, d.time)
        info = self.controller.tick()
        self._plant(info)
        return info

    def _plant(self, info: Any) -> None:
        """The tick's end: the plant steps with the controller's command, the effort and the QP
        fallbacks are counted, the fall checked."""
        sim = self.sim
        tau_m = info.tau_m
        sim.step(tau_m)
        self.effort_Nm2s += float(tau_m @ tau_m) * self._dt
        self.qp_infeasible_ticks += int(not info.qp_feasible)
        self.fell = sim.fallen(self.fall.base_height_min_m)

    def advance(self, max_ticks: int, until_s: float = math.inf) -> tuple[int, Any]:
        """Up to ``max_ticks`` (>= 1) ticks while the simulated time is below ``until_s`` [s] (at
        least one), ending after a fall and after a tick that ran in Python; returns (ticks run,
        the last tick's info). The ticks between events run compiled
        (:func:`crunner_gym.fast.loop.run`: the same states as :meth:`tick`'s, bit for bit) for
        a :class:`~crunner_gym.gait.walker.Walker` on a sim that steps compiled
        (:meth:`~crunner_gym.robot.sim.CRunnerSim.loop_views`); an event's tick (a touchdown, a
        new step, a contact change, a QP fallback, ...) and every tick of another controller run
        in Python, :meth:`tick`; so do the ticks of a run of QP fallbacks (a fall: each would end a
        compiled call) up to the first feasible one."""
        if not self.started:
            raise NotResetError("call Rollout.reset() before tick() or run(): it sets the controller's start state")
        sim, walker = self.sim, self.controller
        plant = sim.loop_views() if hasattr(walker, "loop_arguments") else None
        state = np.zeros(loop.S_SIZE)
        args = None if plant is None or not sim.time < until_s or self._infeasible_run else \
            walker.loop_arguments(state)
        if args is None:
            info = self.tick()
            self._infeasible_run = self._infeasible_run and not info.qp_feasible
            return 1, info
        state[loop.S_EFFORT], state[loop.S_PUSH] = self.effort_Nm2s, self.pushes.applied_N
        n, why = loop.run(max_ticks, until_s, state, *plant, self.fall.base_height_min_m, self._dt, *sim.loop_drive(),
                          *self.pushes.arrays(), *args)
        self.effort_Nm2s = float(state[loop.S_EFFORT])
        self.pushes.applied_N = float(state[loop.S_PUSH])
        sim.add_limit_ticks(int(state[loop.S_LIM_TORQUE]), int(state[loop.S_LIM_SPEED]), int(state[loop.S_LIM_LINK]))
        if why == loop.FALLBACK:
            info = walker.loop_fallback(state, args)
            self._plant(info)
            self._infeasible_run = n == 0      # fallbacks in a row (a fall): in Python until a feasible tick
            return n + 1, info
        info = walker.loop_returned(state, n, args)
        if why == loop.BAD_COMMAND:
            sim.step(args[loop.WALKER_ARGS.index("tau_m")])      # the drive's error for a command that is not finite
        if why == loop.FELL:
            self.fell = True
        elif why == loop.EVENT:
            return n + 1, self.tick()
        return n, info

    def run(self, max_ticks: int | None = None, until_s: float | None = None,
            stop: Callable[[], bool] | None = None, observers: Sequence[Observer] = ()) -> int:
        """Tick until a fall, ``max_ticks`` ticks, the simulated time ``until_s`` [s], or
        ``stop()``; after each tick that did not fall the observers see it, then ``stop()`` is
        asked. Returns the ticks run. Without observers and ``stop`` the ticks :meth:`advance`."""
        sim, n = self.sim, 0
        if not observers and stop is None:
            limit = math.inf if until_s is None else until_s
            while (max_ticks is None or n < max_ticks) and sim.time < limit:
                k, _ = self.advance(sys.maxsize if max_ticks is None else max_ticks - n, limit)
                n += k
                if self.fell:
                    break
            return n
        while (max_ticks is None or n < max_ticks) and (until_s is None or sim.time < until_s):
            info = self.tick()
            n += 1
            if self.fell:
                break
            for observe in observers:
                observe(info)
            if stop is not None and stop():
                break
        return n


# channel name -> what it records per tick (units in the name)
CHANNELS: dict[str, Callable[[WalkingSystem, EnergyMeter, TickInfo], object]] = {
    "t_s": lambda s, m, i: s.sim.time,
    "y_ref": lambda s, m, i: i.reference.y,                 # planned [x, z, pitch, q] [m, rad]
    "y": lambda s, m, i: s.sim.y(),                         # measured
    "tau_Nm": lambda s, m, i: s.sim.spring_torque(),        # link torque K (theta - q)
    "tau_m_Nm": lambda s, m, i: s.sim.motor_torque_applied.copy(),
    "com_m": lambda s, m, i: s.sim.com(),                   # [x, z]
    "com_ref_m": lambda s, m, i: s.walker.reference_com(i.reference)[0],
    "feet_x_m": lambda s, m, i: [s.sim.foot_pose(0)[0], s.sim.foot_pose(1)[0]],   # right, left soles
    "held_s": lambda s, m, i: s.walker.held_s,              # time the pattern's clock stood still (Hold)
    "power_W": lambda s, m, i: m.powers(s.sim.dq(), s.sim.spring_torque(), s.sim.dtheta(),
                                        s.sim.motor_torque_applied),   # link, mechanical, electric (metrics)
}


class Recorder:
    """An observer recording named channels (:data:`CHANNELS`) every tick."""

    def __init__(self, system: WalkingSystem, channels: Sequence[str] = tuple(CHANNELS)):
        unknown = sorted(set(channels) - set(CHANNELS))
        if unknown:
            raise ValueError(f"unknown channels {unknown}; choose from {sorted(CHANNELS)}")
        self.system, self.channels = system, tuple(channels)
        self._meter = EnergyMeter(system.sim.params.electrical, system.realism.power_electronics)
        self._rows: dict[str, list] = {c: [] for c in self.channels}

    def __call__(self, info: TickInfo) -> None:
        for c in self.channels:
            self._rows[c].append(CHANNELS[c](self.system, self._meter, info))

    def __len__(self) -> int:
        return len(self._rows[self.channels[0]]) if self.channels else 0

    def arrays(self) -> dict[str, np.ndarray]:
        """Channel name -> array (ticks, ...)."""
        return {c: np.asarray(v, dtype=float) for c, v in self._rows.items()}


class Progress:
    """An observer showing simulated time against a total on a progress bar (stderr)."""

    def __init__(self, sim: CRunnerSim, total_s: float, desc: str, every_s: float = 0.1):
        self.sim, self.every_s = sim, every_s
        self.bar = tqdm(total=round(total_s, 1), desc=desc, unit="sim s", leave=False,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")
        self._shown = 0.0

    def __call__(self, info) -> None:
        t = self.sim.time
        if t - self._shown >= self.every_s:
            self.bar.update(t - self._shown)
            self._shown = t

    def close(self) -> None:
        """Ends the bar at 100 %: at the total, or at the time run when the run stopped early."""
        t = self.sim.time
        self.bar.total = t
        self.bar.update(t - self._shown)
        self._shown = t
        self.bar.close()
