"""A trained residual policy on disk and in memory: loading it with its observation statistics,
which env it was trained on (its run's ``train.json``), and its files as bytes for sweep workers.

A saved policy is an SB3 zip (PPO or SAC), ``policy.zip``, with ``vecnormalize.pkl`` beside it
when it was trained normalized (the VecNormalize statistics, applied frozen), and the run's
``train.json`` beside it or one folder up (``best/``, ``checkpoints/``): ``env`` the env id,
``hyperparams.env_kwargs`` the ``gym.make`` keywords it was trained with.
"""

from __future__ import annotations

import json
import pickle
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.sac.policies import SACPolicy

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.errors import InputError
from crunner_gym.paths import POLICY
from learning.hyperparams import check_algo, env_kwargs_from_mapping

SHIPPED_POLICY = POLICY / "policy.zip"
NORMALIZATION = "vecnormalize.pkl"


def algorithm(algo: str):
    """The SB3 class of ``algo`` ("ppo" or "sac")."""
    return {"ppo": PPO, "sac": SAC}[check_algo(algo)]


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


def act(policy, obs: np.ndarray) -> np.ndarray:
    """The policy's deterministic action for one env observation."""
    action, _ = policy.predict(np.asarray(obs), deterministic=True)
    return action


def checked_file(path: Path, what: str) -> Path:
    """``path`` if it is a file, else a FileNotFoundError naming ``what`` and how to make one."""
    if not path.is_file():
        raise FileNotFoundError(f"no {what} at {path} (train one with `crunner train`)")
    return path


def frozen_normalization(model):
    """A copy of the model's VecNormalize statistics without its envs (VecNormalize pickles
    without them), not updated any more; None when the model trains unnormalized."""
    stats = model.get_vec_normalize_env()
    if stats is None:
        return None
    frozen = pickle.loads(pickle.dumps(stats))
    frozen.training = False
    return frozen


def load_policy(path: str | Path = SHIPPED_POLICY) -> ResidualPolicy:
    """The residual policy saved at ``path`` (an SB3 zip of PPO or SAC) with the VecNormalize
    statistics beside it (``vecnormalize.pkl``), if any."""
    path = checked_file(Path(path), "residual policy")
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
    path = checked_file(Path(path), "residual policy")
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
    kwargs = env_kwargs_from_mapping("env_kwargs", env_kwargs)
    try:
        env = gym.make(env_id, **kwargs)
    except (TypeError, ValueError) as e:
        raise InputError(f"{env_id} cannot be made with these keywords: {e}") from e
    try:
        check_policy_spaces(policy, env, env_id)
    finally:
        env.close()


def check_policy_spaces(policy: ResidualPolicy, env: gym.Env, env_id: str) -> None:
    """InputError naming both when the policy's observation or action shape is not ``env``'s."""
    for what, ours, theirs in (("observation", policy.observation_space, env.observation_space),
                               ("action", policy.action_space, env.action_space)):
        if ours.shape != theirs.shape:
            raise InputError(f"the policy's {what} shape {ours.shape} is not {env_id}'s {theirs.shape}: "
                             "it was trained on another env")


def policy_files(path: str | Path) -> dict[str, bytes]:
    """The files of a saved policy (the zip and its statistics, if any) as bytes, for
    :class:`PolicyFromBytes`."""
    path = checked_file(Path(path), "residual policy")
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
