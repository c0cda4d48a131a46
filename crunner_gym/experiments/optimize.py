"""`crunner optimize`: regenerate the walking-primitive library (paper sec. IV).

Solves the walking OCP on a grid of step lengths by continuation: an ascending
and a descending sweep at once, keeping the cheaper optimum per step length (or,
with ``--one-way``, ascending only, in parallel over contiguous chunks of the
grid), then ``--refine-breaks`` rounds of bisecting the intervals where the
optima jump to another branch. The defaults made the shipped library (about
17 min on 2 cores); it is written atomically to ``--output`` (``out/optimize/primitives.npz``:
the shipped ``optimization/data/primitives.npz`` is replaced only when named).

``--ocp-set KEY=VALUE`` (repeatable) changes one key of the OCP YAML, dotted for nested
blocks, the value read as YAML: e.g. ``--ocp-set shaping.pitch_max_rad=0.1745`` for a
trunk-pitch band of 10 degrees (issue [fidelity] items 3-4).
"""

from __future__ import annotations

import argparse

from crunner_gym.config import dotted_overrides, load_yaml
from crunner_gym.errors import InputError
from crunner_gym.primitives.ocp_config import DEFAULT_OCP_YAML
from crunner_gym.sweep import add_arguments as add_sweep_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--max-step", type=float, default=0.45,
                        help="largest step length on the grid [m] (the shipped library: 0.45; 0.5 is infeasible)")
    parser.add_argument("--spacing", type=float, default=0.025, help="grid spacing of the step length [m]")
    parser.add_argument("--one-way", action="store_true",
                        help="ascending continuation only, in --workers chunks, instead of both directions")
    parser.add_argument("--workers", type=int, default=1, help="with --one-way: parallel solver processes")
    parser.add_argument("--refine-breaks", type=int, default=2,
                        help="rounds of adding the midpoint of every interval where the optima change branch")
    parser.add_argument("--output", default="out/optimize/primitives.npz",
                        help="library file to write (the shipped optimization/data/primitives.npz is replaced only "
                             "when named)")
    parser.add_argument("--ocp-config", default=None, help="OCP YAML (default configs/ocp.yaml)")
    parser.add_argument("--ocp-set", action="append", default=[], metavar="KEY=VALUE",
                        help="override one OCP key, dotted for nested blocks, value parsed as YAML "
                             "(repeatable; e.g. shaping.pitch_max_rad=0.1745)")
    parser.add_argument("--rigid", action="store_true",
                        help="the equivalent rigid robot (tau_m = tau + B ddq)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_sweep_arguments(parser, workers=False)     # --ray, --resume; --workers is the one above


def ocp_overrides(settings: list[str], base: dict) -> dict:
    """``--ocp-set``'s :func:`~crunner_gym.config.dotted_overrides` of the OCP YAML mapping ``base``."""
    return dotted_overrides(settings, base, "--ocp-set")


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from optimization.library import generate

    if not (args.spacing > 0 and args.max_step >= 0 and args.refine_breaks >= 0):
        raise SystemExit(f"--spacing must be > 0, --max-step and --refine-breaks >= 0, got "
                         f"{args.spacing}, {args.max_step}, {args.refine_breaks}")
    if args.workers != 1 and not args.one_way:
        raise SystemExit("--workers splits the one-way sweep; with both directions (the default) the two "
                         "sweeps are the two processes: add --one-way or drop --workers")
    grid = np.round(np.arange(0.0, args.max_step + 0.5 * args.spacing, args.spacing), 6)
    overrides = ocp_overrides(args.ocp_set, load_yaml(args.ocp_config or DEFAULT_OCP_YAML))
    if args.rigid:
        overrides["actuation"] = "rigid"
    out = generate(grid, args.output, workers=args.workers, progress=not args.no_progress,
                   bidirectional=not args.one_way, refine_breaks=args.refine_breaks,
                   ocp_yaml=args.ocp_config, ocp_overrides=overrides or None,
                   ray=args.ray, resume=args.resume)
    return {"written": out["written"], "solved_m": out["solved"],
            "largest_feasible_m": max(out["solved"]) if out["solved"] else None,
            "infeasible": {f"{k:.3f}": v for k, v in out["infeasible"].items()},
            "sweep": out["sweep"], "failed": out["failed"], "success": not out["failed"]}
