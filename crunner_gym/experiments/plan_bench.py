"""``crunner plan-bench``: solve-time distribution of the MPC step planner, eq. (15)-(16).

Plans from seeded random touchdown states (CoM 2-12 cm behind the landed foot,
moving forward at 0.05-0.6 m/s, old stance 5-30 cm behind, target speed
0-0.35 m/s), each cold and warm-started from the previous state's plan (as at
consecutive touchdowns). Times are the wall time of the whole ``plan()`` call
(building the QP included), one core.
"""

from __future__ import annotations

import argparse
from typing import Iterator


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=500, help="number of touchdown states")
    p.add_argument("--seed", type=int, default=0, help="seed of the touchdown states")


def sample_touchdown_states(n: int, seed: int) -> Iterator[dict]:
    """Seeded plausible touchdown states as keyword arguments of ``FootstepMpc.plan``."""
    import numpy as np

    rng = np.random.default_rng(seed)
    for _ in range(n):
        p1 = rng.uniform(-2.0, 5.0)
        yield dict(com_x_m=p1 - rng.uniform(0.02, 0.12), com_vx_mps=rng.uniform(0.05, 0.6),
                   com_z_m=rng.uniform(0.80, 0.90), stance_x_m=p1 - rng.uniform(0.05, 0.3),
                   touchdown_x_m=p1, target_speed_mps=rng.uniform(0.0, 0.35))


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from crunner_gym.robot.params import load_robot
    from crunner_gym.planning.mpc import FootstepMpc, load_planner_config

    if args.n <= 0:
        raise SystemExit("--n must be positive")
    robot = load_robot()
    planner = FootstepMpc(load_planner_config(), robot.total_mass_kg, robot.foot)
    cold, warm, ok = [], [], []
    previous = None
    for state in sample_touchdown_states(args.n, args.seed):
        plan = planner.plan(**state)
        cold.append(plan.solve_time_s)
        warm.append(planner.plan(**state, warm_start=previous).solve_time_s)
        ok.append(plan.success)
        previous = plan if plan.success else previous
    ms = lambda x: 1e3 * np.asarray(x)  # noqa: E731
    return {"n": args.n, "success_rate": float(np.mean(ok)),
            "planner_ms_median": float(np.median(ms(cold))), "planner_ms_p95": float(np.percentile(ms(cold), 95)),
            "planner_ms_max": float(np.max(ms(cold))),
            "warm_ms_median": float(np.median(ms(warm))), "warm_ms_max": float(np.max(ms(warm))),
            "qp_variables": planner.n_vars, "constraint_times": len(planner.t_constraints)}
