"""``crunner video``: an mp4 of the robot walking in one of the envs, rendered headless."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", default="CRunner-v0", help="env id (default %(default)s)")
    p.add_argument("--seconds", type=float, default=10.0, help="simulated time [s]")
    p.add_argument("--fps", type=int, default=25,
                   help="frames per second, the env's control rate: it must divide the 1 kHz physics rate")
    p.add_argument("--width", type=int, default=640, help="frame width [px]")
    p.add_argument("--height", type=int, default=400, help="frame height [px]")
    p.add_argument("--seed", type=int, default=0, help="seed of the env reset")
    p.add_argument("--out", default="out/video/crunner.mp4", help="mp4 file to write")


def run(args: argparse.Namespace) -> dict:
    from pathlib import Path

    import gymnasium as gym
    import imageio.v2 as imageio
    import numpy as np

    import crunner_gym  # noqa: F401  (registers the envs; headless GL)

    if not (args.seconds > 0 and args.fps > 0):
        raise SystemExit("--seconds and --fps must be > 0")
    try:        # one frame per env step; the env ends the episode after --seconds
        env = gym.make(args.env, control_rate_hz=float(args.fps), episode_s=float(args.seconds),
                       render_mode="rgb_array", width=args.width, height=args.height)
    except (TypeError, ValueError) as exc:
        raise SystemExit(f"crunner video: {exc}") from exc
    env.reset(seed=args.seed)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames, fell, truncated = 0, False, False
    tmp = out.with_name(f".{out.name}.tmp.mp4")
    with imageio.get_writer(tmp, fps=args.fps, macro_block_size=1) as writer:
        while not (fell or truncated):
            _, _, fell, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
            writer.append_data(env.render())
            frames += 1
    tmp.replace(out)            # a finished video only
    env.close()
    return {"path": str(out), "frames": frames, "seconds": env.unwrapped.sim.time, "fell": fell}
