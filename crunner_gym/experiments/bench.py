"""``crunner bench``: raw ``mj_step`` rate of the full SEA biped, one core.

The robot stands on the floor (double-support posture, springs preloaded to
the static torques, motors holding them) so contacts are active, as in every
experiment. Constant motor torques are no hold (the posture slowly tips
over), so each measurement runs windows of ``--window`` steps, each
restarting from that state, and reports whether the robot was still standing
at the end of a window.
Reports steps per second and the real-time factor (simulated / wall time) of
plain ``mj_step`` and of ``CRunnerSim.step`` (drive limits and consistent
kinematics included), measured in one run.
"""

from __future__ import annotations

import argparse
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=int, default=20000, help="physics steps per measurement")
    p.add_argument("--window", type=int, default=500, help="steps between restarts")
    p.add_argument("--repeats", type=int, default=3, help="take the best of this many measurements")


def _rate(fn, steps: int, repeats: int) -> float:
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def run(args: argparse.Namespace) -> dict:
    import mujoco

    from crunner_gym.control.statics import preload_standing
    from crunner_gym.robot.sim import CRunnerSim

    if min(args.steps, args.repeats, args.window) <= 0:
        raise SystemExit("--steps, --window and --repeats must be positive")
    sim = CRunnerSim()
    _, tau_static = preload_standing(sim)
    qpos0 = sim.data.qpos.copy()
    m, d = sim.model, sim.data

    def restart():
        d.qpos[:] = qpos0
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)

    def raw(n):
        for start in range(0, n, args.window):
            restart()
            d.ctrl[:] = tau_static
            for _ in range(min(args.window, n - start)):
                mujoco.mj_step(m, d)

    def wrapped(n):
        for start in range(0, n, args.window):
            restart()
            sim.step(tau_static, n_substeps=min(args.window, n - start))

    dt = m.opt.timestep
    raw_rate = _rate(raw, args.steps, args.repeats)
    sim_rate = _rate(wrapped, args.steps, args.repeats)
    restart()
    sim.step(tau_static, n_substeps=args.window)
    pitch_change = abs(sim.base_pose()[2] - qpos0[sim.base_qpos[2]])
    return {"window_end_pitch_change_rad": pitch_change, "both_feet_down": bool(sim.in_contact().all()),
            "timestep_s": dt, "integrator": sim.params.simulation.integrator, "nv": m.nv,
            "mj_step_per_s": raw_rate, "mj_step_rtf": raw_rate * dt,
            "sim_step_per_s": sim_rate, "sim_step_rtf": sim_rate * dt,
            "sim_over_raw": sim_rate / raw_rate}
