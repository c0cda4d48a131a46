"""``crunner hold``: the robot standing under motor position hold.

Both feet flat, the posture's static torques (eq. (2) at rest) preloaded into the springs,
every motor held at theta_d = q_0 + K^-1 tau_static by the SEA cascade of eq. (30), no
balancer (:class:`~crunner_gym.control.standing.PositionHold`, driven by
:class:`~crunner_gym.rollout.Rollout`, the one fall criterion). Reports how far the CoM and
the base drift, the foot wrenches, the limits met and the real-time factor.
"""

from __future__ import annotations

import argparse
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=float, default=5.0, help="simulated time [s]")
    p.add_argument("--pitch", type=float, default=0.1, help="trunk pitch of the posture [rad]")
    p.add_argument("--hip-height", type=float, default=0.80, help="hip height of the posture [m]")


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from crunner_gym.control.contact import ContactModel
    from crunner_gym.control.params import load_controller
    from crunner_gym.control.standing import PositionHold
    from crunner_gym.gait.walker import load_walking
    from crunner_gym.robot.params import GRAVITY_M_S2
    from crunner_gym.robot.sim import CRunnerSim
    from crunner_gym.rollout import Rollout

    if not args.seconds > 0:
        raise SystemExit(f"--seconds must be > 0, got {args.seconds}")
    sim = CRunnerSim()
    hold = PositionHold(sim, load_controller().sea, hip_height_m=args.hip_height, pitch=args.pitch)
    rollout = Rollout(sim, hold, load_walking().fall)
    rollout.reset()
    base, com0, contact = sim.base_pose(), sim.com(), ContactModel.from_foot(sim.params.foot)
    worst = {"violation": -np.inf, "deviation": 0.0}  # eq. (6) of the measured wrenches; |q - q0|

    def watch(info) -> None:
        W = sim.foot_wrenches()
        worst["violation"] = max(worst["violation"], contact.violation(W[0]), contact.violation(W[1]))
        worst["deviation"] = max(worst["deviation"], float(np.max(np.abs(sim.q() - hold.q0))))

    t0 = time.perf_counter()
    rollout.run(max_ticks=int(round(args.seconds / sim.params.simulation.timestep_s)), observers=[watch])
    wall = time.perf_counter() - t0
    W = sim.foot_wrenches()
    return {
        "seconds": args.seconds,
        "fell": rollout.fell,
        "com_drift_m": float(np.linalg.norm(sim.com() - com0)),
        "base_drift_m": float(np.linalg.norm(sim.base_pose()[:2] - base[:2])),
        "max_joint_deviation_rad": worst["deviation"],
        "foot_wrench_final": W,
        "load_share_right": float(W[0, 1] / W[:, 1].sum()),
        "weight_N": sim.total_mass_kg * GRAVITY_M_S2,
        "contact_margin_min": float(-worst["violation"]),   # > 0: measured wrenches strictly inside eq. (6)
        "limit_counts": sim.limit_counts.as_dict(),
        "rtf": args.seconds / wall,
    }
