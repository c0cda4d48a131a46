"""``crunner plan-bench``: solve-time distribution of the MPC step planner, eq. (15)-(16).

Plans from seeded random touchdown states (:mod:`crunner_gym.planning.touchdowns`),
each cold and warm-started from the previous state's plan (as at
consecutive touchdowns). Times are the wall time of the whole ``plan()`` call
(building the QP included), one core.
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=500, help="number of touchdown states")
    p.add_argument("--seed", type=int, default=0, help="seed of the touchdown states")


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from crunner_gym.robot.params import load_robot
    from crunner_gym.planning.mpc import FootstepMpc, load_planner_config
    from crunner_gym.planning.touchdowns import sample_touchdown_states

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
