"""``crunner bench``: raw ``mj_step`` rate of the full SEA biped, one core.

The robot stands on the floor (double-support posture, springs pre-loaded,
constant motor torques) so contacts are active, as in every experiment.
Reports steps per second and the real-time factor (simulated / wall time) of
plain ``mj_step`` and of ``CRunnerSim.step`` (drive limits and consistent
kinematics included), measured in one run.
"""

from __future__ import annotations

import argparse
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=int, default=20000, help="physics steps per measurement")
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
    import numpy as np

    from crunner_gym.robot.posture import double_support_pose
    from crunner_gym.robot.sim import CRunnerSim

    if args.steps <= 0 or args.repeats <= 0:
        raise SystemExit("--steps and --repeats must be positive")
    sim = CRunnerSim()
    base, q = double_support_pose(sim, pitch=0.1)
    sim.set_state(base, q)
    qpos0 = sim.data.qpos.copy()
    m, d = sim.model, sim.data

    def raw(n):
        d.qpos[:] = qpos0
        d.qvel[:] = 0.0
        for _ in range(n):
            mujoco.mj_step(m, d)

    def wrapped(n):
        d.qpos[:] = qpos0
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        sim.step(np.zeros(6), n_substeps=n)

    dt = m.opt.timestep
    raw_rate = _rate(raw, args.steps, args.repeats)
    sim_rate = _rate(wrapped, args.steps, args.repeats)
    return {"timestep_s": dt, "integrator": sim.params.simulation.integrator, "nv": m.nv,
            "mj_step_per_s": raw_rate, "mj_step_rtf": raw_rate * dt,
            "sim_step_per_s": sim_rate, "sim_step_rtf": sim_rate * dt,
            "sim_over_raw": sim_rate / raw_rate}
