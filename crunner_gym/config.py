"""Typed, validated configuration: YAML files in ``configs/`` -> frozen dataclasses.

Every dataclass field may carry a constraint in its metadata (``positive``,
``nonnegative``); nested dataclasses are loaded recursively. A missing key, an
unknown key, a wrong type or an impossible value raises :class:`ConfigError`
naming the full dotted key, e.g. ``robot.actuators.stiffness_Nm_per_rad.knee``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import typing
from pathlib import Path
from typing import Any, Mapping, TypeVar

import yaml

from crunner_gym.errors import InputError
from crunner_gym.paths import CONFIG_DIR  # noqa: F401  (importers of the configs folder take it from here too)


T = TypeVar("T")


class ConfigError(InputError):
    """A configuration file or mapping is invalid; the message names the key."""


def positive(**kwargs: Any) -> Any:
    """A dataclass field that must be a finite number > 0."""
    return dataclasses.field(metadata={"check": "positive"}, **kwargs)


def nonnegative(**kwargs: Any) -> Any:
    """A dataclass field that must be a finite number >= 0."""
    return dataclasses.field(metadata={"check": "nonnegative"}, **kwargs)


def _check_number(value: Any, key: str, check: str | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{key}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{key}: must be finite, got {value}")
    if check == "positive" and value <= 0.0:
        raise ConfigError(f"{key}: must be > 0, got {value}")
    if check == "nonnegative" and value < 0.0:
        raise ConfigError(f"{key}: must be >= 0, got {value}")
    return value


def _convert(tp: Any, value: Any, key: str, check: str | None) -> Any:
    if dataclasses.is_dataclass(tp):
        return from_mapping(tp, value, key)
    origin = typing.get_origin(tp)
    if tp is float:
        return _check_number(value, key, check)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        _check_number(value, key, check)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]", check) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(a, v, f"{key}[{i}]", check) for i, (a, v) in enumerate(zip(args, value)))
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(f"{key}: must be one of {typing.get_args(tp)}, got {value!r}")
        return value
    raise TypeError(f"{key}: unsupported config field type {tp!r}")


def from_mapping(cls: type[T], mapping: Any, key: str) -> T:
    """Build dataclass ``cls`` from a plain mapping, validating every key.

    ``key`` is the dotted name of ``mapping`` used in error messages.
    """
    if not isinstance(mapping, dict):
        raise ConfigError(f"{key}: expected a mapping, got {type(mapping).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(mapping) - set(fields))
    if unknown:
        raise ConfigError(f"{key}: unknown key(s) {', '.join(f'{key}.{u}' for u in unknown)}")
    kwargs = {}
    for name, field in fields.items():
        sub = f"{key}.{name}"
        if name not in mapping:
            has_default = (field.default is not dataclasses.MISSING
                           or field.default_factory is not dataclasses.MISSING)
            if has_default:
                continue
            raise ConfigError(f"{sub}: missing key")
        kwargs[name] = _convert(hints[name], mapping[name], sub, field.metadata.get("check"))
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except ValueError as exc:  # cross-field checks in __post_init__
        raise ConfigError(f"{key}: {exc}") from exc


def load_yaml(path: str | Path) -> dict:
    """Read a YAML mapping; a parse error names the file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def load(cls: type[T], path: str | Path, key: str) -> T:
    """Load dataclass ``cls`` from a YAML file."""
    return from_mapping(cls, load_yaml(path), key)


def with_overrides(config: T, overrides: Any, key: str) -> T:
    """``config`` (a frozen config dataclass) with the fields in ``overrides`` changed, validated
    like a file: the one way to change a loaded configuration. ``overrides`` is a nested mapping
    of the fields to change (``{"adjustment": {"max_m": 0.2}}``), an instance of the same class
    (taken whole), or None (no change); an unknown key or a bad value is a :class:`ConfigError`
    naming ``key`` and the dotted field."""
    if overrides is None:
        return config
    if isinstance(overrides, type(config)):
        return overrides
    if not isinstance(overrides, dict):
        raise ConfigError(f"{key}: expected a mapping of fields to change or a {type(config).__name__}, "
                          f"got {type(overrides).__name__}")

    return from_mapping(type(config), merge(dataclasses.asdict(config), overrides), key)


def merge(base: Mapping, changes: Mapping) -> dict:
    """``base`` with ``changes`` applied, block by block (nested mappings merged, any other value
    replaced); neither is modified."""
    out = dict(base)
    for name, value in changes.items():
        out[name] = merge(base[name], value) if isinstance(base.get(name), Mapping) and isinstance(value, Mapping) \
            else value
    return out


_EXPONENT_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def dotted_overrides(settings: list[str], base: dict, flag: str) -> dict:
    """The top-level keys of the YAML mapping ``base`` changed by ``KEY=VALUE`` settings (the
    command-line option ``flag``'s: dotted keys into nested blocks, values parsed as YAML), each
    with its whole merged value; InputError naming ``flag`` on a bad one. A number in exponent form
    that YAML 1.1 reads as a string (``1e-6``, no dot) is the number."""
    merged, touched = copy.deepcopy(base), []
    for item in settings:
        key, sep, text = item.partition("=")
        parts = key.strip().split(".")
        if not sep or not all(parts):
            raise InputError(f"{flag} expects KEY=VALUE (dotted key), got {item!r}")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise InputError(f"{flag} {item!r}: value is not YAML ({exc})") from exc
        if isinstance(value, str) and _EXPONENT_NUMBER.fullmatch(value.strip()):
            value = float(value)        # YAML 1.1 reads 1e-6 (no dot) as a string
        node = merged
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise InputError(f"{flag} {item!r}: {part} is not a block")
        node[parts[-1]] = value
        touched.append(parts[0])
    return {k: merged[k] for k in dict.fromkeys(touched)}
