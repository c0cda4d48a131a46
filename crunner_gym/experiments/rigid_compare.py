"""`crunner rigid-compare`: SEA-optimal versus rigid-optimal primitives on the SEA robot (issue item 6).

The paper (sec. I, VIII) found that trajectories optimised for an equivalent
rigid robot (tau_m = tau + B ddq, the motor inertia on the link) cannot walk
the SEA robot faster than about 0.1 m/s. This replays both libraries on the
simulated SEA robot through the walking controller (pattern generator,
balancer, SEA cascade; no step planner unless asked), one constant step length
at a time, from the primitive's lift-off state with the springs preloaded to
the planned link torque (theta = q + K^-1 tau), and reports which speeds each
library walks without falling.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sea-library", default=None, help="SEA library (default: the shipped one)")
    parser.add_argument("--rigid-library", default=None,
                        help="rigid library (default: the shipped optimization/data/primitives_rigid.npz, made by "
                             "`crunner optimize --rigid --spacing 0.05 --one-way --refine-breaks 0 --output ...`)")
    parser.add_argument("--duration", type=float, default=6.0, help="walking time per run [s]")
    parser.add_argument("--planner", choices=("none", "heuristic"), default="none",
                        help="none: pure replay through the balancer; heuristic: with eq. (17)")


def _walk(lib, k: float, duration_s: float, planner: str) -> dict:
    from crunner_gym.primitives.source import LibraryEntries
    from crunner_gym.rollout import Rollout
    from crunner_gym.system import WalkingSystem

    source = LibraryEntries(lib)
    prim = source(k)
    hold_k = {"step_planner": planner, "start_step_length_m": prim.step_length_m,
              "target_speed_mps": prim.step_length_m / prim.duration_s, "max_step_change_m": 1e-9}
    system = WalkingSystem(walking=hold_k, robot=lib.robot_params, source=source)
    sim = system.sim
    rollout = Rollout.of(system)
    rollout.reset()       # the springs preloaded to the planned link torque, also for rigid primitives
    x0 = sim.base_pose()[0]
    rollout.run(max_ticks=int(round(duration_s / sim.params.simulation.timestep_s)))
    t = sim.time
    return {"step_length_m": prim.step_length_m, "planned_speed_m_s": prim.step_length_m / prim.duration_s,
            "walked": not rollout.fell, "fell_at_s": t if rollout.fell else None,
            "mean_speed_m_s": float((sim.base_pose()[0] - x0) / t) if t > 0 else 0.0,
            "limit_ticks": sim.limit_counts.as_dict()}


def run(args: argparse.Namespace) -> dict:
    from tqdm import tqdm

    from crunner_gym.primitives.library import DEFAULT_LIBRARY, PrimitiveLibrary

    out = {}
    rigid = args.rigid_library or DEFAULT_LIBRARY.parent / "primitives_rigid.npz"
    for name, path in (("sea", args.sea_library or DEFAULT_LIBRARY), ("rigid", rigid)):
        lib = PrimitiveLibrary(path)
        runs = [_walk(lib, float(k), args.duration, args.planner)
                for k in tqdm(lib.step_lengths, desc=f"{name} primitives", unit="step length")]
        ok = [r["planned_speed_m_s"] for r in runs if r["walked"]]
        out[name] = {"library": str(path), "actuation": lib.ocp_config.actuation, "runs": runs,
                     "fastest_walked_m_s": max(ok) if ok else None}
    return out
