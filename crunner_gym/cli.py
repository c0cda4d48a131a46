"""The ``crunner`` command line: one subcommand per experiment.

Each subcommand lives in a module exposing ``add_arguments(parser)`` and
``run(args) -> dict``; the dict is the experiment's figures. With ``--json``
the command prints exactly one JSON object (the dict), otherwise a readable
summary. Command modules keep heavy imports (torch, casadi) inside ``run``,
so building the parser stays cheap.

Exit status: 0; 1 when the result says ``"success": false`` (e.g. ``walk`` fell or did not
reach its distance) or lists ``"failed"`` sweep jobs (the JSON is printed all the same); 2 for bad input (a
:class:`~crunner_gym.errors.InputError`: a missing or corrupt file, an invalid
configuration), printed as one line on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

import numpy as np

from crunner_gym.errors import InputError

# subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "model": ("crunner_gym.experiments.model", "write the MJCF the simulation uses"),
    "hold": ("crunner_gym.experiments.hold", "stand under motor position hold and report what was measured"),
    "bench": ("crunner_gym.experiments.bench", "benchmark raw mj_step of the full model"),
    "optimize": ("crunner_gym.experiments.optimize",
                 "regenerate the walking-primitive library (OCP over step length; --durations: x step duration)"),
    "primitives": ("crunner_gym.experiments.primitives", "list the shipped walking primitives or sample one step"),
    "rigid-compare": ("crunner_gym.experiments.rigid_compare", "replay SEA- and rigid-optimal primitives on the SEA robot"),
    "stiffness": ("crunner_gym.experiments.stiffness_report", "intrinsic stiffness, K_x,opt and biarticulation figures (eq. 25-37)"),
    "plan-bench": ("crunner_gym.experiments.plan_bench", "solve-time distribution of the MPC step planner"),
    "env-bench": ("crunner_gym.experiments.env_bench", "env speed beside Walker2d-v5; --soak: long run with pushes"),
    "seesaw": ("crunner_gym.experiments.seesaw", "experiment 2: walking over the unmodelled see-saw"),
    "push-eval": ("crunner_gym.experiments.push_eval", "push recovery while walking: success rate vs impulse per controller"),
    "push-trace": ("crunner_gym.experiments.push_trace", "one push-recovery trial drawn: CoM, capture point, CoP, forces, pitch, failure cause"),
    "video": ("crunner_gym.experiments.video", "an mp4 of the robot walking in an env, rendered headless"),
    "walk": ("crunner_gym.experiments.walk", "experiment 1: flat walking, cost of transport, Fig. 5-8"),
    "learn": ("crunner_gym.experiments.learn", "retrain the GP and NN primitive generators, or --evaluate them on held-out steps"),
    "train": ("crunner_gym.experiments.train", "train a residual policy (SAC or PPO, configs/rl/) over the model-based controller; no arguments: the shipped policy's recipe"),
    "evaluate": ("crunner_gym.experiments.evaluate", "a residual policy versus the zero action (the planner alone) on the same seeds"),
    "stand": ("crunner_gym.experiments.stand", "balance in double and single support, then pushes, through the SEA inner loop"),
    "gait-variants": ("crunner_gym.experiments.gait_variants", "posture, CoM motion, stance load and CoT of primitive libraries"),
}


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    return obj


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends an option's default to its help unless the help already says it, or the
    default is nothing to say (None, False: a flag)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        help_ = action.help or ""
        if "(default" in help_ or action.default in (None, False, argparse.SUPPRESS):
            return help_
        return super()._get_help_string(action)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; only ``command``'s module is imported to add its arguments."""
    parser = argparse.ArgumentParser(prog="crunner", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_,
                           formatter_class=_HelpFormatter)
        p.add_argument("--json", action="store_true", help="print one JSON object with the figures")
        p.set_defaults(_module=module)
        if name == command:
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    command = next((a for a in argv if a in COMMANDS), None)
    args = build_parser(command).parse_args(argv)
    try:
        result = _jsonable(importlib.import_module(args._module).run(args))
    except InputError as exc:
        print(f"crunner {args.command}: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")
    return 0 if result.get("success", True) and not result.get("failed") else 1


if __name__ == "__main__":
    sys.exit(main())
