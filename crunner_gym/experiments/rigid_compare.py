"""`crunner rigid-compare`: SEA-optimal versus rigid-optimal primitives on the SEA robot.

The paper (sec. I, VIII) found that trajectories optimised for an equivalent
rigid robot (tau_m = tau + B ddq, the motor inertia on the link) cannot walk
the SEA robot faster than about 0.1 m/s. This replays both libraries on the
simulated SEA robot through the walking controller (pattern generator,
balancer, SEA cascade; no step planner unless asked), one constant step length
at a time, from the primitive's lift-off state with the springs preloaded to
the planned link torque (theta = q + K^-1 tau), and reports which speeds each
library walks without falling.

``--realism PROFILE`` replays on the robot with that profile's non-idealities
(``configs/realism.yaml``, noise seeded by ``--seed``); ``--each`` also replays on the ideal
robot and with each of the profile's non-idealities alone, and writes the table of the speed
limits (fastest planned speed walked, slowest that fell, per library) as a plot (``--plot``);
``--seeds N`` replays under the profile with the noise seeds ``--seed`` ... ``--seed + N - 1``
and reports, per planned speed, the share of seeds that walked (``over_seeds``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

PAPER_RIGID_LIMIT_MPS = 0.1      # [paper] sec. VIII: rigid-optimal walking not possible above 0.1 m/s


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sea-library", default=None, help="SEA library (default: the shipped one)")
    parser.add_argument("--rigid-library", default=None,
                        help="rigid library (default: the shipped optimization/data/primitives_rigid.npz, made by "
                             "`crunner optimize --rigid --spacing 0.05 --one-way --refine-breaks 0 --output ...`)")
    parser.add_argument("--duration", type=float, default=6.0, help="walking time per run [s]")
    parser.add_argument("--planner", choices=("none", "heuristic"), default="none",
                        help="none: pure replay through the balancer; heuristic: with eq. (17)")
    parser.add_argument("--realism", default="ideal", help="non-idealities: a profile of configs/realism.yaml")
    parser.add_argument("--seed", type=int, default=0, help="seed of the non-idealities' noise")
    parser.add_argument("--each", action="store_true",
                        help="also the ideal robot and each non-ideality of the profile alone: table and plot")
    parser.add_argument("--plot", default="out/rigid_compare/speed_limits.png", help="the --each plot (PNG)")
    parser.add_argument("--seeds", type=int, default=1,
                        help="noise seeds under the profile (--seed on): per speed, the share of seeds that walked")


def _walk(lib, k: float, duration_s: float, planner: str, realism, seed: int) -> dict:
    from crunner_gym.primitives.source import LibraryEntries
    from crunner_gym.rollout import Rollout
    from crunner_gym.system import WalkingSystem

    source = LibraryEntries(lib)
    prim = source(k)
    hold_k = {"step_planner": planner, "start_step_length_m": prim.step_length_m,
              "target_speed_mps": prim.step_length_m / prim.duration_s, "max_step_change_m": 1e-9}
    system = WalkingSystem(walking=hold_k, robot=lib.robot_params, source=source, realism=realism, realism_seed=seed)
    sim = system.sim
    rollout = Rollout.of(system)
    rollout.reset()       # the springs preloaded to the planned link torque, also for rigid primitives
    x0 = sim.base_pose()[0]
    rollout.run(max_ticks=int(round(duration_s / sim.params.simulation.timestep_s)))
    t = sim.time
    return {"step_length_m": prim.step_length_m, "planned_speed_m_s": prim.step_length_m / prim.duration_s,
            "walked": not rollout.fell, "fell_at_s": t if rollout.fell else None,
            "mean_speed_m_s": float((sim.base_pose()[0] - x0) / t) if t > 0 else 0.0,
            "limit_ticks": sim.limit_counts.as_dict()}


def _compare(libraries: dict, realism, args: argparse.Namespace, label: str, seed: int) -> dict:
    """Each library's runs, one per step length, on the robot with ``realism`` (noise seeded by ``seed``)."""
    from tqdm import tqdm

    out = {}
    for name, (path, lib) in libraries.items():
        runs = [_walk(lib, float(k), args.duration, args.planner, realism, seed)
                for k in tqdm(lib.step_lengths, desc=f"{label}: {name} primitives", unit="step length")]
        ok = [r["planned_speed_m_s"] for r in runs if r["walked"]]
        out[name] = {"library": str(path), "actuation": lib.ocp_config.actuation, "runs": runs,
                     "fastest_walked_m_s": max(ok) if ok else None}
    return out


def speed_limits(result: dict) -> dict:
    """Per library [m/s]: the planned speeds walked and fallen, the fastest walked, the slowest
    fallen, and the fastest below which every speed walked (None: none)."""
    out = {}
    for name, r in result.items():
        walked = [run["planned_speed_m_s"] for run in r["runs"] if run["walked"]]
        fell = [run["planned_speed_m_s"] for run in r["runs"] if not run["walked"]]
        below = [v for v in walked if not fell or v < min(fell)]
        out[name] = {"fastest_walked_m_s": r["fastest_walked_m_s"], "slowest_fall_m_s": min(fell) if fell else None,
                     "walks_every_speed_up_to_m_s": max(below) if below else None,
                     "walked_m_s": walked, "fell_m_s": fell}
    return out


def over_seeds(results: list[dict], seeds: list[int]) -> dict:
    """Per library, over the seeds' results: the share of seeds that walked each planned speed
    (keyed by the speed [m/s], 4 decimals), the fastest speed below which every seed walked every
    speed, and the slowest speed any seed fell at [m/s] (None: none)."""
    out = {}
    for name in results[0]:
        speeds = [run["planned_speed_m_s"] for run in results[0][name]["runs"]]
        walked = [[r[name]["runs"][i]["walked"] for r in results] for i in range(len(speeds))]
        fell = [v for v, w in zip(speeds, walked) if not all(w)]
        below = [v for v in speeds if not fell or v < min(fell)]
        out[name] = {"seeds": seeds, "walked_share": {f"{v:.4f}": sum(w) / len(w) for v, w in zip(speeds, walked)},
                     "walks_in_every_seed_up_to_m_s": max(below) if below else None,
                     "slowest_fall_in_any_seed_m_s": min(fell) if fell else None}
    return out


def run(args: argparse.Namespace) -> dict:
    from crunner_gym.paths import PRIMITIVE_LIBRARY
    from crunner_gym.primitives.library import PrimitiveLibrary
    from crunner_gym.robot.realism import DYNAMIC_BLOCKS, Realism, load_realism

    realism = load_realism(args.realism)      # an unknown profile: its named error before any run
    if args.seeds < 1:
        raise SystemExit("--seeds must be >= 1")
    rigid = args.rigid_library or PRIMITIVE_LIBRARY.parent / "primitives_rigid.npz"
    libraries = {name: (path, PrimitiveLibrary(path))
                 for name, path in (("sea", args.sea_library or PRIMITIVE_LIBRARY), ("rigid", rigid))}
    out = _compare(libraries, realism, args, args.realism, args.seed)
    out.update({"realism": args.realism, "realism_on": list(realism.blocks_on), "seed": args.seed,
                "limits": speed_limits(out), "paper_rigid_limit_m_s": PAPER_RIGID_LIMIT_MPS})
    if args.seeds > 1 and realism.noisy:      # without noise every seed replays the same runs
        seeds = list(range(args.seed, args.seed + args.seeds))
        more = [_compare(libraries, realism, args, f"{args.realism}, seed {s}", s) for s in seeds[1:]]
        out["over_seeds"] = over_seeds([{k: out[k] for k in libraries}] + more, seeds)
    if args.each:
        cases = {"ideal": Realism()} if realism.blocks_on else {}
        cases.update({f"{b} alone": realism.only(b) for b in DYNAMIC_BLOCKS if getattr(realism, b).enabled})
        table = {label: speed_limits(_compare(libraries, r, args, label, args.seed)) for label, r in cases.items()}
        table[args.realism] = out["limits"]
        out["by_nonideality"] = table
        out["plot"] = plot_limits(table, Path(args.plot))
    return out


def plot_limits(table: dict, path: Path) -> str:
    """Per case and library, each planned speed walked (dot) or fallen (cross), beside the paper's limit."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    labels = list(table)
    fig, ax = plt.subplots(figsize=(9, 0.6 * len(labels) + 1.5))
    for i, case in enumerate(labels):
        for j, (name, colour) in enumerate((("sea", "tab:blue"), ("rigid", "tab:red"))):
            y = i + 0.15 - 0.3 * j
            row = table[case][name]
            first = i == 0
            ax.plot(row["walked_m_s"], [y] * len(row["walked_m_s"]), "o", color=colour, ms=5,
                    label=f"{name}-optimal: walked" if first else None)
            ax.plot(row["fell_m_s"], [y] * len(row["fell_m_s"]), "x", color="k" if j else "tab:purple", ms=9, mew=2,
                    label=f"{name}-optimal: fell" if first else None)
    ax.axvline(PAPER_RIGID_LIMIT_MPS, color="k", ls="--", label="paper: rigid-optimal limit")
    ax.set_yticks(range(len(labels)), labels)
    ax.set_xlabel("planned speed [m/s]")
    ax.set_title("rigid- vs SEA-optimal primitives on the SEA robot")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return str(path)
