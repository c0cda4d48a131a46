"""``crunner video``: an mp4 of the robot walking in one of the envs, rendered headless, true to
simulated time: a per-tick env (``CRunner*-v2``) runs at ``--fps`` (one frame per env step), a
footstep env (``CRunnerFootstep*-v2``) collects frames at ``--fps`` inside each decision
(``render_mode="rgb_array_list"``). The actions are zero (the model-based system), or a trained
policy's (``--policy``: by default on the env id and residuals it was trained with, its train.json's)."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", default=None,
                   help="env id, per-tick or footstep (None: the --policy's own, else CRunner-v5)")
    p.add_argument("--policy", default=None,
                   help="a trained policy (policy.zip) to act; default: the zero action. A per-tick policy's "
                        "control rate is --fps")
    p.add_argument("--residuals", nargs="+", default=None,
                   help="the env's residuals (landing, timing, damping) (None: the --policy's on its own env, "
                        "else the id's)")
    p.add_argument("--seconds", type=float, default=10.0, help="simulated time [s]")
    p.add_argument("--fps", type=int, default=25,
                   help="frames per second of simulated time (a per-tick env's control rate); it must divide the "
                        "1 kHz physics rate")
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
    from crunner_gym.envs import ENV_IDS, FOOTSTEP_ENV_IDS, PREVIOUS_ENV_IDS, REGISTERED_ENV_IDS
    from crunner_gym.errors import InputError

    if not (args.seconds > 0 and args.fps > 0):
        raise InputError("--seconds and --fps must be > 0")
    env_id, residuals, trained = args.env or ENV_IDS[0], args.residuals, None
    if args.policy is not None:
        from learning.policy import act, check_policy_spaces, load_policy, policy_env, policy_env_kwargs

        try:
            trained = load_policy(args.policy)
        except (FileNotFoundError, ValueError) as exc:
            raise InputError(f"--policy: {exc}") from exc
        env_id = args.env or policy_env(args.policy)
        if residuals is None and env_id == policy_env(args.policy):
            residuals = policy_env_kwargs(args.policy).get("residuals")
    if env_id not in REGISTERED_ENV_IDS:
        raise InputError(f"--env must be one of {list(REGISTERED_ENV_IDS)}, got {env_id!r}")
    footstep = PREVIOUS_ENV_IDS.get(env_id, (env_id,))[0] in FOOTSTEP_ENV_IDS
    rate = {"render_fps": float(args.fps)} if footstep else {"control_rate_hz": float(args.fps)}
    residuals = {} if residuals is None else {"residuals": tuple(residuals)}
    try:
        env = gym.make(env_id, episode_s=float(args.seconds), render_mode="rgb_array_list" if footstep else
                       "rgb_array", width=args.width, height=args.height, **rate, **residuals)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{exc}") from exc
    if trained is None:
        zero = np.zeros(env.action_space.shape, dtype=np.float32)
        policy = lambda obs: zero  # noqa: E731
    else:
        check_policy_spaces(trained, env, env_id)
        policy = lambda obs: act(trained, obs)  # noqa: E731
    obs, _ = env.reset(seed=args.seed)
    fps = env.metadata["render_fps"]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames, steps, fell, truncated = 0, 0, False, False
    tmp = out.with_name(f".{out.name}.tmp.mp4")
    with imageio.get_writer(tmp, fps=fps, macro_block_size=1) as writer:
        if footstep:
            env.render()                        # the reset's frame: the video starts 1 / fps in, as per tick
        while not (fell or truncated):
            obs, _, fell, truncated, _ = env.step(policy(obs))
            steps += 1
            for frame in (env.render() if footstep else [env.render()]):
                writer.append_data(frame)
                frames += 1
    tmp.replace(out)            # a finished video only
    env.close()
    return {"path": str(out), "env": env_id, "residuals": list(env.unwrapped.residuals), "frames": frames,
            "steps": steps, "fps": fps, "seconds": env.unwrapped.sim.time, "fell": fell, "policy": args.policy}
