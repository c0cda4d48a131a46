"""``crunner evaluate``: a residual policy (:mod:`learning.policy`) versus the zero action (the
env's planner alone) on the same episode seeds: mean return, falls, mean CoM distance walked and
speed, actuator-limit ticks;
on the env the policy was trained on, with the keywords it was trained with (its run's
``train.json``: ``env``, ``hyperparams.env_kwargs``), unless ``--env`` names another with the
same observation and action shapes (then with that env's defaults). ``--env-set KEY=VALUE``
changes one of those keywords (dotted into a mapping, the value parsed as YAML; a ``library`` or
``generator`` path relative to the working folder), e.g. a
push-trained policy walking undisturbed on its own action scales: ``--env-set pushes=null
--env-set episode_s=20``.

The episodes are a sweep (:mod:`crunner_gym.sweep`), one job per (controller, seed), each on a
fresh env: ``--workers`` local processes (default one per CPU), or ``--ray ADDRESS`` on a Ray
cluster; every episode goes into ``--out``/episodes.json as it ends, ``--resume`` goes on from
there after an interruption; an episode that fails twice (raises) is listed in ``failed`` (the
means are then over the episodes that ran, ``episodes_complete`` is false) and the command exits
1. Whether the policy or the zero action kept the robot up is ``policy_success_rate`` /
``zero_success_rate`` (episodes without a fall)."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", default=None, help="SB3 zip of the policy; unset: the shipped one")
    p.add_argument("--env", default=None, help="env id; unset: the one the policy was trained on, its "
                                                "train.json's")
    p.add_argument("--env-set", action="append", default=[], metavar="KEY=VALUE",
                   help="change one gym.make keyword of the episodes (dotted into a mapping, value parsed as YAML), "
                        "e.g. pushes=null; repeatable")
    p.add_argument("--episodes", type=int, default=10, help="episodes per controller")
    p.add_argument("--seed", type=int, default=100, help="seed of the first episode; episode k uses seed + k")
    p.add_argument("--out", default="out/evaluate", help="folder for episodes.json (the results)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from crunner_gym.sweep import add_arguments as add_sweep_arguments

    add_sweep_arguments(p)


def _episode(policy, job: dict) -> dict:
    """One episode (a sweep job) of the policy or of the zero action, on the job's env with its
    keywords (as train.json keeps them)."""
    import torch

    from learning.hyperparams import env_kwargs_from_mapping
    from learning.policy import act
    from learning.rollouts import episode

    torch.set_num_threads(1)
    kwargs = env_kwargs_from_mapping("train.json: hyperparams.env_kwargs", job["env_kwargs"])
    model = policy.get() if job["controller"] == "policy" else None
    return episode(job["env"], None if model is None else (lambda obs: act(model, obs)), job["seed"], kwargs)


def run(args: argparse.Namespace) -> dict:
    import functools
    import hashlib
    from pathlib import Path

    from crunner_gym.config import dotted_overrides
    from crunner_gym.errors import InputError
    from crunner_gym.sweep import Job, Runner, job_id, options_from_args, report
    from learning.hyperparams import PATH_KEYWORDS, jsonable_env_kwargs
    from learning.policy import (SHIPPED_POLICY, PolicyFromBytes, check_policy_env, load_policy, policy_env,
                                 policy_env_kwargs, policy_files)
    from learning.rollouts import SUMMARY_KEYS, summarize

    path = str(SHIPPED_POLICY if args.policy is None else args.policy)
    if args.episodes <= 0:
        raise InputError(f"--episodes must be > 0, got {args.episodes}")
    try:
        policy = load_policy(path)       # a missing or foreign file is named before any episode runs
    except (FileNotFoundError, ValueError) as e:
        raise InputError(str(e)) from e
    env_id = args.env if args.env is not None else policy_env(path)
    # the training keywords, as train.json has them (JSON: a sweep job's parameters travel as JSON)
    kwargs = jsonable_env_kwargs(policy_env_kwargs(path)) if args.env is None else {}
    typed = dotted_overrides(args.env_set, kwargs, "--env-set")
    # a path typed here is this folder's (a relative one in train.json is the project's)
    typed = {k: str(Path(v).resolve()) if k in PATH_KEYWORDS and isinstance(v, str) else v for k, v in typed.items()}
    kwargs = {**kwargs, **typed}
    check_policy_env(policy, env_id, kwargs)    # a bad keyword or value: named before any episode
    files = policy_files(path)
    jobs = {who: [Job(job_id(controller=who, seed=args.seed + k), _episode,
                      {"controller": who, "seed": args.seed + k, "env": env_id, "env_kwargs": kwargs})
                  for k in range(args.episodes)] for who in ("policy", "zero")}
    out = Path(args.out)
    context = {"command": "evaluate", "env": env_id, "env_kwargs": kwargs, "policy": path,
               "policy_sha256": hashlib.sha256(files["policy.zip"]).hexdigest()[:16]}
    with Runner(options_from_args(args, progress=not args.no_progress), state=functools.partial(PolicyFromBytes, files),
                results=out / "episodes.json", context=context, desc="episodes", unit="episode") as runner:
        outcome = runner.run(jobs["policy"] + jobs["zero"])
    figures = {}
    for who, js in jobs.items():
        done = [outcome.results[j.id] for j in js if j.id in outcome.results]
        summary = summarize(done) if done else dict.fromkeys(SUMMARY_KEYS)
        figures.update({f"{who}_{k}": v for k, v in summary.items()})
    # the sweep's "success" (every job ran) renamed: beside the success rates it reads as the policy's
    ran = report(outcome)
    ran["episodes_complete"] = ran.pop("success")
    return {"env": env_id, "env_kwargs": kwargs, "episodes": args.episodes, "seed": args.seed, "policy": path, **figures,
            "results": str(out / "episodes.json"), **ran}
