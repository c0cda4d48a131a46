"""The primitive library over step length (paper sec. IV, VIII): its file format and the runtime view.

File format (``optimization/data/primitives.npz``, read with ``allow_pickle=False``),
version :data:`FORMAT_VERSION`; M entries sorted by step length:

=================  ===============  ==============================================
array              shape            meaning
=================  ===============  ==============================================
``metadata``       () str           JSON: format, version, robot and OCP configs
                                    (the YAML mappings), parameterisation sizes,
                                    constraint group names, units, creation time
``step_length_m``  (M,)             step task k [m] (walking speed k / T)
``x``              (M, n_free)      free OCP parameters
``controls``       (M, n_full)      full spline control vector
                                    (:meth:`StepParameterization.full`)
``cost``           (M,)             Gamma of eq. (5) on the fine grid [N^2 m^2 s]
``max_violation``  (M,)             largest fine-grid constraint violation
``margins``        (M, n_groups)    smallest fine-grid slack per constraint group
                                    (``metadata.groups``; its unit in the name)
``peaks``          (M, 3)           peak |tau|, |tau_m|, |theta-dot| / their limits
``iterations``     (M,)             IPOPT iterations
``solve_time_s``   (M,)             IPOPT wall time [s], all attempts
``backoff``        (M,)             fraction of the bounds used in the last solve
=================  ===============  ==============================================

The library is made offline by :func:`optimization.library.generate`
(``crunner optimize``); :class:`PrimitiveLibrary` reads it (NumPy only) and hands out
:class:`~crunner_gym.primitives.primitive.Primitive` objects.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np

from crunner_gym.config import ConfigError, from_mapping
from crunner_gym.errors import InputError
from crunner_gym.io import read_npz, write_npz
from crunner_gym.paths import PRIMITIVE_LIBRARY
from crunner_gym.primitives.ocp_config import OcpConfig, parameterization
from crunner_gym.primitives.primitive import Primitive
from crunner_gym.primitives.parameterization import SeaBiped
from crunner_gym.robot.params import RobotParams


FORMAT = "crunner-primitives"
FORMAT_VERSION = 1
BREAK_FACTOR = 3.0   # a jump: a neighbour change this many times the median change (find_breaks)
ARRAYS = ("step_length_m", "x", "controls", "cost", "max_violation", "margins", "peaks",
          "iterations", "solve_time_s", "backoff")


class LibraryFormatError(InputError):
    """A primitive library file is missing, unreadable or not of this format/version."""


class RobotMismatchError(InputError):
    """The simulated robot is not the one a library's primitives were optimized for."""


def _differing_fields(a, b, key: str, rel_tol: float = 1e-12) -> list[str]:
    """Dotted names of the leaves in which two nested mappings differ (numbers to ``rel_tol``)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [f for k in sorted(set(a) | set(b)) for f in _differing_fields(a.get(k), b.get(k), f"{key}.{k}")]
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b):
        return [f for i, (u, v) in enumerate(zip(a, b)) for f in _differing_fields(u, v, f"{key}[{i}]")]
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (a, b))
    same = abs(a - b) <= rel_tol * max(abs(a), abs(b)) if numbers else a == b
    return [] if same else [key]


def read_library(path: str | Path = PRIMITIVE_LIBRARY) -> tuple[dict, dict]:
    """(metadata, arrays) of a library file; :class:`LibraryFormatError` naming the problem."""
    path = Path(path)
    meta, data = read_npz(path, LibraryFormatError, "primitive library (made by `crunner optimize`)")
    if meta is None:
        raise LibraryFormatError(f"{path}: no 'metadata' entry")
    if meta.get("format") != FORMAT or meta.get("version") != FORMAT_VERSION:
        raise LibraryFormatError(f"{path}: format {meta.get('format')!r} version {meta.get('version')!r}, "
                                 f"expected {FORMAT!r} version {FORMAT_VERSION}")
    missing = [a for a in ARRAYS if a not in data]
    if missing:
        raise LibraryFormatError(f"{path}: missing arrays {missing}")
    M = len(data["step_length_m"])
    bad = [a for a in ARRAYS if data[a].shape[:1] != (M,)]
    if bad or M == 0:
        raise LibraryFormatError(f"{path}: arrays {bad} do not have one row per entry ({M} entries)")
    if data["x"].shape[1] != meta["n_free"] or data["controls"].shape[1] != meta["n_full"]:
        raise LibraryFormatError(f"{path}: parameter arrays do not match the metadata sizes")
    if not all(np.all(np.isfinite(data[a])) for a in ("step_length_m", "x", "controls", "cost")):
        raise LibraryFormatError(f"{path}: non-finite parameters or costs")
    return meta, data


def find_breaks(k_m: np.ndarray, x: np.ndarray, factor: float = BREAK_FACTOR) -> np.ndarray:
    """Midpoints [m] of the neighbour intervals where the optima jump to another branch: the
    change of the parameters x (each standardized over the library) between neighbours, per
    metre of k, exceeds ``factor`` times its median. Intervals at either end are never breaks,
    nor two neighbouring intervals: of two neighbouring jumps the steeper one is the break (a
    piece of the library between breaks keeps at least two entries; the 0.75 s file of the 2-D
    library changes fast over its last intervals, which would have left k = +-0.35 m alone)."""
    order = np.argsort(k_m)
    k, x = np.asarray(k_m, float)[order], np.asarray(x, float)[order]
    std = x.std(axis=0)
    z = (x - x.mean(axis=0)) / np.where(std > 1e-12, std, 1.0)
    rate = np.linalg.norm(np.diff(z, axis=0), axis=1) / np.diff(k)
    jumps = np.flatnonzero(rate > factor * np.median(rate))
    kept: list[int] = []
    for j in sorted(jumps[(jumps >= 1) & (jumps <= len(k) - 3)], key=lambda j: -rate[j]):    # the steepest first
        if all(abs(j - i) >= 2 for i in kept):
            kept.append(int(j))
    kept = np.sort(np.array(kept, dtype=int))
    return 0.5 * (k[kept] + k[kept + 1])


def write_library(path: str | Path, meta: dict, arrays: dict) -> Path:
    """Write a library file atomically (temp file + os.replace)."""
    return write_npz(path, {k: arrays[k] for k in ARRAYS}, meta)


class PrimitiveLibrary:
    """The shipped library (``optimization/data/primitives.npz`` by default)."""

    def __init__(self, path: str | Path = PRIMITIVE_LIBRARY):
        self.path = Path(path)
        self.meta, self.data = read_library(self.path)
        try:
            self.robot_params = from_mapping(RobotParams, self.meta.get("robot"), "robot")
            self.ocp_config = from_mapping(OcpConfig, self.meta.get("ocp"), "ocp")
        except ConfigError as exc:
            raise LibraryFormatError(f"{self.path}: stored configuration invalid: {exc}") from exc
        self.par = parameterization(self.ocp_config)
        if self.par.n_free != self.meta["n_free"] or self.par.n_full != self.meta["n_full"]:
            raise LibraryFormatError(f"{self.path}: parameterisation sizes differ from the stored OCP config")
        self.robot = SeaBiped.from_params(self.robot_params, rigid=self.ocp_config.actuation == "rigid")

    @property
    def step_lengths(self) -> np.ndarray:
        return self.data["step_length_m"].copy()

    @property
    def breaks_m(self) -> np.ndarray:
        """Where the optima change branch (:func:`find_breaks`) [m]."""
        return find_breaks(self.data["step_length_m"], self.data["x"])

    @property
    def fingerprint(self) -> str:
        """A short hash of k and x: ties trained models and held-out caches to this library."""
        h = hashlib.sha256(np.ascontiguousarray(self.data["step_length_m"], dtype=float).tobytes())
        h.update(np.ascontiguousarray(self.data["x"], dtype=float).tobytes())
        return h.hexdigest()[:16]

    def check_robot(self, robot: RobotParams) -> None:
        """:class:`RobotMismatchError` naming every field in which ``robot`` (the one simulated)
        differs from the robot the primitives were optimized for."""
        differing = _differing_fields(dataclasses.asdict(self.robot_params), dataclasses.asdict(robot), "robot")
        if differing:
            raise RobotMismatchError(f"the simulated robot differs from the one {self.path} was optimized for in "
                                     f"{', '.join(differing)}; regenerate the library (`crunner optimize`) or "
                                     "simulate its robot (PrimitiveLibrary.robot_params)")

    def entries(self) -> list[dict]:
        """Per entry: step_length_m, speed_m_s, cost, max_violation, iterations, solve_time_s,
        backoff, margins (per constraint group) and peaks (fractions of the limits)."""
        d, T = self.data, self.par.duration_s
        return [{"step_length_m": float(d["step_length_m"][i]), "speed_m_s": float(d["step_length_m"][i]) / T,
                 "cost": float(d["cost"][i]), "max_violation": float(d["max_violation"][i]),
                 "iterations": int(d["iterations"][i]), "solve_time_s": float(d["solve_time_s"][i]),
                 "backoff": float(d["backoff"][i]),
                 "margins": dict(zip(self.meta["groups"], map(float, d["margins"][i]))),
                 "peaks": dict(zip(self.meta["peaks"], map(float, d["peaks"][i])))}
                for i in range(len(d["step_length_m"]))]

    def primitive(self, step_length_m: float, tol: float = 1e-6) -> Primitive:
        """The entry with this step length [m] (within ``tol``); ValueError listing the grid otherwise."""
        ks = self.data["step_length_m"]
        i = int(np.argmin(np.abs(ks - float(step_length_m))))
        if abs(ks[i] - float(step_length_m)) > tol:
            raise ValueError(f"no primitive with step length {step_length_m} m; the library has "
                             f"{', '.join(f'{k:.3f}' for k in ks)} m")
        return Primitive(ks[i], self.data["controls"][i], self.par, self.robot, self.entries()[i])

    def primitive_from_parameters(self, step_length_m: float, x: np.ndarray) -> Primitive:
        """A primitive from free parameters ``x`` (e.g. a learned generator's prediction)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.par.n_free,) or not np.all(np.isfinite(x)):
            raise ValueError(f"parameters must be {self.par.n_free} finite numbers, got shape {x.shape}")
        return Primitive(step_length_m, self.par.full(x, float(step_length_m)), self.par, self.robot, {})
