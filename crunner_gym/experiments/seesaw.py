"""``crunner seesaw``: experiment 2 of the paper (sec. VIII-B, Fig. 1), the unmodelled see-saw.

The controller plans for a flat floor; in front of the robot lies an obstacle
100 mm high that rises in two steps and tips over once crossed
(:class:`~crunner_gym.terrain.Seesaw`). Each seed places the obstacle
differently (its start uniform in [``--start-min``, ``--start-max``] m), so
the feet meet its edges at different gait phases. A trial counts as crossed
when the CoM is ``--beyond`` m past the plank's front end without a fall.
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=int, default=10, help="number of trials (seeds 0..N-1)")
    p.add_argument("--speed", type=float, default=None, help="target speed [m/s] (default: configs/walking.yaml)")
    p.add_argument("--planner", choices=("mpc", "heuristic", "none", "mpc-timing"), default=None,
                   help="step planner (default: configs/walking.yaml)")
    p.add_argument("--library", default=None, help="primitive library file or 2-D library folder (default: the shipped one)")
    p.add_argument("--start-min", type=float, default=0.8, help="nearest obstacle start [m]")
    p.add_argument("--start-max", type=float, default=1.2, help="farthest obstacle start [m]")
    p.add_argument("--beyond", type=float, default=0.5, help="CoM distance past the plank's end to count [m]")
    p.add_argument("--max-s", type=float, default=60.0, help="time limit per trial [s]")
    p.add_argument("--profile", default=None,
                   help="named configuration of configs/profiles.yaml (e.g. paper; default: the configuration files)")


def trial(seed: int, args) -> dict:
    import numpy as np

    from crunner_gym.rollout import Rollout
    from crunner_gym.system import WalkingSystem
    from crunner_gym.terrain import Seesaw

    rng = np.random.default_rng(seed)
    seesaw = Seesaw(x_start_m=float(rng.uniform(args.start_min, args.start_max)))
    overrides = {k: v for k, v in (("target_speed_mps", args.speed), ("step_planner", args.planner)) if v is not None}
    system = WalkingSystem(walking=overrides, terrain=seesaw, library=args.library, profile=args.profile)
    sim = system.sim
    rollout = Rollout.of(system)
    rollout.reset()
    goal = seesaw.x_end_m + args.beyond
    hinge = sim.model.joint("seesaw_hinge").qposadr[0]
    tilt = {"max": -np.inf}

    def track_tilt(info) -> None:
        tilt["max"] = max(tilt["max"], float(sim.data.qpos[hinge]))

    rollout.run(until_s=args.max_s, stop=lambda: sim.com()[0] >= goal, observers=[track_tilt])
    fell, max_tilt = rollout.fell, tilt["max"]
    return {"seed": seed, "seesaw_start_m": seesaw.x_start_m, "crossed": (not fell) and sim.com()[0] >= goal,
            "fell": fell, "time_s": sim.time, "com_x_m": float(sim.com()[0]),
            "seesaw_max_tilt_rad": max_tilt, "seesaw_tipped": max_tilt > 0.5 * seesaw.tipped_angle_rad}


def run(args: argparse.Namespace) -> dict:
    if args.seeds <= 0 or not args.start_min <= args.start_max:
        raise SystemExit("--seeds must be > 0 and --start-min <= --start-max")
    from tqdm import tqdm

    from crunner_gym.profiles import DEFAULT as DEFAULT_PROFILE

    trials = [trial(s, args) for s in tqdm(range(args.seeds), desc="see-saw trials", unit="trial")]
    return {"profile": args.profile or DEFAULT_PROFILE, "trials": len(trials),
            "crossed": sum(t["crossed"] for t in trials),
            "tipped": sum(t["seesaw_tipped"] for t in trials), "per_trial": trials}
