"""Hyperparameters of a residual-policy training run: ``configs/rl/<algo>.yml``.

The layout of RL Baselines3 Zoo's ``hyperparams/<algo>.yml``: one block per env id with
``n_envs``, ``n_timesteps``, ``policy``, ``normalize`` and ``env_kwargs`` (keywords of
``gym.make`` for the training and the held-out envs) as in the Zoo, ``action_cost`` (the
training reward's cost of the action, :class:`learning.training.ActionCost`; default 0), every
other key a keyword of the SB3 algorithm. Differences: ``policy_kwargs`` and ``normalize`` are YAML mappings, not
Python strings to eval, ``env_kwargs.pushes`` is a mapping of
:class:`~crunner_gym.pushes.RandomPushes` fields and ``env_kwargs.residuals`` a list (the
env's tuple).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from crunner_gym.config import CONFIG_DIR, load_yaml
from crunner_gym.errors import InputError
from crunner_gym.paths import PACKAGE_ROOT
from crunner_gym.pushes import RandomPushes

HYPERPARAMS_DIR = CONFIG_DIR / "rl"
ALGOS = ("ppo", "sac")
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs")   # the Zoo's keys, not algorithm keywords
PATH_KEYWORDS = ("library", "generator")     # env keywords that name data files or folders
OUR_KEYS = ("action_cost",)     # this project's, not the algorithm's: the training reward's action cost


def check_algo(algo: str) -> str:
    """``algo`` if it is one of :data:`ALGOS`, else an InputError naming them."""
    if algo not in ALGOS:
        raise InputError(f"algo must be one of {ALGOS}, got {algo!r}")
    return algo


def env_kwargs_from_mapping(where: str, value) -> dict:
    """The Zoo's ``env_kwargs`` of a block (``where`` names it in errors): keywords of ``gym.make``,
    ``pushes`` a mapping of :class:`~crunner_gym.pushes.RandomPushes` fields made into one,
    ``residuals`` a list made into the env's tuple, a relative ``library`` or ``generator`` path
    taken from the project's root (the folder of ``configs/``), so that a block runs from any folder."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise InputError(f"{where} must be a mapping of env keywords, got {value!r}")
    kwargs = dict(value)
    for name in PATH_KEYWORDS:
        if isinstance(kwargs.get(name), str) and not Path(kwargs[name]).is_absolute():
            kwargs[name] = str(PACKAGE_ROOT / kwargs[name])
    if isinstance(kwargs.get("residuals"), list):
        kwargs["residuals"] = tuple(kwargs["residuals"])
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


def jsonable_env_kwargs(env_kwargs: dict) -> dict:
    """``env_kwargs`` as train.json and a sweep's results file keep them: a RandomPushes as its
    fields, a tuple as a list, a ``library`` or ``generator`` path inside the project relative to
    its root (what :func:`env_kwargs_from_mapping` reads back, in this project or a copy of it)."""
    def jsonable(k, v):
        if k in PATH_KEYWORDS and isinstance(v, (str, Path)) and Path(v).is_relative_to(PACKAGE_ROOT):
            return str(Path(v).relative_to(PACKAGE_ROOT))
        return dataclasses.asdict(v) if dataclasses.is_dataclass(v) else list(v) if isinstance(v, tuple) else v
    return {k: jsonable(k, v) for k, v in env_kwargs.items()}


def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None) -> dict:
    """The hyperparameter block of ``env_id`` in ``path`` (default ``configs/rl/<algo>.yml``):
    ``{"n_envs", "n_timesteps", "action_cost", "policy", "normalize" (a VecNormalize keyword mapping or None),
    "env_kwargs" (keywords of ``gym.make`` for the training and the held-out envs, :func:`env_kwargs_from_mapping`),
    "kwargs" (the algorithm's keywords)}``; InputError naming the file for a missing block or
    a bad Zoo key (an unknown algorithm keyword is the algorithm's own TypeError; an unknown env
    keyword the env's, at its first ``gym.make``)."""
    check_algo(algo)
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
    cost = block.get("action_cost", 0.0)
    if isinstance(cost, bool) or not isinstance(cost, (int, float)) or not cost >= 0.0 or cost == float("inf"):
        raise InputError(f"{path}: {env_id}.action_cost must be a finite number >= 0, got {cost!r}")
    return {"n_envs": int(block["n_envs"]), "n_timesteps": int(block["n_timesteps"]), "action_cost": float(cost),
            "policy": block.get("policy", "MlpPolicy"), "normalize": normalize,
            "env_kwargs": env_kwargs_from_mapping(f"{path}: {env_id}.env_kwargs", block.get("env_kwargs")),
            "kwargs": {k: v for k, v in block.items() if k not in ZOO_KEYS + OUR_KEYS}}
