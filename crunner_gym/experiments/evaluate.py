"""``crunner evaluate``: a residual policy (:mod:`learning.residual`) versus the zero action (the
env's planner alone) on the same episode seeds: mean return, falls, mean CoM distance walked."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", default=None, help="SB3 zip of the policy (default the shipped one)")
    p.add_argument("--env", default="CRunnerPush-v0", help="env id (default %(default)s)")
    p.add_argument("--episodes", type=int, default=10, help="episodes per controller (default %(default)s)")
    p.add_argument("--seed", type=int, default=100, help="seed of the first episode; episode k uses seed + k")


def run(args: argparse.Namespace) -> dict:
    import numpy as np
    import torch

    from learning.residual import SHIPPED_POLICY, act, evaluate, load_policy

    torch.set_num_threads(1)
    path = SHIPPED_POLICY if args.policy is None else args.policy
    try:
        model = load_policy(path)
        policy = evaluate(args.env, lambda obs: act(model, obs), args.episodes, args.seed)
    except (FileNotFoundError, ValueError) as e:
        raise SystemExit(str(e))
    zero = evaluate(args.env, lambda obs: np.zeros(1, dtype=np.float32), args.episodes, args.seed)
    return {"env": args.env, "episodes": args.episodes, "seed": args.seed, "policy": str(path),
            **{f"policy_{k}": v for k, v in policy.items()}, **{f"zero_{k}": v for k, v in zero.items()}}
