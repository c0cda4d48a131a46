"""Env-rollout helpers shared by the env tests (imported like ``oracle_tick``)."""

import copy

from gymnasium.utils.env_checker import data_equivalence


def run(env, actions):
    """(obs, reward, terminated, truncated, info) of each step, stopping at the episode's end."""
    out = []
    for a in actions:
        out.append(copy.deepcopy(env.step(a)))
        if out[-1][2] or out[-1][3]:
            break
    return out


def same(a, b):
    """Step results equal bit for bit (observations, rewards, flags, every info value)."""
    return len(a) == len(b) and all(data_equivalence(x, y, exact=True) for x, y in zip(a, b))
