"""`crunner optimize`: regenerate the primitive library, over one duration (a file) or over
step durations (``--durations``: a folder, one file per duration) (paper sec. IV).

Over one duration (the OCP YAML's) the walking OCP is solved on a grid of step lengths
(``--spacing`` 0.025 m up to ``--max-step`` 0.45 m) by continuation: an ascending and a
descending sweep at once, keeping the cheaper optimum per step length (or, with ``--one-way``,
ascending only, in parallel over ``--workers`` contiguous chunks of the grid), then
``--refine-breaks`` rounds (2) of bisecting the intervals where the optima jump to another
branch. The defaults made the shipped library (about 17 min on 2 cores); it is written
atomically to ``--output`` (``out/optimize/primitives.npz``: the shipped
``optimization/data/primitives.npz`` is replaced only when named).

With ``--durations SSP_S ...`` (alone: the shipped 0.4 ... 0.8 s in 0.05 s steps) one ordinary
library file ``ssp_<d>.npz`` per single-support duration in the folder ``--output``
(``out/optimize/timing``), plus ``frontier.json`` (per duration the longest feasible forward
and backward step and the infeasible ones) and ``frontier.png``. Each duration's OCP is the
default one time-scaled as a whole (``with_ssp``: double support, knots and solve grid by
ssp / 0.6, so dsp = ssp / 3 and every primitive has the same 72 parameters: a function of the
phase t / T). The forward step lengths are walked from k = 0 by ``--spacing`` (0.05 m) up to
``--max-step`` (0.7 m), each solve warm-started from its neighbour nearer to 0; at the first
infeasible k ``--refine`` bisections (0) narrow the frontier, then the walk stops. The backward
steps (k < 0, down to ``--min-step``, -0.7 m) are the time reversals of the forward optima
(``WalkingOCP.time_reversed``): the OCP is invariant under time reversal (no damping in the SEA
model, bounds symmetric in time), and solved backward steps of -0.05 ... -0.15 m matched the
reversals to 5e-7 in x; each reversal is re-checked on the fine grid (``--solve-backward``
solves them instead, by a backward continuation). The k = 0 roots are a continuation in the
duration: 0.6 s from the OCP's simple guess, then 0.5, 0.4 and 0.7, 0.8 s each from its
neighbour's optimum. The defaults made the shipped ``optimization/data/timing/`` (40 min on 2
cores, ``--workers`` 2): the OCP of ``configs/ocp.yaml`` (the shipped gait's trunk-pitch band
``shaping.pitch_max_rad: 0.1745`` and link-torque planning margin
``margins.link_torque_fraction: 0.95``; ``--ocp-set shaping.pitch_max_rad=0`` gives the paper's
OCP) with IPOPT's wall-time cap at 1800 s (:data:`SHIPPED_GAIT`: a cold 0.4 s solve on shared
cores ran into 300 s). Progress and finished solves go to ``<output>/timing.sweep.json`` as they
arrive; ``--resume`` (same arguments) goes on from there; ``--write-only`` writes the files of
a run that is still going or was stopped.

``--ocp-set KEY=VALUE`` (repeatable) changes one key of the OCP YAML, dotted for nested
blocks, the value read as YAML: e.g. ``--ocp-set shaping.pitch_max_rad=0.1745`` for a
trunk-pitch band of 10 degrees.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from crunner_gym.config import dotted_overrides, load_yaml
from crunner_gym.errors import InputError
from crunner_gym.io import atomic_write
from crunner_gym.primitives.ocp_config import DEFAULT_OCP_YAML
from crunner_gym.sweep import add_arguments as add_sweep_arguments

DEFAULT_DURATIONS_S = (0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8)
# the shipped library over durations was made with IPOPT's wall-time cap at 1800 s (configs/ocp.yaml:
# 1200 s): with four solvers sharing two cores a feasible solve ran past 300 s and was reported infeasible
SHIPPED_GAIT = ["ipopt.max_wall_time_s=1800"]
# per option: (over one duration, with --durations); None: not an option of that library
DEFAULTS = {"max_step": (0.45, 0.7), "spacing": (0.025, 0.05), "workers": (1, 2), "refine_breaks": (2, None),
            "refine": (None, 0), "min_step": (None, -0.7),
            "output": ("out/optimize/primitives.npz", "out/optimize/timing")}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--durations", type=float, nargs="*", default=None, metavar="SSP_S",
                        help="single-support durations [s], one library file each in the folder --output; alone: "
                             "the shipped " + " ".join(map(str, DEFAULT_DURATIONS_S)) + "; not given: one library "
                             "file over the OCP YAML's duration")
    parser.add_argument("--max-step", type=float, default=None,
                        help="largest step length [m]: 0.45 (the grid's end; 0.5 is infeasible), with --durations 0.7 "
                             "(the walk stops earlier at the first infeasible)")
    parser.add_argument("--spacing", type=float, default=None, help="step-length spacing [m]: 0.025, with "
                                                                    "--durations 0.05")
    parser.add_argument("--one-way", action="store_true",
                        help="ascending continuation only, in --workers chunks, instead of both directions")
    parser.add_argument("--workers", type=int, default=None,
                        help="solver processes: 1 (with --one-way: the chunks), with --durations 2 (each about 4 GB "
                             "while it holds a duration's solver)")
    parser.add_argument("--refine-breaks", type=int, default=None,
                        help="rounds of adding the midpoint of every interval where the optima change branch: 2 "
                             "(not with --durations)")
    parser.add_argument("--min-step", type=float, default=None,
                        help="with --durations: the longest backward step [m] (<= 0), -0.7: the time reversals of the "
                             "forward optima down to it (or, with --solve-backward, the backward walk's limit)")
    parser.add_argument("--solve-backward", action="store_true",
                        help="with --durations: solve the backward steps by their own continuation instead of "
                             "reversing the forward optima in time (the same optima: the OCP is time-reversal invariant)")
    parser.add_argument("--refine", type=int, default=None,
                        help="with --durations: bisections between the last feasible and the first infeasible k per "
                             "direction, 0")
    parser.add_argument("--output", default=None,
                        help="library file to write, out/optimize/primitives.npz (with --durations: the folder of "
                             "the files, out/optimize/timing); the shipped data is replaced only when named")
    parser.add_argument("--ocp-config", default=None, help="OCP YAML (default configs/ocp.yaml)")
    parser.add_argument("--ocp-set", action="append", default=[], metavar="KEY=VALUE",
                        help="override one OCP key, dotted for nested blocks, value parsed as YAML (repeatable; e.g. "
                             "shaping.pitch_max_rad=0.1745); with --durations after the shipped gait's "
                             + " ".join(SHIPPED_GAIT))
    parser.add_argument("--rigid", action="store_true",
                        help="the equivalent rigid robot (tau_m = tau + B ddq)")
    parser.add_argument("--write-only", action="store_true",
                        help="with --durations: solve nothing, write the files from <output>/timing.sweep.json of a "
                             "run that is still going or was stopped (same arguments); unfinished durations are "
                             "marked walk_complete: false")
    parser.add_argument("--no-plot", action="store_true", help="with --durations: no frontier.png")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_sweep_arguments(parser, workers=False)     # --ray, --resume; --workers is the one above


def ocp_overrides(settings: list[str], base: dict) -> dict:
    """``--ocp-set``'s :func:`~crunner_gym.config.dotted_overrides` of the OCP YAML mapping ``base``."""
    return dotted_overrides(settings, base, "--ocp-set")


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


def _settings(args: argparse.Namespace) -> dict:
    """Every option of :data:`DEFAULTS` resolved for the library asked for; InputError naming an
    option the other library's."""
    over = args.durations is not None
    out = {}
    for name, defaults in DEFAULTS.items():
        given, default = getattr(args, name), defaults[over]
        if default is None and given is not None:
            raise InputError(f"--{name.replace('_', '-')} is an option of the library "
                             f"{'over one duration' if over else 'over --durations'}")
        out[name] = default if given is None else given
    flags = {"--one-way": args.one_way} if over else {"--solve-backward": args.solve_backward,
                                                      "--write-only": args.write_only, "--no-plot": args.no_plot}
    for flag, on in flags.items():
        if on:
            raise InputError(f"{flag} is an option of the library {'over one duration' if over else 'over --durations'}")
    return out


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from optimization.library import Walk, generate

    s = _settings(args)
    overrides = ocp_overrides((SHIPPED_GAIT if args.durations is not None else []) + list(args.ocp_set),
                              load_yaml(args.ocp_config or DEFAULT_OCP_YAML))
    if args.rigid:
        overrides["actuation"] = "rigid"
    if args.durations is None:
        if not (s["spacing"] > 0 and s["max_step"] >= 0 and s["refine_breaks"] >= 0):
            raise SystemExit(f"--spacing must be > 0, --max-step and --refine-breaks >= 0, got "
                             f"{s['spacing']}, {s['max_step']}, {s['refine_breaks']}")
        if s["workers"] != 1 and not args.one_way:
            raise SystemExit("--workers splits the one-way sweep; with both directions (the default) the two "
                             "sweeps are the two processes: add --one-way or drop --workers")
        grid = np.round(np.arange(0.0, s["max_step"] + 0.5 * s["spacing"], s["spacing"]), 6)
        out = generate(grid, s["output"], workers=s["workers"], progress=not args.no_progress,
                       bidirectional=not args.one_way, refine_breaks=s["refine_breaks"], ocp_yaml=args.ocp_config,
                       ocp_overrides=overrides or None, ray=args.ray, resume=args.resume)
        return {"written": out["written"], "solved_m": out["solved"],
                "largest_feasible_m": max(out["solved"]) if out["solved"] else None,
                "infeasible": {f"{k:.3f}": v for k, v in out["infeasible"].items()},
                "sweep": out["sweep"], "failed": out["failed"], "success": not out["failed"]}
    durations = list(args.durations) or list(DEFAULT_DURATIONS_S)
    if not all(d > 0 for d in durations):
        raise InputError(f"--durations must be positive [s], got {durations}")
    if s["workers"] < 1:
        raise InputError(f"--workers must be >= 1, got {s['workers']}")
    walk = Walk(spacing_m=s["spacing"], max_step_m=s["max_step"], min_step_m=s["min_step"], refine=s["refine"],
                reverse_backward=not args.solve_backward)
    out = generate(walk, s["output"], durations_s=durations, workers=s["workers"], progress=not args.no_progress,
                   ocp_yaml=args.ocp_config, ocp_overrides=overrides, ray=args.ray, resume=args.resume,
                   write_only=args.write_only)
    front = out["frontier"]
    plot = None
    if front is not None and not args.no_plot:
        plot = str(plot_frontier(front, Path(s["output"]) / "frontier.png"))
    rows = (front or {"durations": {}})["durations"]
    return {"written": out["written"], "frontier_json": str(Path(s["output"]) / "frontier.json") if front else None,
            "frontier_png": plot,
            "frontier": {d: {"k_max_m": r["k_max_m"], "k_min_m": r["k_min_m"], "infeasible_m": r["infeasible_m"],
                             "walk_complete": r["walk_complete"]}
                         for d, r in rows.items()},
            "solve_time_s": out["solve_time_s"], "infeasible": out["infeasible"], "failed": out["failed"],
            "success": not out["failed"]}
