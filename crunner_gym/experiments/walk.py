"""``crunner walk``: experiment 1 of the paper (sec. VIII-A), flat walking and its cost of transport.

The whole model-based system (:class:`~crunner_gym.gait.walker.Walker`)
walks ``--distance`` metres (paper: about 18 m) at ``--speed`` (paper:
0.175 m/s; Fig. 7: 0.31 m/s). Cost of transport three ways
(:mod:`crunner_gym.metrics`), measured once the robot has reached its
speed (after ``--warmup-s``), beside the paper's 0.13 / 1.21 / 3.16.
Figures like the paper's Fig. 5-8 are written as PNG files into ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

PAPER_COT = {"cot_link": 0.13, "cot_mech": 1.21, "cot_electric": 3.16}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--speed", type=float, default=None, help="target speed [m/s] (default: configs/walking.yaml)")
    p.add_argument("--distance", type=float, default=18.0, help="distance to walk [m]")
    p.add_argument("--planner", choices=("mpc", "heuristic", "none"), default=None,
                   help="step planner (default: configs/walking.yaml)")
    p.add_argument("--generator", default=None, help="folder of a learned primitive generator (default: interp)")
    p.add_argument("--warmup-s", type=float, default=8.0, help="time excluded from the CoT and mean speed [s]")
    p.add_argument("--max-s", type=float, default=None, help="give up after this simulated time [s]")
    p.add_argument("--out", default="out/walk", help="folder for the PNG figures")
    p.add_argument("--no-plots", action="store_true")


def walk(speed_mps, distance_m, planner_name, generator_path, warmup_s, max_s, log=False):
    """Walk; returns (figures, log arrays or None)."""
    import numpy as np

    from crunner_gym.gait.walker import Walker, load_walking
    from crunner_gym.metrics import EnergyMeter
    from crunner_gym.robot.sim import CRunnerSim
    from learning.source import PrimitiveSource
    from optimization.primitive import PrimitiveLibrary

    cfg = load_walking(target_speed_mps=speed_mps, step_planner=planner_name)
    if not cfg.target_speed_mps > 0 or not distance_m > 0:
        raise SystemExit("--speed and --distance must be > 0")
    sim = CRunnerSim()
    source = PrimitiveSource(PrimitiveLibrary(), generator_path)
    walker = Walker(sim, source, cfg)
    walker.reset()
    meter = EnergyMeter(sim.params.electrical)
    dt = sim.model.opt.timestep
    max_s = max_s if max_s is not None else warmup_s + 3.0 * distance_m / cfg.target_speed_mps
    rows, fell, x_warm, t_warm, infeasible = [], False, None, None, 0
    figures_log: dict = {}
    x_start = sim.com()[0]
    wall0 = time.perf_counter()
    while sim.time < max_s:
        info = walker.tick()
        sim.step(info.tau_m)
        infeasible += int(not info.qp_feasible)
        if sim.fallen():
            fell = True
            break
        powers = None
        if sim.time >= warmup_s:
            if x_warm is None:
                x_warm, t_warm = sim.com()[0], sim.time
            powers = meter.add(dt, sim.dq(), sim.spring_torque(), sim.dtheta(), sim.motor_torque_applied)
        if log:
            r = info.reference
            if powers is None:
                powers = meter.powers(sim.dq(), sim.spring_torque(), sim.dtheta(), sim.motor_torque_applied)
            rows.append(np.concatenate([[sim.time], r.y, sim.y(), sim.spring_torque(), sim.motor_torque_applied,
                                        sim.com(), [sim.foot_pose(0)[0], sim.foot_pose(1)[0]],
                                        powers, walker.reference_com(r)[0]]))
            if info.touchdown and walker.plan is not None and walker.plan.success and sim.time > warmup_s \
                    and "plan" not in figures_log:
                figures_log["plan"] = (sim.time, walker.plan, walker.planner)
        if sim.com()[0] - x_start >= distance_m:
            break
    wall = time.perf_counter() - wall0
    distance = float(sim.com()[0] - x_start)
    walked = distance - (x_warm - x_start) if x_warm is not None else 0.0
    figures = {"target_speed_mps": cfg.target_speed_mps, "step_planner": cfg.step_planner,
               "distance_m": distance, "time_s": sim.time, "fell": fell,
               "mean_speed_mps": walked / (sim.time - t_warm) if x_warm is not None and sim.time > t_warm else 0.0}
    if walked > 0:
        figures.update(meter.cost_of_transport(sim.total_mass_kg, walked))
    else:
        figures.update({k: None for k in PAPER_COT})
    figures["paper_cot"] = PAPER_COT
    times = np.array(walker.planner_times_s) * 1e3
    figures.update({"planner_ms_median": float(np.median(times)) if len(times) else None,
                    "planner_ms_max": float(np.max(times)) if len(times) else None,
                    "planner_calls": len(times), "planner_failures": walker.planner_failures,
                    "limit_violations": sim.limit_counts.as_dict(), "qp_infeasible_ticks": infeasible,
                    "primitive_clamps": source.clamped, "rtf": sim.time / wall})
    return figures, ((np.array(rows), figures_log.get("plan")) if log else None)


def _save(fig, ax, xlabel: str, ylabel: str, title: str, path: Path, paths: list) -> None:
    """Label, legend, title, write the PNG, remember its path."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend()
    ax.set_title(title)
    fig.savefig(path, dpi=100)
    paths.append(path)


def plot(rows, plan, out: Path) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out.mkdir(parents=True, exist_ok=True)
    t = rows[:, 0]
    y_ref, y = rows[:, 1:10], rows[:, 10:19]
    tau, tau_m = rows[:, 19:25], rows[:, 25:31]
    com, feet, power, com_ref = rows[:, 31:33], rows[:, 33:35], rows[:, 35:38], rows[:, 38:40]
    mid = len(t) // 2
    two = slice(mid, min(len(t), mid + 1600))          # two steps at 1 kHz
    one = slice(mid, min(len(t), mid + 800))
    paths = []
    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    ax[0].plot(t[two], y_ref[two, 3], "--", label="planned")
    ax[0].plot(t[two], y[two, 3], label="measured")
    ax[0].set_ylabel("hip_r q [rad]")
    ax[0].legend()
    ax[1].plot(t[two], tau[two, 0])
    ax[1].set_ylabel("tau [N m]")
    ax[2].plot(t[two], tau_m[two, 0])
    ax[2].set_ylabel("tau_m [N m]")
    ax[2].set_xlabel("t [s]")
    fig.suptitle("Fig. 5: right hip over two steps")
    paths.append(out / "fig5_hip.png")
    fig.savefig(paths[-1], dpi=100)
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, name in enumerate(("link q-dot' tau (>0 per joint)", "motor theta-dot' tau_m (>0 per joint)",
                              "electric P_in")):
        ax.plot(t[one], power[one, k], label=name)
    _save(fig, ax, "t [s]", "power [W]", "Fig. 6: power over one step", out / "fig6_power.png", paths)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, com[:, 0], "b", label="CoM measured")
    ax.plot(t, com_ref[:, 0], "b--", label="CoM planned")
    ax.plot(t, feet[:, 0], "r", lw=0.8, label="right foot")
    ax.plot(t, feet[:, 1], "g", lw=0.8, label="left foot")
    _save(fig, ax, "t [s]", "x [m]", "Fig. 7: CoM and feet", out / "fig7_com_feet.png", paths)
    if plan is not None:
        t_plan, p, planner = plan
        ts = np.linspace(0.0, planner.config.horizon_s, 201)
        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot(t_plan + ts, p.com_x(ts), "b", label="planned CoM (MPC, eq. 15-16)")
        alpha = planner.load_weights(ts)
        for j, x in enumerate(p.footholds_m):
            on = ts[alpha[:, j] > 0]
            if len(on):
                lo, hi = planner.contact.cop_min_m, planner.contact.cop_max_m
                ax.fill_between([t_plan + on[0], t_plan + on[-1]], x + lo, x + hi, alpha=0.3,
                                color="rb"[j % 2], label="CoP window, foot" if j < 2 else None)
        _save(fig, ax, "t [s]", "x [m]", f"Fig. 8: MPC plan at the touchdown at t = {t_plan:.2f} s",
              out / "fig8_mpc_plan.png", paths)
    plt.close("all")
    return [str(p) for p in paths]


def run(args: argparse.Namespace) -> dict:
    figures, logged = walk(args.speed, args.distance, args.planner, args.generator, args.warmup_s, args.max_s,
                           log=not args.no_plots)
    if logged is not None and len(logged[0]) > 10:
        figures["plots"] = plot(*logged, Path(args.out))
    return figures
