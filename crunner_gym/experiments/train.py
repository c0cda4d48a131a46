"""``crunner train``: train the PPO residual on step placement (:mod:`learning.residual`) and save
it as an SB3 zip, with ``train.json`` (command, seed, steps, wall time) beside it, into ``--out``
(default ``out/train``; the shipped policy in ``learning/data/residual`` is replaced only when
``--out`` names that folder)."""

from __future__ import annotations

import argparse
import json
import shlex


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", default="CRunnerPush-v0", help="env id (default %(default)s)")
    p.add_argument("--steps", type=int, default=25000, help="env steps, all envs together (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the policy and the episodes")
    p.add_argument("--n-envs", type=int, default=2, help="envs in the DummyVecEnv (default %(default)s)")
    p.add_argument("--out", default="out/train", help="output folder")
    p.add_argument("--checkpoint-steps", type=int, default=2000, help="env steps between checkpoints")
    p.add_argument("--tensorboard", default=None, metavar="DIR", help="TensorBoard log folder (needs tensorboard)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> dict:
    import torch

    from pathlib import Path

    from crunner_gym.io import write_text_atomic
    from learning.residual import train

    torch.set_num_threads(1)    # a tiny MLP: threads only contend with the simulation
    out = args.out
    try:
        _, figures = train(args.env, args.steps, args.seed, args.n_envs, out, checkpoint_steps=args.checkpoint_steps,
                           tensorboard_dir=args.tensorboard, progress_bar=not args.no_progress)
    except (ValueError, RuntimeError) as e:
        raise SystemExit(str(e))
    figures["command"] = (f"crunner train --env {args.env} --steps {args.steps} --seed {args.seed} "
                          f"--n-envs {args.n_envs} --checkpoint-steps {args.checkpoint_steps}"
                          + f" --out {shlex.quote(str(args.out))}")
    write_text_atomic(json.dumps(figures, indent=1), Path(out) / "train.json")
    return figures
