"""Atomic file writes (a temp file in the target folder, then ``os.replace``: a crash or an
error mid-write leaves the previous file intact, never a truncated one), and the one npz
format of the shipped artefacts (arrays plus a JSON ``metadata`` entry), read without pickles."""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import IO, Callable

import numpy as np


def atomic_write(path: str | Path, write: Callable[[IO], None], binary: bool = False) -> Path:
    """Call ``write(file)`` on a temp file beside ``path``, then move it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)        # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    return path


def write_text_atomic(text: str, path: str | Path) -> Path:
    return atomic_write(path, lambda f: f.write(text))


def write_npz(path: str | Path, arrays: dict, meta: dict | None = None) -> Path:
    """``arrays`` (and ``meta``, JSON, as the entry ``metadata``) as an npz file, atomically."""
    buf = io.BytesIO()
    extra = {} if meta is None else {"metadata": np.array(json.dumps(meta))}
    np.savez(buf, **extra, **{k: np.asarray(v) for k, v in arrays.items()})
    return atomic_write(path, lambda f: f.write(buf.getvalue()), binary=True)


def read_npz(path: str | Path, error: type[Exception], what: str) -> tuple[dict | None, dict]:
    """(metadata or None, arrays) of an npz file, read without unpickling; ``error`` naming the
    path and ``what`` the file should hold when it is missing, truncated, foreign or its metadata
    is not a JSON object."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise error(f"{path}: no {what} there") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:   # truncated, foreign, pickled arrays
        raise error(f"{path}: not a readable {what} ({exc})") from exc
    if "metadata" not in arrays:
        return None, arrays
    try:
        meta = json.loads(str(arrays.pop("metadata")))
    except json.JSONDecodeError as exc:
        raise error(f"{path}: the metadata of this {what} is not JSON ({exc})") from exc
    if not isinstance(meta, dict):
        raise error(f"{path}: the metadata of this {what} is not a JSON object")
    return meta, arrays
