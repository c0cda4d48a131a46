"""Residual RL on step placement: PPO (stable-baselines3) on top of the env's step planner.

The policy outputs the env's action, a landing residual of the swing foot as a
fraction of ``max_residual_m``, which the env adds to what its planner (the MPC
by default) proposes; observation and reward are the env's own
(:mod:`crunner_gym.envs.walk`).

Why PPO and not SAC: the residual should start as the zero action (the MPC
alone) and move away from it only where that pays. SB3's PPO initializes the
policy head with a 0.01 gain, so the initial mean is ~0, and a small
``log_std_init`` keeps the exploration to millimetres (the walker falls under
centimetres of landing noise); SAC starts from uniform random actions over the
whole range and its entropy bonus keeps them wide. On a 1-D action with ~10 env
steps per wall second the cost is the simulation, not the gradient steps, so
PPO's few epochs per rollout are cheap.
"""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path
from typing import Callable

import numpy as np

DEFAULT_OUT = Path(__file__).parent / "data" / "residual"
SHIPPED_POLICY = DEFAULT_OUT / "policy.zip"

# PPO hyperparameters; n_steps is per env, so one rollout is n_steps * n_envs env steps.
PPO_KWARGS = dict(
    learning_rate=3e-4,
    n_steps=512,
    batch_size=128,
    n_epochs=5,
    gamma=0.98,                 # 10 Hz control: a ~5 s horizon, longer than a push recovery
    gae_lambda=0.95,
    clip_range=0.2,
    ent_coef=0.0,
    # std e^-3 = 0.05 -> 5 mm at max_residual_m 0.1: landing noise of 0.37 (3.7 cm, e^-1) felled
    # the MPC walker within 1.5-6 s on every seed tried, before and after the first push
    policy_kwargs=dict(net_arch=[64, 64], log_std_init=-3.0),
)


def make_envs(env_id: str, n_envs: int, seed: int, env_kwargs: dict | None = None):
    """A seeded, monitored ``DummyVecEnv`` of ``n_envs`` copies; ``env_kwargs`` go to ``gym.make``
    (env keywords, e.g. ``episode_s`` to shorten episodes, or ``max_episode_steps`` for a TimeLimit)."""
    import crunner_gym  # noqa: F401  (registers the ids)
    from stable_baselines3.common.env_util import make_vec_env

    # make_vec_env defaults render_mode to "rgb_array"; the training never renders
    return make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs={"render_mode": None, **(env_kwargs or {})})


def _progress_bar():
    """A tqdm bar over env steps (SB3's own bar needs the ``rich`` package); PPO runs whole
    rollouts, so the total is rounded up to one."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class TqdmCallback(BaseCallback):
        def _on_training_start(self) -> None:
            rollout = self.model.n_steps * self.training_env.num_envs
            total = -(-self.locals["total_timesteps"] // rollout) * rollout
            self.bar = tqdm(total=total, unit="step", desc="train")

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmCallback()


def train(env_id: str, total_steps: int, seed: int, n_envs: int, out: str | Path,
          env_kwargs: dict | None = None, ppo_kwargs: dict | None = None, checkpoint_steps: int = 2000,
          tensorboard_dir: str | None = None, progress_bar: bool = False):
    """Train a PPO residual for ``total_steps`` env steps; saves ``out/policy.zip`` and
    checkpoints every ``checkpoint_steps`` env steps into ``out/checkpoints``.

    Returns ``(model, figures)``; the same seed (and thread count) gives the same model.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback

    if total_steps <= 0 or n_envs <= 0 or checkpoint_steps <= 0:
        raise ValueError(f"total_steps, n_envs and checkpoint_steps must be > 0, "
                         f"got {total_steps}, {n_envs}, {checkpoint_steps}")
    if tensorboard_dir is not None and importlib.util.find_spec("tensorboard") is None:
        raise RuntimeError("TensorBoard logging needs the tensorboard package (pip install tensorboard); "
                           "it is not installed: train without it or install it")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    envs = make_envs(env_id, n_envs, seed, env_kwargs)
    hyper = {**PPO_KWARGS, **(ppo_kwargs or {})}
    model = PPO("MlpPolicy", envs, seed=seed, device="cpu", verbose=0, tensorboard_log=tensorboard_dir, **hyper)
    callbacks = [CheckpointCallback(max(checkpoint_steps // n_envs, 1), str(out / "checkpoints"), "residual")]
    if progress_bar:
        callbacks.append(_progress_bar())
    t0 = time.perf_counter()
    model.learn(total_timesteps=total_steps, callback=callbacks)
    wall_s = time.perf_counter() - t0
    model.save(out / "policy.zip")
    envs.close()
    last = [ep["r"] for ep in list(model.ep_info_buffer)[-10:]]
    return model, {"env": env_id, "seed": seed, "n_envs": n_envs, "steps": int(model.num_timesteps),
                   "wall_s": wall_s, "final_mean_episode_reward": float(np.mean(last)) if last else float("nan"),
                   "final_episodes_averaged": len(last), "policy": str(out / "policy.zip"), "ppo": hyper}


def load_policy(path: str | Path = SHIPPED_POLICY):
    """The PPO residual saved at ``path`` (an SB3 zip)."""
    from stable_baselines3 import PPO

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no residual policy at {path} (train one with `crunner train`)")
    return PPO.load(path, device="cpu")


class PolicyFromBytes:
    """A residual policy as a sweep worker's state (:mod:`crunner_gym.sweep`): the zip's bytes
    travel from the driver, so a worker on another machine needs no copy of the file; loaded at
    its first use (:meth:`get`)."""

    def __init__(self, zip_bytes: bytes | None = None):
        self._bytes, self._model = zip_bytes, None

    def get(self):
        if self._model is None:
            import tempfile

            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "policy.zip"
                path.write_bytes(self._bytes)
                self._model = load_policy(path)
        return self._model


def act(model, obs: np.ndarray) -> np.ndarray:
    """The policy's deterministic action (shape (1,), within [-1, 1]) for one env observation."""
    action, _ = model.predict(np.asarray(obs), deterministic=True)
    return action


def episode(env_id: str, policy: Callable[[np.ndarray], np.ndarray], seed: int,
            env_kwargs: dict | None = None) -> dict:
    """Roll ``policy`` (observation -> action) for one episode of a fresh env reset with ``seed``
    (the env ends it: a fall, or ``episode_s`` seconds): {"return", "fell", "distance_m" (CoM)}.
    A fresh env per episode: the figures of a seed do not depend on the episodes run before it
    (nor, in a sweep, on which worker ran it)."""
    import gymnasium as gym

    import crunner_gym  # noqa: F401

    env = gym.make(env_id, **(env_kwargs or {}))
    try:
        obs, info = env.reset(seed=seed)
        x0_m, total = info["com_x_m"], 0.0
        terminated = truncated = False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += reward
    finally:
        env.close()
    return {"return": float(total), "fell": bool(terminated), "distance_m": float(info["com_x_m"] - x0_m)}


def summarize(episodes: list[dict]) -> dict:
    """Mean return, falls and mean CoM distance walked [m] of :func:`episode` results, in their order."""
    if not episodes:
        raise ValueError("no episodes to summarize")
    return {"mean_return": float(np.mean([e["return"] for e in episodes])),
            "falls": sum(int(e["fell"]) for e in episodes),
            "mean_distance_m": float(np.mean([e["distance_m"] for e in episodes]))}


def evaluate(env_id: str, policy: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int,
             env_kwargs: dict | None = None) -> dict:
    """Roll ``policy`` (observation -> action) for one episode on each seed ``seed .. seed+episodes-1``
    (:func:`episode`): mean return, falls (terminated episodes) and mean CoM distance walked [m]."""
    if episodes <= 0:
        raise ValueError(f"episodes must be > 0, got {episodes}")
    return summarize([episode(env_id, policy, seed + k, env_kwargs) for k in range(episodes)])
