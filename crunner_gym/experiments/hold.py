"""``crunner hold``: the robot standing under motor position hold.

Both feet flat, the posture's static torques (eq. (2) at rest) preloaded
into the springs, then every motor held at theta_d = q_0 + K^-1 tau_static by
the SEA cascade of eq. (30) with the desired link position fixed (no
balancer: the robot stands on its intrinsic stiffness alone). Reports how
far the CoM and the base drift, the foot wrenches, the limits met and the
real-time factor.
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
    from crunner_gym.control.sea import SeaCascade
    from crunner_gym.control.statics import preload_standing
    from crunner_gym.robot.params import GRAVITY_M_S2
    from crunner_gym.robot.sim import CRunnerSim

    if not args.seconds > 0:
        raise SystemExit(f"--seconds must be > 0, got {args.seconds}")
    sim = CRunnerSim()
    p, a = sim.params, sim.params.actuators
    q0, tau_static = preload_standing(sim, hip_height_m=args.hip_height, pitch=args.pitch)
    base = sim.base_pose()
    cascade = SeaCascade(load_controller().sea, sim.stiffness, sim.motor_inertia,
                         a.motor_torque_max_Nm, a.motor_speed_max_rad_s, p.simulation.timestep_s)
    contact = ContactModel.from_foot(p.foot)
    com0, zero = sim.com(), np.zeros(6)
    n = int(round(args.seconds / p.simulation.timestep_s))
    worst_violation, max_dev = -np.inf, 0.0   # eq. (6) of the measured wrenches
    t0 = time.perf_counter()
    for _ in range(n):
        tau_m = cascade.compute(tau_static, q0, zero, sim.theta(), sim.dtheta())
        sim.step(tau_m)
        W = sim.foot_wrenches()
        worst_violation = max(worst_violation, contact.violation(W[0]), contact.violation(W[1]))
        max_dev = max(max_dev, float(np.max(np.abs(sim.q() - q0))))
    wall = time.perf_counter() - t0
    W = sim.foot_wrenches()
    return {
        "seconds": args.seconds,
        "fell": sim.non_foot_contact(),
        "com_drift_m": float(np.linalg.norm(sim.com() - com0)),
        "base_drift_m": float(np.linalg.norm(sim.base_pose()[:2] - base[:2])),
        "max_joint_deviation_rad": max_dev,
        "foot_wrench_final": W,
        "load_share_right": float(W[0, 1] / W[:, 1].sum()),
        "weight_N": sim.total_mass_kg * GRAVITY_M_S2,
        "contact_margin_min": float(-worst_violation),   # > 0: measured wrenches strictly inside eq. (6)
        "limit_counts": sim.limit_counts.as_dict(),
        "rtf": args.seconds / wall,
    }
