"""``crunner train``: train a residual policy with PPO or SAC over an env's planner (:mod:`learning.training`).

With no arguments it trains the shipped policy's recipe (``learning/data/residual``): SAC on
the CoM damping alone (``CRunnerFootstepPush-v0``: the paper profile's inner loop;
``residuals: [damping]``), its block of ``configs/rl/sac.yml`` (15k env steps in one env), seed 2,
a held-out evaluation of 30 episodes every 2500 env steps. Hyperparameters from
``configs/rl/<algo>.yml`` (RL Baselines3 Zoo's layout; ``--hyperparams`` another file);
``--steps`` and ``--n-envs`` default to its ``n_timesteps`` and ``n_envs`` (PPO rounds the steps
up to whole rollouts: ``steps`` is what ran, ``steps_requested`` what was asked). Each run's
folder has the policy with its VecNormalize statistics, ``train.json``, the held-out evaluations (``evaluations.json``, every
``--eval-freq`` env steps on ``--eval-episodes`` seeds training never sees; 0: none), ``best/``,
``checkpoints/`` and TensorBoard logs in ``tb/`` (``tensorboard --logdir OUT``). ``curves.png``
in ``--out``: held-out return and push-recovery success versus env steps, with the zero
action's (the planner alone) on the same seeds dashed (``zero_eval`` in the JSON). Default
``--out`` is ``out/train``: the shipped policy in ``learning/data/residual`` is replaced only
when ``--out`` names that folder.

``--resume``: continue an interrupted run from its last checkpoint. ``--seeds N [N ...]``: one
run per seed, each a job of a sweep (:mod:`crunner_gym.sweep`) into ``--out``/seed_N
(``--workers`` local processes, default one per CPU, or ``--ray ADDRESS``); ``--out``/seeds.json
records each finished run, ``--resume`` skips those and continues the others from their
checkpoints; ``curves.png`` shows the mean and spread over the seeds and ``best_seed`` is the run
whose final policy did best on the held-out evaluation (success rate, then return)."""

from __future__ import annotations

import argparse
import platform
import shlex
from pathlib import Path

from learning.hyperparams import ALGOS

DEFAULT_ALGO, DEFAULT_ENV, DEFAULT_SEED = "sac", "CRunnerFootstepPush-v0", 2     # the shipped policy's recipe


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--algo", choices=ALGOS, default=DEFAULT_ALGO, help="SB3 algorithm")
    p.add_argument("--env", default=DEFAULT_ENV, help="env id")
    p.add_argument("--hyperparams", default=None, metavar="FILE",
                   help="hyperparameter YAML; unset: configs/rl/<algo>.yml")
    p.add_argument("--steps", type=int, default=None,
                   help="env steps, all envs together; unset: the file's n_timesteps")
    p.add_argument("--seed", type=int, default=None,
                   help=f"seed of the policy and the training episodes; unset: {DEFAULT_SEED}, the shipped policy's")
    p.add_argument("--seeds", type=int, nargs="+", default=None, metavar="N",
                   help="train one policy per seed, in parallel, into --out/seed_N (instead of --seed)")
    p.add_argument("--n-envs", type=int, default=None,
                   help="envs, each in its own process; unset: the file's n_envs")
    p.add_argument("--out", default="out/train", help="output folder")
    p.add_argument("--checkpoint-steps", type=int, default=2500, help="env steps between checkpoints")
    p.add_argument("--eval-freq", type=int, default=2500, help="env steps between held-out evaluations")
    p.add_argument("--eval-episodes", type=int, default=30,
                   help="held-out episodes per evaluation; 0: no held-out evaluation (and no curves)")
    p.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    from crunner_gym.sweep import add_arguments as add_sweep_arguments

    add_sweep_arguments(p.add_argument_group("with --seeds: where the runs go (--resume also for one run)"))


def _train_one(job: dict) -> dict:
    """One training run (in this process, or a sweep job): its figures (also in train.json)."""
    import torch

    from learning.training import train

    torch.set_num_threads(1)    # a small MLP: threads only contend with the simulation
    _, figures = train(job["algo"], job["env"], job["seed"], job["out"], total_steps=job["steps"],
                       n_envs=job["n_envs"], hyperparams_file=job["hyperparams"],
                       checkpoint_steps=job["checkpoint_steps"], eval_freq=job["eval_freq"],
                       eval_episodes=job["eval_episodes"], tensorboard=job["tensorboard"], resume=job["resume"],
                       progress_bar=job["progress"], command=job["command"])
    figures["node"] = platform.node()   # on a cluster without a shared --out: where the policy is
    return figures


def _zero_action_eval(job: dict) -> dict:
    """The zero action (the env's planner alone) on the held-out seeds the runs are evaluated on
    (in this process, or a sweep job beside the runs)."""
    from learning.hyperparams import load_hyperparams
    from learning.rollouts import EVAL_SEED0, evaluate

    env_kwargs = load_hyperparams(job["algo"], job["env"], job["hyperparams"])["env_kwargs"]
    return evaluate(job["env"], None, job["eval_episodes"], EVAL_SEED0, env_kwargs,
                    progress="zero action, held-out" if job.get("progress") else None)


def _zero_job(args, progress: bool = False) -> dict:
    """The parameters of :func:`_zero_action_eval` for the command's run(s)."""
    return {"algo": args.algo, "env": args.env, "hyperparams": args.hyperparams, "eval_episodes": args.eval_episodes,
            "progress": progress}


def _job(args, seed: int, out: Path, progress: bool) -> dict:
    command = (f"crunner train --algo {args.algo} --env {args.env} --seed {seed} --out {shlex.quote(str(out))}"
               + "".join(f" --{name.replace('_', '-')} {v}" for name, v in
                         (("steps", args.steps), ("n_envs", args.n_envs), ("hyperparams", args.hyperparams),
                          ("checkpoint_steps", args.checkpoint_steps), ("eval_freq", args.eval_freq),
                          ("eval_episodes", args.eval_episodes))
                         if v is not None))
    return {"algo": args.algo, "env": args.env, "seed": seed, "out": str(out), "steps": args.steps,
            "n_envs": args.n_envs, "hyperparams": args.hyperparams, "checkpoint_steps": args.checkpoint_steps,
            "eval_freq": args.eval_freq, "eval_episodes": args.eval_episodes,
            "tensorboard": not args.no_tensorboard, "resume": bool(args.resume), "progress": progress,
            "command": command}


def run(args: argparse.Namespace) -> dict:
    import importlib.util

    from crunner_gym.errors import InputError
    from learning.curves import learning_curves
    from learning.hyperparams import load_hyperparams

    for name in ("steps", "n_envs"):
        if getattr(args, name) is not None and getattr(args, name) <= 0:
            raise InputError(f"--{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")
    for name in ("checkpoint_steps", "eval_freq"):
        if getattr(args, name) <= 0:
            raise InputError(f"--{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")
    if args.eval_episodes < 0:
        raise InputError(f"--eval-episodes must be >= 0 (0: no held-out evaluation), got {args.eval_episodes}")
    load_hyperparams(args.algo, args.env, args.hyperparams)     # a bad file or env id: named before any work
    if not args.no_tensorboard and importlib.util.find_spec("tensorboard") is None:
        raise InputError("TensorBoard logging needs the tensorboard package (pip install tensorboard, "
                         "part of the [learning] extra); install it or pass --no-tensorboard")
    evaluated = args.eval_episodes > 0
    out = Path(args.out).resolve()      # a sweep's workers do not share this working folder
    if args.seeds is None:
        if args.ray is not None or args.workers is not None:
            raise InputError("--workers and --ray place the runs of --seeds; one --seed runs here")
        seed = DEFAULT_SEED if args.seed is None else args.seed
        figures = _train_one(_job(args, seed, out, progress=not args.no_progress))
        if evaluated:
            figures["zero_eval"] = _zero_action_eval(_zero_job(args, progress=not args.no_progress))
            figures["curves"] = learning_curves({f"seed {seed}": out}, out / "curves.png",
                                                f"{args.algo.upper()} on {args.env}", figures["zero_eval"])
        return figures
    if args.seed is not None:
        raise InputError("--seed and --seeds: give one of them")
    if len(set(args.seeds)) != len(args.seeds):
        raise InputError(f"--seeds {args.seeds}: a seed twice")
    from crunner_gym.sweep import Job, Runner, job_id, options_from_args, report

    jobs = [Job(job_id(seed=s), _train_one, _job(args, s, out / f"seed_{s}", progress=False)) for s in args.seeds]
    zero = [Job(job_id(run="zero-action"), _zero_action_eval, _zero_job(args), weight=0.1)] if evaluated else []
    context = {"command": "train", "algo": args.algo, "env": args.env, "steps": args.steps, "n_envs": args.n_envs,
               "hyperparams": args.hyperparams, "eval_freq": args.eval_freq, "eval_episodes": args.eval_episodes}
    with Runner(options_from_args(args, progress=not args.no_progress), results=out / "seeds.json",
                context=context, desc="training runs", unit="run") as runner:
        outcome = runner.run(jobs + zero)
    runs = {j.params["seed"]: outcome.results[j.id] for j in jobs if j.id in outcome.results}
    result = {"algo": args.algo, "env": args.env, "seeds": args.seeds, "out": str(out),
              "runs": list(runs.values()), "results": str(out / "seeds.json"), **report(outcome)}
    if runs and evaluated:
        rank = lambda s: (runs[s]["final_eval"]["success_rate"], runs[s]["final_eval"]["mean_return"])  # noqa: E731
        best = max(runs, key=rank)
        zero_eval = outcome.results.get(zero[0].id)
        result.update(best_seed=best, best_policy=runs[best]["policy"], zero_eval=zero_eval,
                      curves=learning_curves({f"seed {s}": out / f"seed_{s}" for s in runs}, out / "curves.png",
                                             f"{args.algo.upper()} on {args.env}, {len(runs)} seeds", zero_eval))
    return result
