"""Named configurations of the walking system (``configs/profiles.yaml``).

A profile is a set of changes to ``configs/controller.yaml`` and ``configs/walking.yaml``
(the same nested mappings :func:`crunner_gym.config.with_overrides` takes) under a name, so a
configuration that earlier results were measured on stays one keyword away: ``default`` is the
files as they are (no change), ``paper`` the controller as the paper gives it and as the first
releases of this benchmark walked (:data:`PAPER`), ``v3`` the default of the ``CRunner*-v3`` and
``CRunnerFootstep*-v1`` envs (:data:`V3`), ``v4`` that of ``CRunner*-v4`` and ``CRunnerFootstep*-v2``
(:data:`V4`). :class:`crunner_gym.system.WalkingSystem`,
the envs (``gym.make(..., profile="paper")``) and the commands (``--profile``) take one; changes
given beside a profile apply on top of it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from crunner_gym.config import CONFIG_DIR, ConfigError, load_yaml, merge, with_overrides
from crunner_gym.control.params import load_controller
from crunner_gym.gait.walker import load_walking

PROFILES_YAML = CONFIG_DIR / "profiles.yaml"
DEFAULT = "default"
PAPER = "paper"
V3 = "v3"
V4 = "v4"
LOADERS = {"controller": load_controller, "walking": load_walking}    # the files a profile changes, their loaders
BLOCKS = tuple(LOADERS)


@dataclass(frozen=True)
class Profile:
    """One profile: its name and the changes to each configuration file (``BLOCKS``)."""

    name: str
    controller: Mapping[str, Any] = field(default_factory=dict)
    walking: Mapping[str, Any] = field(default_factory=dict)

    def overrides(self, block: str, changes: Any = None) -> Any:
        """The profile's changes to ``block`` with ``changes`` (a nested mapping, a whole config
        object, or None) on top: what :func:`~crunner_gym.config.with_overrides` takes."""
        base = dict(getattr(self, block))
        if changes is None:
            return base or None
        if not isinstance(changes, Mapping):
            return changes          # a whole config object (or a wrong type, named by with_overrides)
        return merge(base, changes)


def profile_names(path: str | Path = PROFILES_YAML) -> tuple[str, ...]:
    """Every profile name: ``default`` and those of ``configs/profiles.yaml`` (or ``path``)."""
    return (DEFAULT, *_read(path))


def load_profile(name: str | None, path: str | Path = PROFILES_YAML) -> Profile:
    """Profile ``name`` (None: ``default``), each block checked against its configuration file
    now; an unknown name or key is a :class:`~crunner_gym.config.ConfigError` naming it."""
    if name is not None and not isinstance(name, str):
        raise ConfigError(f"profile must be a profile name (str) or None, got {type(name).__name__} {name!r}")
    found = _read(path)
    if name is None or name == DEFAULT:
        return Profile(DEFAULT)
    if name not in found:
        raise ConfigError(f"profile: unknown profile {name!r}; choose from {', '.join((DEFAULT, *found))}")
    blocks = found[name] or {}
    if not isinstance(blocks, dict):
        raise ConfigError(f"profiles.{name}: expected a mapping of {' / '.join(BLOCKS)} changes")
    unknown = sorted(set(blocks) - set(BLOCKS))
    if unknown:
        raise ConfigError(f"profiles.{name}: unknown key(s) {', '.join(unknown)}; a profile changes {', '.join(BLOCKS)}")
    for block, load in LOADERS.items():
        changes = blocks.get(block) or {}
        if not isinstance(changes, dict):
            raise ConfigError(f"profiles.{name}.{block}: expected a mapping of fields to change")
        with_overrides(load(), changes or None, f"profiles.{name}.{block}")      # a bad key or value: named now
    return Profile(name, dict(blocks.get("controller") or {}), dict(blocks.get("walking") or {}))


def _read(path: str | Path) -> dict:
    data = load_yaml(path)
    if DEFAULT in data:
        raise ConfigError(f"profiles.{DEFAULT}: reserved (the configuration files as they are)")
    return data
