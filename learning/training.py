"""Training a residual policy with PPO or SAC (stable-baselines3) on a crunner env.

The policy outputs the env's action, a residual on what its planner proposes (the env's
``residuals``: landing point, step duration, CoM damping); observation and reward are the
env's own. Hyperparameters: :mod:`learning.hyperparams`.

A training run's folder (:func:`train`):

- ``policy.zip`` (SB3) and ``vecnormalize.pkl`` (the VecNormalize statistics, when the
  hyperparameters normalize: :func:`learning.policy.load_policy` applies them, frozen);
- ``train.json``: command, algorithm, seed, steps, wall time, hyperparameters as run;
- ``evaluations.json`` (unless ``eval_episodes`` is 0): every ``eval_freq`` env steps the
  deterministic policy on the same held-out episode seeds
  (:data:`learning.rollouts.EVAL_SEED0` + j, which training never resets to): mean return,
  push-recovery success (the episode ended without a fall), distance walked; ``best/`` the
  policy of the best evaluation (success rate, then return);
- ``checkpoints/`` (policy and statistics every ``checkpoint_steps``): ``resume=True``
  continues an interrupted run from the last one (not bit-identical to an uninterrupted run:
  the envs restart their episodes);
- ``tb/``: TensorBoard logs.

Why a small initial action matters: the residual should start as the zero action (the planner
alone) and move away from it only where that pays. SB3's PPO initializes the policy head with a
0.01 gain, so the initial mean is ~0, and a small ``log_std_init`` keeps the exploration small
(the walker falls under centimetres of landing noise); SAC starts from uniform random actions
over the whole range and its entropy bonus keeps them wide, which a bounded 1-D damping
residual tolerates.
"""

from __future__ import annotations

import functools
import json
import re
import shlex
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize
from tqdm import tqdm

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.errors import InputError
from crunner_gym.io import write_text_atomic
from learning.hyperparams import jsonable_env_kwargs, load_hyperparams
from learning.policy import NORMALIZATION, ResidualPolicy, act, algorithm, frozen_normalization
from learning.rollouts import EVAL_SEED0, evaluate

CHECKPOINT_PREFIX = "residual"      # checkpoints/residual_<steps>_steps.zip, residual_vecnormalize_<steps>_steps.pkl


def _rank(row: dict) -> tuple:
    return row["success_rate"], row["mean_return"]


def _save(model, folder: Path) -> None:
    """The policy and its statistics into ``folder`` (``policy.zip``, ``vecnormalize.pkl``)."""
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "policy.zip")
    stats = model.get_vec_normalize_env()
    if stats is not None:
        stats.save(str(folder / NORMALIZATION))


class HeldOutEvaluation(BaseCallback):
    """Every ``eval_freq`` env steps before ``until``: :func:`~learning.rollouts.evaluate` on
    the held-out seeds with the current deterministic policy (the observation statistics frozen
    as they are), a row appended to ``history`` and ``out/evaluations.json``, the best policy so
    far saved into ``out/best/``; :meth:`evaluate` also runs on demand. Not at ``until`` itself:
    SB3 calls back after the env step and before that step's update (SAC's gradient step, PPO's
    whole rollout), so :func:`train` evaluates the final policy after ``learn``."""

    def __init__(self, out: Path, env_id: str, env_kwargs: dict, eval_freq: int, eval_episodes: int,
                 history: list, until: int, progress: bool):
        super().__init__()
        self.out, self.env_id, self.env_kwargs = out, env_id, env_kwargs
        self.eval_freq, self.eval_episodes, self.history, self.until = eval_freq, eval_episodes, history, until
        self.progress = "held-out evaluation" if progress else None
        self.next_at = (history[-1]["steps"] if history else 0) + eval_freq
        self.t0 = time.perf_counter()

    def _on_step(self) -> bool:
        if self.until > self.num_timesteps >= self.next_at:
            self.next_at += self.eval_freq
            self.evaluate()
        return True

    def evaluate(self) -> None:
        policy = ResidualPolicy(self.model, frozen_normalization(self.model))
        row = {"steps": int(self.num_timesteps), "wall_s": time.perf_counter() - self.t0,
               **evaluate(self.env_id, lambda obs: act(policy, obs), self.eval_episodes, EVAL_SEED0,
                          self.env_kwargs, progress=self.progress)}
        best = max(self.history, key=_rank) if self.history else None
        self.history.append(row)
        write_text_atomic(json.dumps(self.history, indent=1), self.out / "evaluations.json")
        if best is None or _rank(row) > _rank(best):
            _save(self.model, self.out / "best")
        self.logger.record("eval/mean_return", row["mean_return"])
        self.logger.record("eval/success_rate", row["success_rate"])


class ProgressBar(BaseCallback):
    """A tqdm bar over env steps (SB3's own bar needs the ``rich`` package)."""

    def _on_training_start(self) -> None:
        self.bar = tqdm(initial=self.model.num_timesteps, total=self.locals["total_timesteps"],
                        unit="step", desc="train")

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


class ActionCost(gym.Wrapper):
    """The training reward less ``weight`` times the squared norm of the (clipped) action, once
    per env step: a residual pays for moving away from the zero action (the planner alone); the
    info keeps the env's own reward terms, and ``reward_action`` beside them."""

    def __init__(self, env: gym.Env, weight: float):
        super().__init__(env)
        self.weight = float(weight)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        cost = self.weight * float(np.sum(a * a))
        return obs, reward - cost, terminated, truncated, {**info, "reward_action": -cost}


def _make_env(env_id: str, action_cost: float = 0.0, **kwargs):
    """``gym.make`` in an env worker process (this module's import registers the crunner ids
    there), with :class:`ActionCost` where ``action_cost`` > 0."""
    env = gym.make(env_id, **kwargs)
    return ActionCost(env, action_cost) if action_cost > 0.0 else env


def _last_checkpoint(folder: Path):
    """(steps, policy zip, statistics or None) of the newest checkpoint in ``folder``, or None."""
    found = []
    for p in folder.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip") if folder.is_dir() else []:
        m = re.fullmatch(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip", p.name)
        if m:
            found.append((int(m.group(1)), p))
    if not found:
        return None
    steps, zip_path = max(found)
    stats = folder / f"{CHECKPOINT_PREFIX}_vecnormalize_{steps}_steps.pkl"
    return steps, zip_path, stats if stats.is_file() else None


def train(algo: str, env_id: str, seed: int, out: str | Path, total_steps: int | None = None,
          n_envs: int | None = None, env_kwargs: dict | None = None, hyperparams: dict | None = None,
          hyperparams_file: str | Path | None = None, checkpoint_steps: int = 10_000, eval_freq: int = 10_000,
          eval_episodes: int = 10, tensorboard: bool = True, resume: bool = False,
          progress_bar: bool = False, command: str | None = None):
    """Train a residual with ``algo`` on ``env_id`` into ``out`` (the folder layout in the module
    docstring). ``total_steps`` and ``n_envs`` default to the hyperparameter file's
    ``n_timesteps`` and ``n_envs``; ``hyperparams`` overrides algorithm keywords and
    ``env_kwargs`` the block's ``env_kwargs`` (both for the training and the held-out envs); more than one
    env runs in a ``SubprocVecEnv`` (one process each). ``eval_episodes`` 0: no held-out
    evaluation (no ``evaluations.json``, no ``best/``). ``resume``: go on from the last
    checkpoint in ``out/checkpoints`` (none: start afresh). ``progress_bar``: bars over the env
    steps and over each held-out evaluation's episodes.

    SB3 steps all envs together and PPO collects whole rollouts (``n_steps`` x ``n_envs`` env
    steps), so a run makes at least ``total_steps`` env steps, rounded up to whole rollouts:
    ``steps`` of the figures is what it made, ``steps_requested`` what was asked.

    Returns ``(policy, figures)``; the same seed (and thread count) gives the same policy."""
    hp = load_hyperparams(algo, env_id, hyperparams_file)
    total_steps = hp["n_timesteps"] if total_steps is None else int(total_steps)
    n_envs = hp["n_envs"] if n_envs is None else int(n_envs)
    if total_steps <= 0 or n_envs <= 0 or checkpoint_steps <= 0 or eval_freq <= 0 or eval_episodes < 0:
        raise ValueError(f"total_steps, n_envs, checkpoint_steps and eval_freq must be > 0 and eval_episodes >= 0, "
                         f"got {total_steps}, {n_envs}, {checkpoint_steps}, {eval_freq}, {eval_episodes}")
    kwargs = {**hp["kwargs"], **(hyperparams or {})}
    env_kwargs = {**hp["env_kwargs"], **(env_kwargs or {})}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # make_vec_env defaults render_mode to "rgb_array"; the training never renders
    envs = make_vec_env(functools.partial(_make_env, env_id, hp["action_cost"]), n_envs=n_envs, seed=seed,
                        env_kwargs={"render_mode": None, **env_kwargs},
                        vec_env_cls=SubprocVecEnv if n_envs > 1 else DummyVecEnv)
    cls = algorithm(algo)
    start = _last_checkpoint(out / "checkpoints") if resume else None
    history = []
    if start is not None:
        steps, zip_path, stats = start
        if hp["normalize"] is not None:
            if stats is None:
                raise InputError(f"{zip_path}: its VecNormalize statistics are missing; cannot resume")
            envs = VecNormalize.load(str(stats), envs)
        model = cls.load(zip_path, env=envs, device="cpu", tensorboard_log=str(out / "tb") if tensorboard else None)
        evaluations = out / "evaluations.json"
        if evaluations.is_file():
            history = [row for row in json.loads(evaluations.read_text()) if row["steps"] <= steps]
    else:
        if hp["normalize"] is not None:
            envs = VecNormalize(envs, **{"gamma": kwargs.get("gamma", 0.99), **hp["normalize"]})
        model = cls(hp["policy"], envs, seed=seed, device="cpu", verbose=0,
                    tensorboard_log=str(out / "tb") if tensorboard else None, **kwargs)
    callbacks = [CheckpointCallback(max(checkpoint_steps // n_envs, 1), str(out / "checkpoints"), CHECKPOINT_PREFIX,
                                    save_vecnormalize=True)]
    evaluation = None
    if eval_episodes > 0:
        evaluation = HeldOutEvaluation(out, env_id, env_kwargs, eval_freq, eval_episodes, history, total_steps,
                                       progress_bar)
        callbacks.append(evaluation)
    if progress_bar:
        callbacks.append(ProgressBar())
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=max(total_steps - model.num_timesteps, 0) if start else total_steps,
                    callback=callbacks, reset_num_timesteps=start is None, tb_log_name="run")
    finally:
        envs.close()
    wall_s = time.perf_counter() - t0
    if evaluation is not None and (not history or history[-1]["steps"] < model.num_timesteps):
        evaluation.evaluate()                  # the final policy, after its last update
    _save(model, out)
    last = [ep["r"] for ep in list(model.ep_info_buffer)[-10:]]
    figures = {"algo": algo, "env": env_id, "seed": seed, "n_envs": n_envs, "steps": int(model.num_timesteps),
               "steps_requested": total_steps, "wall_s": wall_s,
               "resumed_from_steps": None if start is None else start[0],
               "final_mean_episode_reward": float(np.mean(last)) if last else None,
               "final_episodes_averaged": len(last),
               "final_eval": history[-1] if history else None,
               "best_eval": max(history, key=_rank) if history else None,
               "policy": str(out / "policy.zip"), "best_policy": str(out / "best" / "policy.zip") if history else None,
               "evaluations": str(out / "evaluations.json") if history else None,
               # the block as run: n_envs and n_timesteps are the run's, not the file's
               "hyperparams": {**hp, "n_envs": n_envs, "n_timesteps": total_steps,
                               "env_kwargs": jsonable_env_kwargs(env_kwargs), "kwargs": kwargs},
               "command": command or f"crunner train --algo {algo} --env {env_id} --seed {seed} "
                                     f"--steps {total_steps} --n-envs {n_envs} --out {shlex.quote(str(out))}"}
    write_text_atomic(json.dumps(figures, indent=1, default=str), out / "train.json")
    return ResidualPolicy(model, frozen_normalization(model)), figures
