"""`crunner optimize-timing`: regenerate the 2-D primitive library, step length x step duration
(issue [recovery] item 1).

Per single-support duration (``--durations``, default 0.4 ... 0.8 s) one ordinary library file
``ssp_<d>.npz`` (the format of ``crunner optimize``, each storing its OCP and so its timing)
in ``--output-dir``, plus ``frontier.json`` (per duration the longest feasible forward and
backward step and the infeasible ones) and ``frontier.png``. Each duration's OCP is the
default one time-scaled as a whole (``with_ssp``: double support, knots and solve grid by
ssp / 0.6, so dsp = ssp / 3 and every primitive has the same 72 parameters: a function of the
phase t / T).

The forward step lengths are walked from k = 0 by ``--spacing`` up to ``--max-step``, each
solve warm-started from its neighbour nearer to 0; at the first infeasible k ``--refine``
bisections narrow the frontier, then the walk stops. The backward steps (k < 0, down to
``--min-step``) are the time reversals of the forward optima (``WalkingOCP.time_reversed``):
the OCP is invariant under time reversal (no damping in the SEA model, bounds symmetric in
time), and solved backward steps of -0.05 ... -0.15 m matched the reversals to 5e-7 in x;
each reversal is re-checked on the fine grid (``--solve-backward`` solves them instead, by a
backward continuation). The k = 0 roots are a continuation in the duration: 0.6 s from the
OCP's simple guess, then 0.5, 0.4 and 0.7, 0.8 s each from its neighbour's optimum.

The defaults made the shipped ``optimization/data/timing/`` (2026-12-20, 40 min on 2 cores): the
OCP of ``configs/ocp.yaml`` (the shipped gait's trunk-pitch band ``shaping.pitch_max_rad:
0.1745`` and link-torque planning margin ``margins.link_torque_fraction: 0.95``, issue
[fidelity] item 4; ``--ocp-set shaping.pitch_max_rad=0`` gives the paper's OCP) with IPOPT's
wall-time cap at 1800 s (a cold 0.4 s solve on shared cores ran into 300 s), single supports
0.4 ... 0.8 s in 0.05 s steps (on the first library's 0.1 s steps above 0.5 s the 2-D held-out
pairs between durations missed the learning bar by the most). Progress and
finished solves go to ``<output-dir>/timing.sweep.json`` as they arrive; ``--resume`` (same
arguments) goes on from there. The shipped folder is written only when named as
``--output-dir``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from crunner_gym.config import load_yaml
from crunner_gym.errors import InputError
from crunner_gym.experiments.optimize import ocp_overrides
from crunner_gym.io import atomic_write
from crunner_gym.primitives.ocp_config import DEFAULT_OCP_YAML
from crunner_gym.sweep import add_arguments as add_sweep_arguments

DEFAULT_DURATIONS_S = (0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8)
# the shipped 2-D library was made with IPOPT's wall-time cap at 1800 s (configs/ocp.yaml: 1200 s):
# with four solvers sharing two cores a feasible solve ran past 300 s and was reported infeasible
SHIPPED_GAIT = ["ipopt.max_wall_time_s=1800"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--durations", type=float, nargs="+", default=list(DEFAULT_DURATIONS_S), metavar="SSP_S",
                        help="single-support durations [s], one library file each")
    parser.add_argument("--max-step", type=float, default=0.7,
                        help="longest forward step tried [m] (the walk stops earlier at the first infeasible)")
    parser.add_argument("--min-step", type=float, default=-0.7,
                        help="longest backward step [m] (<= 0): the time reversals of the forward optima down to it "
                             "(or, with --solve-backward, the backward walk's limit)")
    parser.add_argument("--solve-backward", action="store_true",
                        help="solve the backward steps by their own continuation instead of reversing the forward "
                             "optima in time (the same optima: the OCP is time-reversal invariant)")
    parser.add_argument("--spacing", type=float, default=0.05, help="step-length spacing of the walk [m]")
    parser.add_argument("--refine", type=int, default=0,
                        help="bisections between the last feasible and the first infeasible k per direction")
    parser.add_argument("--output-dir", default="out/optimize/timing",
                        help="folder of the files (the shipped optimization/data/timing is written only when named)")
    parser.add_argument("--ocp-config", default=None, help="OCP YAML (default configs/ocp.yaml)")
    parser.add_argument("--ocp-set", action="append", default=[], metavar="KEY=VALUE",
                        help="override one OCP key after the shipped gait's " + " ".join(SHIPPED_GAIT)
                             + " (dotted, value parsed as YAML; repeatable)")
    parser.add_argument("--workers", type=int, default=2,
                        help="solver processes (each about 4 GB while it holds a duration's solver)")
    parser.add_argument("--write-only", action="store_true",
                        help="solve nothing: write the files from <output-dir>/timing.sweep.json of a run that is "
                             "still going or was stopped (same arguments); unfinished durations are marked "
                             "walk_complete: false")
    parser.add_argument("--no-plot", action="store_true", help="no frontier.png")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_sweep_arguments(parser, workers=False)     # --ray, --resume (from <output-dir>/timing.sweep.json)


def plot_frontier(front: dict, path: str | Path) -> Path:
    """The feasibility frontier (solved and infeasible step lengths per duration) as a PNG, headless."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted(front["durations"].values(), key=lambda r: r["ssp_s"])
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for i, r in enumerate(rows):
        ax.plot([r["ssp_s"]] * len(r["solved_m"]), r["solved_m"], "o", color="tab:blue", ms=4,
                label="feasible" if i == 0 else None)
        ax.plot([r["ssp_s"]] * len(r["infeasible_m"]), r["infeasible_m"], "x", color="tab:red", ms=6,
                label="infeasible" if i == 0 else None)
    none = [float(d) for d in front.get("no_feasible_step", {})]
    ax.plot(none, [0.0] * len(none), "X", color="tab:red", ms=10, label="no feasible step (not even k = 0)")
    ssp = [r["ssp_s"] for r in rows]
    ax.plot(ssp, [r["k_max_m"] for r in rows], "-", color="tab:blue", lw=1.5, label="longest forward step")
    ax.plot(ssp, [r["k_min_m"] for r in rows], "--", color="tab:blue", lw=1.5, label="longest backward step")
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("single-support duration ssp [s] (double support ssp / 3)")
    ax.set_ylabel("step length k [m] (< 0: backward)")
    ax.set_title("C-Runner OCP feasibility frontier (pitch band +-10 deg)")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=120), binary=True)
    plt.close(fig)
    return path


def run(args: argparse.Namespace) -> dict:
    from optimization.library import Walk, generate_timing

    if not all(d > 0 for d in args.durations):
        raise InputError(f"--durations must be positive [s], got {args.durations}")
    if args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    walk = Walk(spacing_m=args.spacing, max_step_m=args.max_step, min_step_m=args.min_step, refine=args.refine,
                reverse_backward=not args.solve_backward)
    overrides = ocp_overrides(SHIPPED_GAIT + list(args.ocp_set), load_yaml(args.ocp_config or DEFAULT_OCP_YAML))
    out = generate_timing(args.durations, args.output_dir, walk, workers=args.workers,
                          progress=not args.no_progress, ocp_yaml=args.ocp_config, ocp_overrides=overrides,
                          ray=args.ray, resume=args.resume, write_only=args.write_only)
    front = out["frontier"]
    plot = None
    if front is not None and not args.no_plot:
        plot = str(plot_frontier(front, Path(args.output_dir) / "frontier.png"))
    rows = (front or {"durations": {}})["durations"]
    return {"written": out["written"], "frontier_json": str(Path(args.output_dir) / "frontier.json") if front else None,
            "frontier_png": plot,
            "frontier": {d: {"k_max_m": r["k_max_m"], "k_min_m": r["k_min_m"], "infeasible_m": r["infeasible_m"],
                             "walk_complete": r["walk_complete"]}
                         for d, r in rows.items()},
            "solve_time_s": out["solve_time_s"], "infeasible": out["infeasible"], "failed": out["failed"],
            "success": not out["failed"]}
