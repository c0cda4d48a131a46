"""Residual RL on step placement: PPO or SAC (stable-baselines3) on top of the env's step planner.

The policy outputs the env's action, a residual on what its planner (the MPC by default)
proposes (:mod:`crunner_gym.envs.walk`); observation and reward are the env's own. On the
``CRunnerStep`` envs (:mod:`crunner_gym.envs.walk_step`) that is one action per gait step, held
until the next lift-off or the end of a push, with hyperparameters of their own (a per-step
``gamma``). :func:`policy_env` reads which env a saved policy was trained on.

Hyperparameters: ``configs/rl/<algo>.yml`` in the layout of RL Baselines3 Zoo's
``hyperparams/<algo>.yml``: one block per env id with ``n_envs``, ``n_timesteps``, ``policy``,
``normalize`` and ``env_kwargs`` (keywords of ``gym.make`` for the training and the held-out
envs) as in the Zoo, every other key a keyword of the SB3 algorithm. Differences:
``policy_kwargs`` and ``normalize`` are YAML mappings, not Python strings to eval, and
``env_kwargs.pushes`` is a mapping of :class:`~crunner_gym.pushes.RandomPushes` fields.

A training run's folder (:func:`train`):

- ``policy.zip`` (SB3) and ``vecnormalize.pkl`` (the VecNormalize statistics, when the
  hyperparameters normalize: :func:`load_policy` applies them, frozen);
- ``train.json``: command, algorithm, seed, steps, wall time, hyperparameters;
- ``evaluations.json``: every ``eval_freq`` env steps the deterministic policy on the same
  held-out episode seeds (:data:`EVAL_SEED0` + j, which training never resets to): mean
  return, push-recovery success (the episode ended without a fall), distance walked;
  ``best/`` the policy of the best evaluation (success rate, then return);
- ``checkpoints/`` (policy and statistics every ``checkpoint_steps``): ``resume=True``
  continues an interrupted run from the last one (not bit-identical to an uninterrupted run:
  the envs restart their episodes);
- ``tb/``: TensorBoard logs.

:func:`learning_curves` draws mean return and success rate versus env steps of several
runs (seeds), their mean and spread.

Why PPO is the default: the residual should start as the zero action (the planner alone)
and move away from it only where that pays. SB3's PPO initializes the policy head with a
0.01 gain, so the initial mean is ~0, and a small ``log_std_init`` keeps the exploration
small (the walker falls under centimetres of landing noise); SAC starts from uniform random
actions over the whole range and its entropy bonus keeps them wide.
"""

from __future__ import annotations

import functools
import json
import pickle
import re
import shlex
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np

from crunner_gym.config import CONFIG_DIR, load_yaml
from crunner_gym.errors import InputError
from crunner_gym.io import write_text_atomic

DEFAULT_OUT = Path(__file__).parent / "data" / "residual"
SHIPPED_POLICY = DEFAULT_OUT / "policy.zip"
HYPERPARAMS_DIR = CONFIG_DIR / "rl"
ALGOS = ("ppo", "sac")
EVAL_SEED0 = 1_000_000          # held-out episode seeds: EVAL_SEED0 + j (training resets to seed + i only)
NORMALIZATION = "vecnormalize.pkl"
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs")   # the Zoo's keys, not algorithm keywords


def algorithm(algo: str):
    """The SB3 class of ``algo`` ("ppo" or "sac")."""
    from stable_baselines3 import PPO, SAC

    if algo not in ALGOS:
        raise InputError(f"algo must be one of {ALGOS}, got {algo!r}")
    return {"ppo": PPO, "sac": SAC}[algo]


def env_kwargs_from_mapping(where: str, value) -> dict:
    """The Zoo's ``env_kwargs`` of a block (``where`` names it in errors): keywords of ``gym.make``,
    ``pushes`` a mapping of :class:`~crunner_gym.pushes.RandomPushes` fields made into one."""
    import dataclasses

    from crunner_gym.pushes import RandomPushes

    if value is None:
        return {}
    if not isinstance(value, dict):
        raise InputError(f"{where} must be a mapping of env keywords, got {value!r}")
    kwargs = dict(value)
    pushes = kwargs.get("pushes")
    if pushes is not None:
        if not isinstance(pushes, dict):
            raise InputError(f"{where}.pushes must be a mapping of RandomPushes fields, got {pushes!r}")
        fields = {f.name for f in dataclasses.fields(RandomPushes)}
        for name, v in pushes.items():
            if name not in fields:
                raise InputError(f"{where}.pushes.{name}: not a RandomPushes field (they are {sorted(fields)})")
            if isinstance(v, bool) or (not isinstance(v, (int, float)) and not (name == "max_pushes" and v is None)):
                raise InputError(f"{where}.pushes.{name} must be a number, got {v!r}")
        try:
            kwargs["pushes"] = RandomPushes(**pushes)
        except ValueError as e:
            raise InputError(f"{where}.pushes: {e}") from e
    return kwargs


def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None) -> dict:
    """The hyperparameter block of ``env_id`` in ``path`` (default ``configs/rl/<algo>.yml``):
    ``{"n_envs", "n_timesteps", "policy", "normalize" (a VecNormalize keyword mapping or None),
    "env_kwargs" (keywords of ``gym.make`` for the training and the held-out envs, :func:`env_kwargs_from_mapping`),
    "kwargs" (the algorithm's keywords)}``; InputError naming the file for a missing block or
    a bad Zoo key (an unknown algorithm keyword is the algorithm's own TypeError; an unknown env
    keyword the env's, at its first ``gym.make``)."""
    algorithm(algo)
    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.is_file():
        raise InputError(f"{path}: no hyperparameter file there")
    blocks = load_yaml(path)
    if env_id not in blocks:
        ids = sorted(blocks)
        raise InputError(f"{path}: no hyperparameters for {env_id!r} (it has {ids})")
    block = dict(blocks[env_id])
    for key in ("n_envs", "n_timesteps"):
        v = block.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v <= 0 or int(v) != v:
            raise InputError(f"{path}: {env_id}.{key} must be a positive integer, got {v!r}")
    normalize = block.get("normalize", False)
    if normalize is True:
        normalize = {}
    elif normalize is False or normalize is None:
        normalize = None
    elif not isinstance(normalize, dict):
        raise InputError(f"{path}: {env_id}.normalize must be true, false or a mapping of VecNormalize "
                         f"keywords, got {normalize!r}")
    return {"n_envs": int(block["n_envs"]), "n_timesteps": int(block["n_timesteps"]),
            "policy": block.get("policy", "MlpPolicy"), "normalize": normalize,
            "env_kwargs": env_kwargs_from_mapping(f"{path}: {env_id}.env_kwargs", block.get("env_kwargs")),
            "kwargs": {k: v for k, v in block.items() if k not in ZOO_KEYS}}


class ResidualPolicy:
    """A trained residual: the SB3 model and, when it was trained normalized, the frozen
    observation statistics (VecNormalize). ``predict`` is the model's, on raw env observations."""

    def __init__(self, model, normalization=None):
        self.model, self.normalization = model, normalization
        self.observation_space, self.action_space = model.observation_space, model.action_space

    def predict(self, obs: np.ndarray, deterministic: bool = True):
        obs = np.asarray(obs, dtype=np.float32)
        if self.normalization is not None:
            obs = self.normalization.normalize_obs(obs).astype(np.float32)
        return self.model.predict(obs, deterministic=deterministic)


def _checked_file(path: Path, what: str) -> Path:
    if not path.is_file():
        raise FileNotFoundError(f"no {what} at {path} (train one with `crunner train`)")
    return path


def load_policy(path: str | Path = SHIPPED_POLICY) -> ResidualPolicy:
    """The residual policy saved at ``path`` (an SB3 zip of PPO or SAC) with the VecNormalize
    statistics beside it (``vecnormalize.pkl``), if any."""
    from stable_baselines3.common.save_util import load_from_zip_file
    from stable_baselines3.sac.policies import SACPolicy

    path = _checked_file(Path(path), "residual policy")
    try:
        data, _, _ = load_from_zip_file(path, device="cpu", load_data=True)
    except Exception as e:          # noqa: BLE001  (SB3 raises several kinds on a foreign file)
        raise ValueError(f"{path}: not a stable-baselines3 policy ({type(e).__name__}: {e})") from e
    algo = "sac" if issubclass(data["policy_class"], SACPolicy) else "ppo"
    model = algorithm(algo).load(path, device="cpu")
    stats = path.with_name(NORMALIZATION)
    normalization = None
    if stats.is_file():
        with stats.open("rb") as f:
            normalization = pickle.load(f)       # our own file (a VecNormalize without its envs)
        normalization.training = False
    return ResidualPolicy(model, normalization)


def _train_json(path: str | Path) -> tuple[Path, dict]:
    """The run's ``train.json`` of a saved policy (beside the policy, the run's ``policy.zip``, or
    one folder up: ``best/``, ``checkpoints/``): its path and contents."""
    path = _checked_file(Path(path), "residual policy")
    for meta in (path.with_name("train.json"), path.parent.parent / "train.json"):
        if meta.is_file():
            return meta, json.loads(meta.read_text())
    raise InputError(f"{path}: no train.json beside it or one folder up to say which env it was trained on; "
                     "give the policy's env explicitly")


def policy_env(path: str | Path) -> str:
    """The env id a saved policy was trained on: ``env`` of the run's ``train.json``."""
    meta, run = _train_json(path)
    env_id = run.get("env")
    if not isinstance(env_id, str):
        raise InputError(f"{meta}: no env id in it (key 'env'); give the policy's env explicitly")
    return env_id


def policy_env_kwargs(path: str | Path) -> dict:
    """The ``gym.make`` keywords a saved policy was trained with (its block's ``env_kwargs`` in
    ``train.json``; {} for a run without them)."""
    meta, run = _train_json(path)
    return env_kwargs_from_mapping(f"{meta}: hyperparams.env_kwargs", (run.get("hyperparams") or {}).get("env_kwargs"))


def check_policy_env(policy: ResidualPolicy, env_id: str, env_kwargs: dict | None = None) -> None:
    """InputError naming both when the policy's observation or action shape is not ``env_id``'s
    (made with ``env_kwargs``, JSON as train.json keeps them; a keyword the env refuses: an
    InputError naming it)."""
    import gymnasium as gym

    import crunner_gym  # noqa: F401

    kwargs = env_kwargs_from_mapping("env_kwargs", env_kwargs)
    try:
        env = gym.make(env_id, **kwargs)
    except (TypeError, ValueError) as e:
        raise InputError(f"{env_id} cannot be made with these keywords: {e}") from e
    try:
        for what, ours, theirs in (("observation", policy.observation_space, env.observation_space),
                                   ("action", policy.action_space, env.action_space)):
            if ours.shape != theirs.shape:
                raise InputError(f"the policy's {what} shape {ours.shape} is not {env_id}'s {theirs.shape}: "
                                 "it was trained on another env")
    finally:
        env.close()


def policy_files(path: str | Path) -> dict[str, bytes]:
    """The files of a saved policy (the zip and its statistics, if any) as bytes, for
    :class:`PolicyFromBytes`."""
    path = _checked_file(Path(path), "residual policy")
    files = {"policy.zip": path.read_bytes()}
    stats = path.with_name(NORMALIZATION)
    if stats.is_file():
        files[NORMALIZATION] = stats.read_bytes()
    return files


class PolicyFromBytes:
    """A residual policy as a sweep worker's state (:mod:`crunner_gym.sweep`): its files'
    bytes (:func:`policy_files`) travel from the driver, so a worker on another machine needs no
    copy of them; loaded at its first use (:meth:`get`)."""

    def __init__(self, files: dict[str, bytes] | None = None):
        self._files, self._policy = files, None

    def get(self) -> ResidualPolicy:
        if self._policy is None:
            with tempfile.TemporaryDirectory() as tmp:
                for name, data in self._files.items():
                    (Path(tmp) / name).write_bytes(data)
                self._policy = load_policy(Path(tmp) / "policy.zip")
        return self._policy


def act(policy, obs: np.ndarray) -> np.ndarray:
    """The policy's deterministic action for one env observation."""
    action, _ = policy.predict(np.asarray(obs), deterministic=True)
    return action


def episode(env_id: str, policy: Callable[[np.ndarray], np.ndarray] | None, seed: int,
            env_kwargs: dict | None = None) -> dict:
    """Roll ``policy`` (observation -> action; None: the zero action, the env's planner alone) for
    one episode of a fresh env reset with ``seed`` (the env ends it: a fall, or ``episode_s``
    seconds): {"return", "fell", "distance_m" (CoM), "speed_mps" (the distance over the simulated
    time), "limit_ticks" (ticks at an actuator limit, the env's ``limit_counts`` summed)}. A fresh
    env per episode: the figures of a seed do not depend on the episodes run before it (nor, in a
    sweep, on which worker ran it)."""
    import gymnasium as gym

    import crunner_gym  # noqa: F401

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


SUMMARY_KEYS = ("mean_return", "falls", "success_rate", "mean_distance_m", "mean_speed_mps", "limit_ticks")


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
             env_kwargs: dict | None = None) -> dict:
    """Roll ``policy`` (observation -> action; None: the zero action) for one episode on each seed
    ``seed .. seed+episodes-1`` (:func:`episode`) and :func:`summarize` them."""
    if episodes <= 0:
        raise ValueError(f"episodes must be > 0, got {episodes}")
    return summarize([episode(env_id, policy, seed + k, env_kwargs) for k in range(episodes)])


def _held_out_evaluation(out: Path, env_id: str, env_kwargs: dict | None, eval_freq: int, eval_episodes: int,
                         history: list, until: int):
    """An SB3 callback: every ``eval_freq`` env steps before ``until`` :func:`evaluate` on the
    held-out seeds with the current deterministic policy (the observation statistics frozen as
    they are), a row appended to ``history`` and ``evaluations.json``, the best policy so far
    saved into ``best/``; its ``evaluate()`` also runs on demand. Not at ``until`` itself: SB3
    calls back after the env step and before that step's update (SAC's gradient step, PPO's
    whole rollout), so the final policy is evaluated after ``learn``."""
    from stable_baselines3.common.callbacks import BaseCallback

    class HeldOutEvaluation(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next_at = (history[-1]["steps"] if history else 0) + eval_freq
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            if until > self.num_timesteps >= self.next_at:
                self.next_at += eval_freq
                self.evaluate()
            return True

        def evaluate(self) -> None:
            policy = ResidualPolicy(self.model, _frozen(self.model))
            row = {"steps": int(self.num_timesteps), "wall_s": time.perf_counter() - self.t0,
                   **evaluate(env_id, lambda obs: act(policy, obs), eval_episodes, EVAL_SEED0, env_kwargs)}
            best = max(history, key=_rank) if history else None
            history.append(row)
            write_text_atomic(json.dumps(history, indent=1), out / "evaluations.json")
            if best is None or _rank(row) > _rank(best):
                _save(self.model, out / "best")
            self.logger.record("eval/mean_return", row["mean_return"])
            self.logger.record("eval/success_rate", row["success_rate"])

    return HeldOutEvaluation()


def _progress_bar():
    """A tqdm bar over env steps (SB3's own bar needs the ``rich`` package)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class Bar(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(initial=self.model.num_timesteps, total=self.locals["total_timesteps"],
                            unit="step", desc="train")

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return Bar()


def _frozen(model):
    """A copy of the model's VecNormalize statistics without its envs (VecNormalize pickles
    without them), or None when it trains unnormalized."""
    stats = model.get_vec_normalize_env()
    if stats is None:
        return None
    frozen = pickle.loads(pickle.dumps(stats))
    frozen.training = False
    return frozen


def _make_env(env_id: str, **kwargs):
    """``gym.make`` in an env worker process: this module's import registers the crunner ids there."""
    import gymnasium as gym

    return gym.make(env_id, **kwargs)


def _rank(row: dict) -> tuple:
    return row["success_rate"], row["mean_return"]


def jsonable_env_kwargs(env_kwargs: dict) -> dict:
    """``env_kwargs`` for train.json and a sweep's results file: a RandomPushes as its fields."""
    import dataclasses

    return {k: dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v for k, v in env_kwargs.items()}


def _save(model, folder: Path) -> None:
    """The policy and its statistics into ``folder`` (``policy.zip``, ``vecnormalize.pkl``)."""
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "policy.zip")
    stats = model.get_vec_normalize_env()
    if stats is not None:
        stats.save(str(folder / NORMALIZATION))


def _last_checkpoint(folder: Path):
    """(steps, policy zip, statistics or None) of the newest checkpoint in ``folder``, or None."""
    found = []
    for p in folder.glob("residual_*_steps.zip") if folder.is_dir() else []:
        m = re.fullmatch(r"residual_(\d+)_steps\.zip", p.name)
        if m:
            found.append((int(m.group(1)), p))
    if not found:
        return None
    steps, zip_path = max(found)
    stats = folder / f"residual_vecnormalize_{steps}_steps.pkl"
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
    env runs in a ``SubprocVecEnv`` (one process each). ``resume``: go on from the last
    checkpoint in ``out/checkpoints`` (none: start afresh).

    Returns ``(policy, figures)``; the same seed (and thread count) gives the same policy."""
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    import crunner_gym  # noqa: F401  (registers the ids)

    hp = load_hyperparams(algo, env_id, hyperparams_file)
    total_steps = hp["n_timesteps"] if total_steps is None else int(total_steps)
    n_envs = hp["n_envs"] if n_envs is None else int(n_envs)
    if total_steps <= 0 or n_envs <= 0 or checkpoint_steps <= 0 or eval_freq <= 0 or eval_episodes <= 0:
        raise ValueError(f"total_steps, n_envs, checkpoint_steps, eval_freq and eval_episodes must be > 0, got "
                         f"{total_steps}, {n_envs}, {checkpoint_steps}, {eval_freq}, {eval_episodes}")
    kwargs = {**hp["kwargs"], **(hyperparams or {})}
    env_kwargs = {**hp["env_kwargs"], **(env_kwargs or {})}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # make_vec_env defaults render_mode to "rgb_array"; the training never renders
    envs = make_vec_env(functools.partial(_make_env, env_id), n_envs=n_envs, seed=seed, env_kwargs={"render_mode": None, **env_kwargs},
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
    evaluation = _held_out_evaluation(out, env_id, env_kwargs, eval_freq, eval_episodes, history, total_steps)
    callbacks = [CheckpointCallback(max(checkpoint_steps // n_envs, 1), str(out / "checkpoints"), "residual",
                                    save_vecnormalize=True), evaluation]
    if progress_bar:
        callbacks.append(_progress_bar())
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=max(total_steps - model.num_timesteps, 0) if start else total_steps,
                    callback=callbacks, reset_num_timesteps=start is None, tb_log_name="run")
    finally:
        envs.close()
    wall_s = time.perf_counter() - t0
    if not history or history[-1]["steps"] < model.num_timesteps:
        evaluation.evaluate()                  # the final policy, after its last update
    _save(model, out)
    last = [ep["r"] for ep in list(model.ep_info_buffer)[-10:]]
    best = max(history, key=_rank)
    figures = {"algo": algo, "env": env_id, "seed": seed, "n_envs": n_envs, "steps": int(model.num_timesteps),
               "wall_s": wall_s, "resumed_from_steps": None if start is None else start[0],
               "final_mean_episode_reward": float(np.mean(last)) if last else None,
               "final_episodes_averaged": len(last), "final_eval": history[-1], "best_eval": best,
               "policy": str(out / "policy.zip"), "best_policy": str(out / "best" / "policy.zip"),
               "evaluations": str(out / "evaluations.json"), "hyperparams": {**hp, "env_kwargs": jsonable_env_kwargs(env_kwargs),
                                                                 "kwargs": kwargs},
               "command": command or f"crunner train --algo {algo} --env {env_id} --seed {seed} "
                                     f"--steps {total_steps} --n-envs {n_envs} --out {shlex.quote(str(out))}"}
    write_text_atomic(json.dumps(figures, indent=1, default=str), out / "train.json")
    return ResidualPolicy(model, _frozen(model)), figures


def learning_curves(runs: dict[str, str | Path], path: str | Path, title: str = "",
                    baseline: dict | None = None) -> str:
    """A PNG at ``path`` of the held-out mean return and success rate versus env steps of the
    training runs ``{label: run folder}`` (their ``evaluations.json``): each run thin, their
    mean and min-max spread over the runs bold, on the steps all of them reached; ``baseline``
    (:func:`summarize` of the zero action on the same held-out seeds) a dashed level."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = {}
    for label, folder in runs.items():
        f = Path(folder) / "evaluations.json"
        rows = json.loads(_checked_file(f, "evaluations.json").read_text())
        curves[label] = {k: np.array([r[k] for r in rows], dtype=float) for k in ("steps", "mean_return",
                                                                                    "success_rate")}
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, name in ((axes[0], "mean_return", "held-out mean return"),
                          (axes[1], "success_rate", "held-out success (no fall)")):
        for label, c in curves.items():
            ax.plot(c["steps"], c[key], lw=0.8, alpha=0.6, label=label)
        if len(curves) > 1:
            top = min(c["steps"][-1] for c in curves.values())
            grid = np.unique(np.concatenate([c["steps"][c["steps"] <= top] for c in curves.values()]))
            ys = np.array([np.interp(grid, c["steps"], c[key]) for c in curves.values()])
            ax.plot(grid, ys.mean(axis=0), "k", lw=2, label="mean")
            ax.fill_between(grid, ys.min(axis=0), ys.max(axis=0), color="k", alpha=0.15, label="min-max")
        if baseline is not None:
            ax.axhline(baseline[key], color="r", ls="--", lw=1, label="zero action (planner alone)")
        ax.set_xlabel("env steps")
        ax.set_ylabel(name)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".png", delete=False) as tmp:
        fig.savefig(tmp.name, dpi=100)
    Path(tmp.name).replace(path)
    plt.close(fig)
    return str(path)
