"""Episodes of a residual policy (or of the zero action, the env's planner alone) and their
summary: mean return, falls, success rate, distance and speed walked, actuator-limit ticks.

:data:`EVAL_SEED0`: the first of the held-out episode seeds a training run evaluates on
(``EVAL_SEED0 + j``; training resets its envs to ``seed + i`` only).
"""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import crunner_gym  # noqa: F401  (registers the ids)

EVAL_SEED0 = 1_000_000
SUMMARY_KEYS = ("mean_return", "falls", "success_rate", "mean_distance_m", "mean_speed_mps", "limit_ticks")


def episode(env_id: str, policy: Callable[[np.ndarray], np.ndarray] | None, seed: int,
            env_kwargs: dict | None = None) -> dict:
    """Roll ``policy`` (observation -> action; None: the zero action, the env's planner alone) for
    one episode of a fresh env reset with ``seed`` (the env ends it: a fall, or ``episode_s``
    seconds): {"return", "fell", "distance_m" (CoM), "speed_mps" (the distance over the simulated
    time), "limit_ticks" (ticks at an actuator limit, the env's ``limit_counts`` summed)}. A fresh
    env per episode: the figures of a seed do not depend on the episodes run before it (nor, in a
    sweep, on which worker ran it)."""
    env = gym.make(env_id, **(env_kwargs or {}))
    if policy is None:
        zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        policy = lambda obs: zero  # noqa: E731
    try:
        obs, info = env.reset(seed=seed)
        x0_m, total = info["com_x_m"], 0.0
        terminated = truncated = False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += reward
    finally:
        env.close()
    distance_m = float(info["com_x_m"] - x0_m)
    return {"return": float(total), "fell": bool(terminated), "distance_m": distance_m,
            "speed_mps": distance_m / info["time_s"] if info["time_s"] > 0 else 0.0,
            "limit_ticks": int(sum(info["limit_counts"].values()))}


def summarize(episodes: list[dict]) -> dict:
    """:data:`SUMMARY_KEYS`: mean return, falls, success rate (no fall), mean CoM distance walked [m],
    mean speed [m/s] and the limit ticks summed over the episodes, of :func:`episode` results (the last two where
    the results have them: an episodes.json of an older run has not)."""
    if not episodes:
        raise ValueError("no episodes to summarize")
    falls = sum(int(e["fell"]) for e in episodes)
    measured = all("speed_mps" in e and "limit_ticks" in e for e in episodes)
    return {"mean_return": float(np.mean([e["return"] for e in episodes])), "falls": falls,
            "success_rate": 1.0 - falls / len(episodes),
            "mean_distance_m": float(np.mean([e["distance_m"] for e in episodes])),
            "mean_speed_mps": float(np.mean([e["speed_mps"] for e in episodes])) if measured else None,
            "limit_ticks": int(sum(e["limit_ticks"] for e in episodes)) if measured else None}


def evaluate(env_id: str, policy: Callable[[np.ndarray], np.ndarray] | None, episodes: int, seed: int,
             env_kwargs: dict | None = None, progress: str | None = None) -> dict:
    """Roll ``policy`` (observation -> action; None: the zero action) for one episode on each seed
    ``seed .. seed+episodes-1`` (:func:`episode`) and :func:`summarize` them; ``progress``: the
    label of a progress bar over the episodes (None: no bar)."""
    if episodes <= 0:
        raise ValueError(f"episodes must be > 0, got {episodes}")
    seeds = range(seed, seed + episodes)
    bar = tqdm(seeds, desc=progress, unit="episode", leave=False) if progress is not None else seeds
    return summarize([episode(env_id, policy, s, env_kwargs) for s in bar])
