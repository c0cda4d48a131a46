"""The generator kinds by name, and loading a saved generator of any kind."""

from __future__ import annotations

from pathlib import Path

from crunner_gym.primitives.generators.base import Generator
from crunner_gym.primitives.generators.files import CorruptModelError, is_int, meta_value, read_folder
from crunner_gym.primitives.generators.gp import GpGenerator
from crunner_gym.primitives.generators.linear import LinearGenerator
from crunner_gym.primitives.generators.nn import NnGenerator

CLASSES = {"linear": LinearGenerator, "gp": GpGenerator, "nn": NnGenerator}
KINDS = tuple(CLASSES)


def load_generator(folder: str | Path) -> Generator:
    """The generator saved in ``folder`` (either layout, :mod:`.files`): :class:`CorruptModelError`
    (naming the folder or file) where a file is missing, unreadable, of another format, version
    or kind, or inconsistent."""
    meta, layout, kind, arrays = read_folder(folder)
    meta_path = Path(folder) / "meta.json"
    n_components = meta_value(meta, "n_components", meta_path, is_int, "an integer")
    seed = meta_value(meta, "seed", meta_path, is_int, "an integer")
    n_params = meta_value(meta, "n_params", meta_path, is_int, "an integer")
    explained = meta_value(meta, "explained_variance", meta_path)
    info = meta.get("info", {})
    if not isinstance(info, dict):
        raise CorruptModelError(f"{meta_path}: 'info' must be an object, got {info!r}")
    cls = CLASSES[kind]
    try:
        gen = cls(n_components=n_components, seed=seed, **cls.meta_kwargs(meta, meta_path))
    except (ValueError, TypeError) as exc:
        if isinstance(exc, CorruptModelError):
            raise
        raise CorruptModelError(f"{meta_path}: {exc}") from exc
    try:
        gen.load_arrays(meta, layout, arrays, n_params)
    except ValueError as exc:
        if isinstance(exc, CorruptModelError):
            raise
        raise CorruptModelError(f"{arrays.path}: {exc}") from exc
    gen.explained_variance = float(explained)
    gen.info = info
    return gen
