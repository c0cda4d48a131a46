"""The saved-generator folder: ``meta.json`` (kind, version, ranges, sizes) and ``arrays.npz``
(normalization, PCA basis, training data and, per piece, the model's arrays), read with
``allow_pickle=False``; no pickled objects.

Two layouts, by the generator's inputs (:class:`Layout`): over step length alone (the
1-D library's generators; ``meta.json`` without ``format``, version :data:`K_LAYOUT`'s) and over
(step length, single-support duration) (``format`` ``crunner-timing-generator``). A missing,
unreadable or inconsistent file raises :class:`CorruptModelError` naming it.
"""

from __future__ import annotations

import json
import numbers
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crunner_gym.errors import InputError
from crunner_gym.io import read_npz


class CorruptModelError(InputError):
    """A saved generator folder is missing files or has inconsistent contents."""


@dataclass(frozen=True)
class Layout:
    """How a folder stores a generator with ``n_inputs`` inputs (1: k; 2: k, ssp)."""

    n_inputs: int
    format: str | None         # meta.json's "format" (None: the key is absent)
    version: int               # meta.json's "format_version"
    what: str                  # in messages
    retrain: str               # the command that writes it
    stored_kinds: dict         # kind -> the name meta.json stores


# 1-D versions: 2 Matern GP kernel, ``info``; 3 pieces between breaks, GP linear mean and nu;
# 4 GP and NN stored as NumPy arrays (no weights.pt), for prediction without sklearn/torch
K_LAYOUT = Layout(1, None, 4, "generator", "crunner learn", {"linear": "interp", "gp": "gp", "nn": "nn"})
K_SSP_LAYOUT = Layout(2, "crunner-timing-generator", 1, "timing generator", "crunner learn --timing",
                      {"linear": "linear", "gp": "gp", "nn": "nn"})
LAYOUTS = {1: K_LAYOUT, 2: K_SSP_LAYOUT}


def is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def meta_value(meta: dict, key: str, path: Path, check=is_real, what: str = "a number"):
    """``meta[key]``, :class:`CorruptModelError` naming ``path`` if it is missing or fails ``check``."""
    if key not in meta:
        raise CorruptModelError(f"{path} lacks {key!r}")
    if not check(meta[key]):
        raise CorruptModelError(f"{path}: {key!r} must be {what}, got {meta[key]!r}")
    return meta[key]


class Arrays:
    """The arrays of ``arrays.npz`` with checked access: a missing, non-numeric, non-finite or
    wrongly shaped array raises :class:`CorruptModelError` naming the file."""

    def __init__(self, arrays: dict, path: Path):
        self.arrays, self.path = arrays, path

    def get(self, name: str, shape: tuple) -> np.ndarray:
        """``name`` as a float array of ``shape`` (``None``: any size along that axis)."""
        if name not in self.arrays:
            raise CorruptModelError(f"{self.path} lacks {name}")
        a = self.arrays[name]
        if a.dtype.kind not in "fiu":
            raise CorruptModelError(f"{self.path}: {name} is not numeric (dtype {a.dtype})")
        a = a.astype(float, copy=False)
        if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise CorruptModelError(f"{self.path}: {name} has shape {a.shape}, expected {want}")
        if not np.all(np.isfinite(a)):
            raise CorruptModelError(f"{self.path}: {name} is not finite")
        return a

    def scalar(self, name: str) -> float:
        return float(self.get(name, ()))


def read_folder(folder: str | Path) -> tuple[dict, Layout, str, Arrays]:
    """(meta.json, its layout, the kind, the checked arrays) of a saved generator:
    :class:`CorruptModelError` naming the folder or file where a file is missing or unreadable,
    of another format, version or kind."""
    folder = Path(folder)
    meta_path, arrays_path = folder / "meta.json", folder / "arrays.npz"
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as exc:          # JSONDecodeError, UnicodeDecodeError: ValueErrors
        raise CorruptModelError(f"cannot read generator in {folder}: {meta_path}: {exc}") from exc
    if not isinstance(meta, dict):
        raise CorruptModelError(f"{meta_path}: expected a JSON object, got {type(meta).__name__}")
    layouts = [lay for lay in LAYOUTS.values() if meta.get("format") == lay.format]
    if not layouts:
        raise CorruptModelError(f"{meta_path}: not a generator (format {meta.get('format')!r})")
    layout = layouts[0]
    arrays = read_npz(arrays_path, CorruptModelError, f"{layout.what}'s arrays")[1]
    kinds = {stored: kind for kind, stored in layout.stored_kinds.items()}
    stored, version = meta.get("kind"), meta.get("format_version")
    if version != layout.version or not isinstance(stored, str) or stored not in kinds:
        raise CorruptModelError(f"{meta_path}: unknown kind/version {stored}/{version} (this code reads "
                                f"version {layout.version} of {tuple(kinds)}; retrain with `{layout.retrain}`)")
    return meta, layout, kinds[stored], Arrays(arrays, arrays_path)
