"""``crunner walk``: experiment 1 of the paper (sec. VIII-A), flat walking and its cost of transport.

The whole model-based system (:class:`~crunner_gym.gait.walker.Walker`)
walks ``--distance`` metres (paper: about 18 m) at ``--speed`` (paper:
0.175 m/s; Fig. 7: 0.31 m/s). Cost of transport three ways
(:mod:`crunner_gym.metrics`), measured once the robot has reached its
speed (after ``--warmup-s``), beside the paper's 0.13 / 1.21 / 3.16.
``--realism PROFILE`` walks the robot with the non-idealities of that profile of
``configs/realism.yaml`` (default ``ideal``: none), their noise seeded by ``--seed``; the
electric CoT then includes the profile's power-electronics losses; ``--only BLOCK`` keeps that
non-ideality of the profile alone.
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
    p.add_argument("--planner", choices=("mpc", "heuristic", "none", "mpc-timing"), default=None,
                   help="step planner (default: configs/walking.yaml)")
    p.add_argument("--generator", default=None, help="folder of a learned primitive generator (default: interp)")
    p.add_argument("--library", default=None, help="primitive library file or 2-D library folder (default: the shipped one)")
    p.add_argument("--warmup-s", type=float, default=8.0, help="time excluded from the CoT and mean speed [s]")
    p.add_argument("--max-s", type=float, default=None, help="give up after this simulated time [s]")
    p.add_argument("--out", default="out/walk", help="folder for the PNG figures")
    p.add_argument("--no-plots", action="store_true", help="write no figures")
    p.add_argument("--realism", default="ideal", help="non-idealities: a profile of configs/realism.yaml")
    p.add_argument("--only", default=None,
                   help="keep only this non-ideality of the profile (a block of configs/realism.yaml, e.g. latency)")
    p.add_argument("--seed", type=int, default=0, help="seed of the non-idealities' noise")
    p.add_argument("--profile", default=None,
                   help="named configuration of configs/profiles.yaml (e.g. paper; default: the configuration files)")


def walk(speed_mps, distance_m, planner_name, generator_path, warmup_s, max_s, log=False, library_path=None,
         realism="ideal", seed=0, profile=None):
    """Walk (``realism``: a profile name or :class:`~crunner_gym.robot.realism.Realism`, its noise
    seeded by ``seed``; ``profile``: of ``configs/profiles.yaml``); returns (figures, (recorded channels, first MPC plan after the warm-up) or None)."""
    import numpy as np

    from crunner_gym.metrics import EnergyMeter
    from crunner_gym.rollout import Progress, Recorder, Rollout
    from crunner_gym.system import WalkingSystem

    overrides = {k: v for k, v in (("target_speed_mps", speed_mps), ("step_planner", planner_name)) if v is not None}
    system = WalkingSystem(walking=overrides, generator=generator_path, library=library_path, realism=realism,
                           realism_seed=seed, profile=profile)
    cfg, sim = system.walking, system.sim
    if not cfg.target_speed_mps > 0 or not distance_m > 0:
        raise SystemExit("--speed and --distance must be > 0")
    rollout = Rollout.of(system)
    rollout.reset()
    meter = EnergyMeter(sim.params.electrical, system.realism.power_electronics)
    dt = sim.model.opt.timestep
    max_s = max_s if max_s is not None else warmup_s + 3.0 * distance_m / cfg.target_speed_mps
    x_start = sim.com()[0]
    warm: dict = {}            # CoM x [m] and time [s] when the warm-up ended; the first plan after it

    def meter_tick(info) -> None:
        if sim.time >= warmup_s:
            warm.setdefault("x", sim.com()[0])
            warm.setdefault("t", sim.time)
            meter.add(dt, sim.dq(), sim.spring_torque(), sim.dtheta(), sim.motor_torque_applied, sim.friction_torque())
            plan = system.planner.plan
            if log and info.touchdown and plan is not None and plan.success and sim.time > warmup_s:
                warm.setdefault("plan", (sim.time, plan, system.planner.mpc))

    recorder = Recorder(system) if log else None
    progress = Progress(sim, max_s, f"walk {distance_m:g} m")
    observers = [meter_tick, progress] + ([recorder] if recorder is not None else [])
    wall0 = time.perf_counter()
    rollout.run(until_s=max_s, stop=lambda: sim.com()[0] - x_start >= distance_m, observers=observers)
    wall = time.perf_counter() - wall0
    progress.close()
    distance = float(sim.com()[0] - x_start)
    walked = distance - (warm["x"] - x_start) if "x" in warm else 0.0
    reached = distance >= distance_m
    figures = {"success": reached and not rollout.fell, "reached": reached,
               "realism_on": list(system.realism.blocks_on), "seed": seed,
               "target_speed_mps": cfg.target_speed_mps, "step_planner": cfg.step_planner,
               "distance_m": distance, "time_s": sim.time, "fell": rollout.fell,
               "mean_speed_mps": walked / (sim.time - warm["t"]) if "t" in warm and sim.time > warm["t"] else 0.0}
    if walked > 0:
        figures.update(meter.cost_of_transport(sim.total_mass_kg, walked))
    else:
        figures.update({k: None for k in PAPER_COT})
    figures["paper_cot"] = PAPER_COT
    times = np.array(system.planner.times_s) * 1e3
    figures.update({"planner_ms_median": float(np.median(times)) if len(times) else None,
                    "planner_ms_max": float(np.max(times)) if len(times) else None,
                    "planner_calls": len(times), "planner_failures": system.planner.failures,
                    "limit_violations": sim.limit_counts.as_dict(), "qp_infeasible_ticks": rollout.qp_infeasible_ticks,
                    "primitive_clamps": system.source.clamped, "rtf": sim.time / wall})
    return figures, ((recorder.arrays(), warm.get("plan")) if log else None)


def _save(fig, ax, xlabel: str, ylabel: str, title: str, path: Path, paths: list) -> None:
    """Label, legend, title, write the PNG, remember its path."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend()
    ax.set_title(title)
    fig.savefig(path, dpi=100)
    paths.append(path)


FIGURES = ("fig5_hip.png", "fig6_power.png", "fig7_com_feet.png", "fig8_mpc_plan.png")


def plot(rec: dict, plan, out: Path) -> list[str]:
    """Fig. 5-8 from the recorded channels (:data:`crunner_gym.rollout.CHANNELS`) into ``out``;
    a figure of an earlier run that this run does not draw (Fig. 8 without an MPC plan) is removed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out.mkdir(parents=True, exist_ok=True)
    for name in FIGURES:
        (out / name).unlink(missing_ok=True)
    t, y_ref, y = rec["t_s"], rec["y_ref"], rec["y"]
    tau, tau_m = rec["tau_Nm"], rec["tau_m_Nm"]
    com, feet, power, com_ref = rec["com_m"], rec["feet_x_m"], rec["power_W"], rec["com_ref_m"]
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
    paths.append(out / FIGURES[0])
    fig.savefig(paths[-1], dpi=100)
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, name in enumerate(("link q-dot' tau (>0 per joint)", "motor theta-dot' tau_m (>0 per joint)",
                              "electric P_in")):
        ax.plot(t[one], power[one, k], label=name)
    _save(fig, ax, "t [s]", "power [W]", "Fig. 6: power over one step", out / FIGURES[1], paths)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, com[:, 0], "b", label="CoM measured")
    ax.plot(t, com_ref[:, 0], "b--", label="CoM planned")
    ax.plot(t, feet[:, 0], "r", lw=0.8, label="right foot")
    ax.plot(t, feet[:, 1], "g", lw=0.8, label="left foot")
    _save(fig, ax, "t [s]", "x [m]", "Fig. 7: CoM and feet", out / FIGURES[2], paths)
    if plan is not None:
        t_plan, p, planner = plan      # planner: the FootstepMpc that made plan p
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
              out / FIGURES[3], paths)
    plt.close("all")
    return [str(p) for p in paths]


def run(args: argparse.Namespace) -> dict:
    from crunner_gym.profiles import DEFAULT as DEFAULT_PROFILE
    from crunner_gym.robot.realism import load_realism

    realism = load_realism(args.realism) if args.only is None else load_realism(args.realism).only(args.only)
    figures, logged = walk(args.speed, args.distance, args.planner, args.generator, args.warmup_s, args.max_s,
                           log=not args.no_plots, library_path=args.library, realism=realism, seed=args.seed,
                           profile=args.profile)
    figures["profile"] = args.profile or DEFAULT_PROFILE
    figures["realism"] = args.realism if args.only is None else f"{args.realism}: {args.only} alone"
    if logged is not None and len(logged[0]["t_s"]) > 10:
        figures["plots"] = plot(*logged, Path(args.out))
    return figures
