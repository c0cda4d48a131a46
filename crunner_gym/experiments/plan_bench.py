"""``crunner plan-bench``: solve-time distribution of the MPC step planner, eq. (15)-(16).

Plans from seeded random touchdown states (:mod:`crunner_gym.planning.touchdowns`),
each cold and warm-started from the previous state's plan (as at
consecutive touchdowns). Times are the wall time of the whole ``plan()`` call
(building the QP included), one core.

``--library`` (a 2-D library folder) adds the timing-adapting planner
(:class:`~crunner_gym.planning.planners.TimingMpcPlanner`): its whole decision per touchdown
(two solves per candidate duration), from the same states, the reference state moving at
the nominal 0.15 m/s; ``timing_ms_*`` and ``timing_candidates``.
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=500, help="number of touchdown states")
    p.add_argument("--seed", type=int, default=0, help="seed of the touchdown states")
    p.add_argument("--library", default=None, help="2-D library folder (ssp_*.npz): also time the mpc-timing planner")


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
    timing = {} if args.library is None else _timing_bench(args, robot, ms)
    return {**timing, "n": args.n, "success_rate": float(np.mean(ok)),
            "planner_ms_median": float(np.median(ms(cold))), "planner_ms_p95": float(np.percentile(ms(cold), 95)),
            "planner_ms_max": float(np.max(ms(cold))),
            "warm_ms_median": float(np.median(ms(warm))), "warm_ms_max": float(np.max(ms(warm))),
            "qp_variables": planner.n_vars, "constraint_times": len(planner.t_constraints)}


def _timing_bench(args, robot, ms) -> dict:
    import numpy as np

    from crunner_gym.planning.mpc import load_planner_config
    from crunner_gym.planning.planners import Touchdown, make_planner
    from crunner_gym.planning.touchdowns import sample_touchdown_states
    from crunner_gym.primitives.grid import feasible_region
    from crunner_gym.primitives.source import PrimitiveSource

    region = feasible_region(PrimitiveSource(args.library))
    planner = make_planner("mpc-timing", load_planner_config(), robot.total_mass_kg, robot.foot, region)
    T_nom = region.duration_s(region.nominal_ssp_s)
    for state in sample_touchdown_states(args.n, args.seed):
        s = state
        planner.next_task(Touchdown(s["com_x_m"], s["com_vx_mps"], s["com_z_m"], s["stance_x_m"], s["touchdown_x_m"],
                                    s["com_x_m"], 0.15, s["com_z_m"], s["stance_x_m"], s["touchdown_x_m"],
                                    s["target_speed_mps"], s["target_speed_mps"] * T_nom,
                                    region.nominal_ssp_s * region.dsp_ratio))
    t = ms(planner.times_s)
    return {"timing_ms_median": float(np.median(t)), "timing_ms_p95": float(np.percentile(t, 95)),
            "timing_ms_max": float(np.max(t)), "timing_candidates": list(planner.candidates_ssp_s),
            "timing_failures": planner.failures,
            "timing_chosen_ssp_s": {str(c): planner.chosen_ssp_s.count(c) for c in planner.candidates_ssp_s}}
