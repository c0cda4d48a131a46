"""``crunner env-bench``: env steps per second and real-time factor on one core, beside
Gymnasium's ``Walker2d-v5`` measured in the same run; ``--soak N``: N env steps with resets
and random pushes, reporting resident memory at start and end, non-finite observations and
errors.
"""

from __future__ import annotations

import argparse
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", default="CRunner-v0", help="env id (default %(default)s)")
    p.add_argument("--steps", type=int, default=200, help="env steps timed")
    p.add_argument("--control-rate", type=float, default=None, help="control_rate_hz of the env")
    p.add_argument("--soak", type=int, default=0, help="run a soak of this many env steps instead")
    p.add_argument("--max-episode-steps", type=int, default=None,
                   help="TimeLimit of the soak's episodes (default: the env's own, episode_s = 20 s)")
    p.add_argument("--random-actions", action="store_true",
                   help="soak with uniform random residuals (default: zero, the model-based system)")
    p.add_argument("--seed", type=int, default=0, help="seed of the resets, the random pushes and actions")


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    return float("nan")


def _make(env_id: str, **kwargs):
    """The env, its argument errors (e.g. a control rate that does not divide 1 kHz) as a usage error."""
    import gymnasium as gym

    try:
        return gym.make(env_id, **kwargs)
    except (TypeError, ValueError) as exc:
        raise SystemExit(f"crunner env-bench: {exc}") from exc


def _rate(env, steps: int, seed: int, action) -> tuple[float, float]:
    """(steps per s, simulated s per wall s) with zero or random actions, resetting as needed."""
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(action())
        if term or trunc:
            env.reset()
    wall = time.perf_counter() - t0
    return steps / wall, steps * env.unwrapped.dt / wall


def run(args: argparse.Namespace) -> dict:
    import gymnasium as gym
    import numpy as np

    import crunner_gym  # noqa: F401
    from crunner_gym.pushes import RandomPushes

    if args.steps <= 0 or args.soak < 0:
        raise SystemExit("--steps must be > 0 and --soak >= 0")
    kwargs = {} if args.control_rate is None else {"control_rate_hz": args.control_rate}
    if args.soak:
        if args.max_episode_steps is not None:
            kwargs["max_episode_steps"] = args.max_episode_steps
        env = _make(args.env, pushes=RandomPushes(interval_s=2.0), **kwargs)
        rss0, nonfinite, errors, resets, falls = _rss_mb(), 0, [], 0, 0
        rng = np.random.default_rng(args.seed)
        env.reset(seed=args.seed)
        t0 = time.perf_counter()
        for _ in range(args.soak):
            action = rng.uniform(-1, 1, 1) if args.random_actions else np.zeros(1)
            try:
                obs, _, term, trunc, _ = env.step(action.astype(np.float32))
            except Exception as exc:   # recorded, the soak goes on from a fresh episode
                errors.append(repr(exc)[:200])
                term, trunc, obs = True, False, np.zeros(1)
            nonfinite += int(not np.all(np.isfinite(obs)))
            falls += int(term)
            if term or trunc:
                resets += 1
                env.reset()
        return {"env": args.env, "soak_steps": args.soak, "wall_s": time.perf_counter() - t0,
                "rss_start_mb": rss0, "rss_end_mb": _rss_mb(), "nonfinite_obs": nonfinite, "errors": len(errors),
                "error_messages": errors[:5], "resets": resets, "falls": falls,
                "actions": "random" if args.random_actions else "zero"}
    env = _make(args.env, **kwargs)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    sps, rtf = _rate(env, args.steps, args.seed, lambda: zero)
    ref = gym.make("Walker2d-v5")
    ref.action_space.seed(args.seed)
    ref_sps, ref_rtf = _rate(ref, max(args.steps, 2000), args.seed, ref.action_space.sample)
    return {"env": args.env, "env_steps_per_s": sps, "env_rtf": rtf, "env_dt_s": env.unwrapped.dt,
            "walker2d_steps_per_s": ref_sps, "walker2d_rtf": ref_rtf, "walker2d_dt_s": ref.unwrapped.dt,
            "rtf_ratio_to_walker2d": rtf / ref_rtf}
