"""``crunner push-trace``: one push-recovery trial of the benchmark, drawn for a controls engineer.

Runs the trial of :func:`~crunner_gym.benchmark.push_trial` that ``crunner push-eval`` runs for
``--controller`` (a planner: none, heuristic, mpc, mpc-timing), ``--impulse`` [N s] (+ forward),
``--phase`` and ``--trial`` (with the protocol's ``--duration``, ``--speed``, ``--library``,
``--timing-library``, ``--realism``, ``--profile``, ``--controller-set``, ``--walking-set``),
records every tick and draws, headless, into ``--out``
(``push_trace.png``), from a second before the push to the trial's end:

1. CoM x and capture point x (x + v / omega, omega = sqrt(g / z_CoM)) against the feet's sole
   points and the measured CoP (while a foot carries more than :data:`COP_LOAD_MIN_N`), the planned
   landings (the pattern's anchor plus the step length, at each touchdown), the landed soles, and
   the ticks at which the double support was held (the pattern's clock slowed:
   :class:`~crunner_gym.gait.walker.Hold`) shaded;
2. the normal force per foot [N];
3. the trunk (base) pitch [rad] and the actuator-limit ticks (markers);

every panel with the push's window shaded and the first failure cause (or, recovered, the first
cause seen) marked at its onset. Prints ``recovered``, ``cause``, ``causes`` {cause: onset [s after
the push]}, ``push_s``, ``end_s``, ``held_s`` (the simulated time the pattern's clock stood
still in the trial [s]) and ``plot``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from crunner_gym.benchmark import PLANNER_CONTROLLERS, PushProtocol, push_trial, trial_env
from crunner_gym.errors import InputError
from crunner_gym.experiments.push_eval import add_override_arguments, overrides_from_args
from crunner_gym.robot.params import GRAVITY_M_S2
from crunner_gym.robot.realism import load_realism

DEFAULTS = PushProtocol()
COP_LOAD_MIN_N = 20.0       # the CoP of a foot is drawn while it carries more than this [N]
BEFORE_PUSH_S = 1.0         # the figure starts this long before the push [s]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", default="mpc", help=f"the planner: {', '.join(PLANNER_CONTROLLERS)}")
    p.add_argument("--impulse", type=float, default=20.0, help="push impulse [N s] (+ forward)")
    p.add_argument("--phase", type=float, default=0.25, help="gait phase of the push in [0, 1)")
    p.add_argument("--trial", type=int, default=0,
                   help="trial index: pushes during step 5 + trial, reset with seed trial (as push-eval)")
    p.add_argument("--duration", type=float, default=DEFAULTS.duration_s, help="push duration [s]")
    p.add_argument("--speed", type=float, default=DEFAULTS.speed_mps, help="target speed [m/s]")
    p.add_argument("--library", default=None, help="primitive library file (None: the shipped one)")
    p.add_argument("--timing-library", default=None, help="2-D library folder of mpc-timing (None: the shipped one)")
    p.add_argument("--realism", default=DEFAULTS.realism, help="non-idealities: a profile of configs/realism.yaml")
    add_override_arguments(p)
    p.add_argument("--out", default="out/push_trace", help="folder for push_trace.png")


class _Trace:
    """Observer: per tick the channels the figure draws."""

    def __init__(self, task):
        self.task = task
        self.rows: dict[str, list] = {k: [] for k in ("t", "com", "cp", "feet", "cop", "fz", "pitch", "limits",
                                                                   "held")}
        self.planned: list[tuple[float, float]] = []       # (t [s], planned landing x [m]) at touchdowns
        self.landed: list[tuple[float, float]] = []        # (t [s], landed sole x [m])

    def __call__(self, info) -> None:
        sim, walker = self.task.sim, self.task.walker
        t = sim.time
        com, v = sim.com(), sim.com_velocity()
        feet = [sim.foot_pose(s)[0] for s in (0, 1)]
        W = sim.foot_wrenches()
        cop = [f + (-w[2] / w[1]) if w[1] > COP_LOAD_MIN_N else np.nan for f, w in zip(feet, W)]
        c = sim.limit_counts
        r = self.rows
        for key, value in (("t", t), ("com", com[0]), ("cp", com[0] + v[0] / np.sqrt(GRAVITY_M_S2 / com[1])),
                           ("feet", feet), ("cop", cop), ("fz", W[:, 1].copy()), ("pitch", sim.base_pose()[2]),
                           ("limits", c.motor_torque + c.motor_speed + c.link_torque), ("held", walker.held_s)):
            r[key].append(value)
        if info.touchdown:
            swing = 1 - info.gait.stance
            self.planned.append((t, walker.pattern.anchor_x_m + walker.pattern.current_k + info.swing_offset_m))
            self.landed.append((t, feet[swing]))

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=float) for k, v in self.rows.items()}


def run(args: argparse.Namespace) -> dict:
    if args.controller not in PLANNER_CONTROLLERS:
        raise InputError(f"--controller must be one of {', '.join(PLANNER_CONTROLLERS)}, got {args.controller!r}")
    if not math.isfinite(args.impulse):
        raise InputError(f"--impulse must be finite, got {args.impulse}")
    if args.trial < 0:
        raise InputError(f"--trial must be >= 0, got {args.trial}")
    # the protocol checks the options as push-eval's (phase, duration, speed, libraries, realism)
    protocol = PushProtocol(phases=[args.phase], trials=args.trial + 1, duration_s=args.duration,
                            speed_mps=args.speed, library=args.library, timing_library=args.timing_library,
                            realism=args.realism, **overrides_from_args(args))
    load_realism(protocol.realism)
    env_id, kwargs = trial_env(args.controller, protocol)
    traces: list[_Trace] = []

    def record(task) -> _Trace:
        traces.append(_Trace(task))
        return traces[-1]

    result = push_trial(env_id, kwargs, args.impulse, protocol.phases[0], args.trial, protocol.duration_s,
                        observers=[record])
    result["held_s"] = float(traces[0].rows["held"][-1]) if traces[0].rows["held"] else 0.0
    title = f"{args.controller}, {args.impulse:+g} N s at phase {protocol.phases[0]:g}, trial {args.trial}"
    result["plot"] = _plot(traces[0], result, protocol.duration_s, title, Path(args.out))
    return {"controller": args.controller, "impulse_Ns": args.impulse, "phase": protocol.phases[0],
            "trial": args.trial, "env_id": env_id, **result}


def _plot(trace: _Trace, result: dict, duration_s: float, title: str, out: Path) -> str:
    """The three panels of the module docstring into ``out``/push_trace.png."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = trace.arrays()
    t0 = result["push_s"]
    keep = a["t"] >= t0 - BEFORE_PUSH_S
    t = a["t"][keep]
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    ax = axes[0]
    ax.plot(t, a["com"][keep], "k", label="CoM x")
    ax.plot(t, a["cp"][keep], "k--", label="capture point x")
    for side, name in ((0, "right"), (1, "left")):
        ax.plot(t, a["feet"][keep, side], color=f"C{side}", lw=1, label=f"{name} sole point x")
        ax.plot(t, a["cop"][keep, side], color=f"C{side}", ls=":", lw=1.5, label=f"{name} CoP x")
    for points, marker, name in ((trace.planned, "x", "planned landing"), (trace.landed, "o", "landed sole")):
        shown = [(tt, x) for tt, x in points if tt >= t0 - BEFORE_PUSH_S]
        if shown:
            ax.plot(*zip(*shown), marker, ls="none", color="C3", mfc="none", label=name)
    held = np.diff(a["held"][keep], prepend=a["held"][keep][:1]) > 0
    if held.any():
        ax.fill_between(t, 0.0, 1.0, where=held, transform=ax.get_xaxis_transform(), color="C9", alpha=0.25,
                        lw=0, label="double support held")
    ax.set_ylabel("x [m]")
    ax.legend(loc="upper left", fontsize=7, ncol=2)
    axes[1].plot(t, a["fz"][keep, 0], color="C0", label="right f_z")
    axes[1].plot(t, a["fz"][keep, 1], color="C1", label="left f_z")
    axes[1].set_ylabel("normal force [N]")
    axes[1].legend(loc="upper left", fontsize=7)
    axes[2].plot(t, a["pitch"][keep], "k", label="trunk pitch")
    hits = np.flatnonzero(np.diff(a["limits"][keep], prepend=a["limits"][keep][:1]) > 0)
    if hits.size:
        axes[2].plot(t[hits], a["pitch"][keep][hits], "r|", ms=10, label="actuator limit tick")
    axes[2].set_ylabel("pitch [rad]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend(loc="upper left", fontsize=7)
    causes = result["causes"]
    mark = result["cause"] or (min(causes, key=causes.get) if causes else None)
    for ax in axes:
        ax.axvspan(t0, t0 + duration_s, color="0.85", zorder=0)
        if mark is not None:
            ax.axvline(t0 + causes.get(mark, result["end_s"] - t0), color="r", lw=1)
    if mark is not None:
        axes[0].annotate(("first cause: " if result["cause"] else "first seen: ") + mark,
                         (t0 + causes.get(mark, 0.0), 1.0), xycoords=("data", "axes fraction"), color="r",
                         ha="left", va="bottom", fontsize=8)
    fig.suptitle(f"{title}: {'recovered' if result['recovered'] else 'fell'}")
    out.mkdir(parents=True, exist_ok=True)
    path = out / "push_trace.png"
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return str(path)
