"""`crunner primitives`: list the shipped walking primitives, or sample one step.

``crunner primitives --json`` lists step_length_m, cost, max_violation (and more)
per entry; ``--sample K --dt 0.001 --json`` prints one sampled step: t, q, dq,
ddq, tau, theta, dtheta, tau_m and the per-foot wrench [f_x, f_z, tau_y]
(right, left), so that anyone can check a primitive independently.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sample", type=float, default=None, metavar="STEP_LENGTH",
                        help="sample the primitive with this step length [m]")
    parser.add_argument("--dt", type=float, default=0.001, help="sampling interval [s]")
    parser.add_argument("--library", default=None, help="library file (default: the shipped one)")


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from crunner_gym.paths import PRIMITIVE_LIBRARY
    from crunner_gym.primitives.library import PrimitiveLibrary

    try:
        lib = PrimitiveLibrary(args.library or PRIMITIVE_LIBRARY)
        prim = None if args.sample is None else lib.primitive(args.sample)
    except ValueError as exc:          # LibraryFormatError, ConfigError, unknown step length
        raise SystemExit(f"crunner primitives: {exc}") from None
    if prim is None:
        return {"library": str(lib.path), "format_version": lib.meta["version"],
                "duration_s": lib.par.duration_s, "entries": lib.entries()}
    if not args.dt > 0:
        raise SystemExit(f"--dt must be > 0, got {args.dt}")
    n = int(np.floor(prim.duration_s / args.dt + 1e-9))
    s = prim.evaluate(np.arange(n + 1) * args.dt)
    keys = ("t", "q", "dq", "ddq", "tau", "theta", "dtheta", "tau_m", "wrench")
    return {"step_length_m": prim.step_length_m, "units": {"t": "s", "q": "rad", "dq": "rad/s", "ddq": "rad/s^2",
            "tau": "N m", "theta": "rad", "dtheta": "rad/s", "tau_m": "N m", "wrench": "[N, N, N m] per foot (r, l)"},
            "base": {"y": s["y"][:, :3], "dy": s["dy"][:, :3], "ddy": s["ddy"][:, :3]},
            **{k: s[k] for k in keys}}
