"""``crunner train``: train the PPO residual on step placement (:mod:`learning.residual`) and save
it as an SB3 zip, with ``train.json`` (command, seed, steps, wall time) beside it, into ``--out``
(default ``out/train``; the shipped policy in ``learning/data/residual`` is replaced only when
``--out`` names that folder).

``--seeds N [N ...]``: one training run per seed, each a job of a sweep (:mod:`crunner_gym.sweep`)
into its own subfolder ``--out``/seed_N: ``--workers`` local processes (default one per CPU), or
``--ray ADDRESS`` on a Ray cluster; ``--out``/seeds.json records each finished run, ``--resume``
skips those (an interrupted run starts over: a PPO run is not resumed mid-way); a run that fails
twice is listed in ``failed`` and the command exits 1."""

from __future__ import annotations

import argparse
import json
import platform
import shlex


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", default="CRunnerPush-v0", help="env id (default %(default)s)")
    p.add_argument("--steps", type=int, default=25000, help="env steps, all envs together (default %(default)s)")
    p.add_argument("--seed", type=int, default=None, help="seed of the policy and the episodes (default 0)")
    p.add_argument("--seeds", type=int, nargs="+", default=None, metavar="N",
                   help="train one policy per seed, in parallel, into --out/seed_N (instead of --seed)")
    p.add_argument("--n-envs", type=int, default=2, help="envs in the DummyVecEnv (default %(default)s)")
    p.add_argument("--out", default="out/train", help="output folder")
    p.add_argument("--checkpoint-steps", type=int, default=2000, help="env steps between checkpoints")
    p.add_argument("--tensorboard", default=None, metavar="DIR", help="TensorBoard log folder (needs tensorboard)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from crunner_gym.sweep import add_arguments as add_sweep_arguments

    add_sweep_arguments(p.add_argument_group("with --seeds: where the runs go"))


def _command(args, seed: int, out) -> str:
    return (f"crunner train --env {args.env} --steps {args.steps} --seed {seed} "
            f"--n-envs {args.n_envs} --checkpoint-steps {args.checkpoint_steps}"
            + f" --out {shlex.quote(str(out))}")


def _train_one(job: dict) -> dict:
    """One training run (in this process, or a sweep job): the figures, also in out/train.json."""
    import torch

    from pathlib import Path

    from crunner_gym.io import write_text_atomic
    from learning.residual import train

    torch.set_num_threads(1)    # a tiny MLP: threads only contend with the simulation
    _, figures = train(job["env"], job["steps"], job["seed"], job["n_envs"], job["out"],
                       checkpoint_steps=job["checkpoint_steps"], tensorboard_dir=job["tensorboard"],
                       progress_bar=job["progress"])
    figures["command"] = job["command"]
    figures["node"] = platform.node()   # on a cluster without a shared --out: where the policy is
    write_text_atomic(json.dumps(figures, indent=1), Path(job["out"]) / "train.json")
    return figures


def _job(args, seed: int, out, progress: bool) -> dict:
    from pathlib import Path

    tb = args.tensorboard
    if tb is not None and args.seeds is not None:
        tb = str(Path(tb) / f"seed_{seed}")
    return {"env": args.env, "steps": args.steps, "seed": seed, "n_envs": args.n_envs, "out": str(out),
            "checkpoint_steps": args.checkpoint_steps, "tensorboard": tb, "progress": progress,
            "command": _command(args, seed, out)}


def run(args: argparse.Namespace) -> dict:
    from pathlib import Path

    from crunner_gym.errors import InputError

    if args.seeds is None:
        if args.ray is not None or args.resume or args.workers is not None:
            raise InputError("--workers, --ray and --resume place the runs of --seeds; one --seed runs here")
        seed = 0 if args.seed is None else args.seed
        try:
            return _train_one(_job(args, seed, args.out, progress=not args.no_progress))
        except (ValueError, RuntimeError) as e:
            raise SystemExit(str(e))
    if args.seed is not None:
        raise InputError("--seed and --seeds: give one of them")
    if len(set(args.seeds)) != len(args.seeds):
        raise InputError(f"--seeds {args.seeds}: a seed twice")
    if args.steps <= 0 or args.n_envs <= 0 or args.checkpoint_steps <= 0:
        raise InputError(f"--steps, --n-envs and --checkpoint-steps must be > 0, got "
                         f"{args.steps}, {args.n_envs}, {args.checkpoint_steps}")
    import importlib.util

    if args.tensorboard is not None and importlib.util.find_spec("tensorboard") is None:
        raise InputError("--tensorboard needs the tensorboard package (pip install tensorboard); "
                         "it is not installed: train without it or install it")
    from crunner_gym.sweep import Job, Runner, job_id, options_from_args, report

    out = Path(args.out).resolve()      # the workers' working folder is not this one
    jobs = [Job(job_id(seed=s), _train_one, _job(args, s, out / f"seed_{s}", progress=False)) for s in args.seeds]
    context = {"command": "train", "env": args.env, "steps": args.steps, "n_envs": args.n_envs,
               "checkpoint_steps": args.checkpoint_steps}
    with Runner(options_from_args(args, progress=not args.no_progress), results=out / "seeds.json",
                context=context, desc="training runs", unit="run") as runner:
        outcome = runner.run(jobs)
    return {"env": args.env, "seeds": args.seeds, "steps": args.steps, "out": str(out),
            "runs": [outcome.results[j.id] for j in jobs if j.id in outcome.results],
            "results": str(out / "seeds.json"), **report(outcome)}
