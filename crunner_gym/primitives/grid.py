"""The primitive library over (step length k, single-support duration ssp): one library file
per duration (:class:`LibraryGrid`), and the (k, ssp) region it covers (:class:`FeasibleRegion`).

A library file (:mod:`crunner_gym.primitives.library`) holds the optima of one duration; a
library over durations is a folder of them, ``ssp_0.40.npz`` ... ``ssp_0.80.npz`` (e.g.
``optimization/data/timing/``), each made with the OCP time-scaled as a whole
(:func:`crunner_gym.primitives.ocp_config.with_ssp`: double support ssp / 3, knot interval and
solve grid scaled), so every entry has the same free parameters on the same knots per phase and
a primitive is a function of the phase t / T. Each file stores its own OCP mapping, hence its
timing. The 1-D library is the grid of one duration (:meth:`LibraryGrid.load` of a file).

Feasible region: per duration the k range of its library; between durations the bounds
interpolated linearly (a convex-in-k, piecewise-linear-in-ssp region).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from crunner_gym.errors import InputError
from crunner_gym.primitives.library import LibraryFormatError, PrimitiveLibrary
from crunner_gym.primitives.ocp_config import with_ssp

NOMINAL_SSP_S = 0.6          # [paper] the standard single support; the grid's nearest duration is nominal
SSP_RESOLUTION_S = 0.003     # durations quantized so that ssp and T = 4/3 ssp are whole 1 ms ticks
TOL_S = 1e-9


class LibraryGridError(InputError):
    """The libraries of a grid over durations do not fit together (parameters, robot or time scaling)."""


@dataclass(frozen=True)
class FeasibleRegion:
    """The (k, ssp) region the primitives cover: ``ssp_s`` sorted, ``k_lo_m``, ``k_hi_m`` per duration."""

    ssp_s: tuple[float, ...]
    k_lo_m: tuple[float, ...]
    k_hi_m: tuple[float, ...]
    nominal_ssp_s: float
    dsp_ratio: float          # double support / single support (the time scaling: 1/3)

    @property
    def ssp_range_s(self) -> tuple[float, float]:
        return self.ssp_s[0], self.ssp_s[-1]

    def clip_ssp(self, ssp_s: float) -> float:
        return float(np.clip(ssp_s, self.ssp_s[0], self.ssp_s[-1]))

    def quantize(self, ssp_s: float) -> float:
        """``ssp_s`` [s] on the walkable durations: a multiple of :data:`SSP_RESOLUTION_S` (so the
        single support and the step T = 4/3 ssp last whole 1 ms ticks) inside the grid's range."""
        lo = math.ceil(self.ssp_s[0] / SSP_RESOLUTION_S - 1e-9)
        hi = math.floor(self.ssp_s[-1] / SSP_RESOLUTION_S + 1e-9)
        return round(min(max(round(ssp_s / SSP_RESOLUTION_S), lo), hi) * SSP_RESOLUTION_S, 9)

    def k_range(self, ssp_s: float) -> tuple[float, float]:
        """Feasible step lengths [m] at single support ``ssp_s`` [s] (clipped into the grid)."""
        s = self.clip_ssp(ssp_s)
        return float(np.interp(s, self.ssp_s, self.k_lo_m)), float(np.interp(s, self.ssp_s, self.k_hi_m))

    def duration_s(self, ssp_s: float) -> float:
        """The whole step T = ssp + dsp [s]."""
        return float(ssp_s) * (1.0 + self.dsp_ratio)


class LibraryGrid:
    """Libraries at one or more single-support durations, checked to be one time-scaled family."""

    def __init__(self, libraries: Sequence[PrimitiveLibrary], nominal_ssp_s: float = NOMINAL_SSP_S):
        if not libraries:
            raise LibraryGridError("a library grid needs at least one library")
        libs = sorted(libraries, key=lambda lib: lib.ocp_config.timing.ssp_s)
        ssp = np.array([lib.ocp_config.timing.ssp_s for lib in libs])
        if np.any(np.diff(ssp) < TOL_S):
            raise LibraryGridError(f"two libraries with the same single support: {ssp.tolist()} s")
        first = libs[0]
        for lib in libs[1:]:
            expected = with_ssp(first.ocp_config, lib.ocp_config.timing.ssp_s)
            if lib.par.n_free != first.par.n_free or abs(lib.ocp_config.timing.dsp_s - expected.timing.dsp_s) > 1e-9 \
                    or abs(lib.ocp_config.spline.knot_interval_s - expected.spline.knot_interval_s) > 1e-9:
                raise LibraryGridError(f"{lib.path} is not {first.path} time-scaled to ssp "
                                       f"{lib.ocp_config.timing.ssp_s} s (with_ssp: dsp, knots, parameters)")
            if lib.robot_params != first.robot_params:
                raise LibraryGridError(f"{lib.path} was optimized for another robot than {first.path}")
        self.libraries = libs
        self.ssp_s = ssp
        self.nominal = libs[int(np.argmin(np.abs(ssp - nominal_ssp_s)))]

    @classmethod
    def from_folder(cls, folder: str | Path, nominal_ssp_s: float = NOMINAL_SSP_S) -> "LibraryGrid":
        """The libraries ``folder/ssp_*.npz``; :class:`LibraryFormatError` if there are none."""
        files = sorted(Path(folder).glob("ssp_*.npz"))
        if not files:
            raise LibraryFormatError(f"{folder}: no ssp_*.npz libraries (a 2-D primitive library folder)")
        return cls([PrimitiveLibrary(f) for f in files], nominal_ssp_s)

    @classmethod
    def load(cls, path: "str | Path | PrimitiveLibrary | LibraryGrid") -> "LibraryGrid":
        """A grid, a library (the grid of its one duration), a library file or a folder of them."""
        if isinstance(path, LibraryGrid):
            return path
        if isinstance(path, PrimitiveLibrary):
            return cls([path])
        return cls.from_folder(path) if Path(path).is_dir() else cls([PrimitiveLibrary(path)])

    @property
    def fingerprint(self) -> str:
        """A short hash of the libraries' fingerprints (by duration): ties trained models and
        held-out caches to this grid; one library: that library's own fingerprint."""
        if len(self.libraries) == 1:
            return self.nominal.fingerprint
        return hashlib.sha256("".join(lib.fingerprint for lib in self.libraries).encode()).hexdigest()[:16]

    def region(self, k_ranges_m: Sequence[tuple[float, float]] | None = None) -> FeasibleRegion:
        """The region of the grid: per duration ``k_ranges_m`` [m] (default its library's step lengths)."""
        ranges = k_ranges_m or [(float(lib.step_lengths.min()), float(lib.step_lengths.max())) for lib in self.libraries]
        t = self.libraries[0].ocp_config.timing
        return FeasibleRegion(tuple(map(float, self.ssp_s)), tuple(float(lo) for lo, _ in ranges),
                              tuple(float(hi) for _, hi in ranges), float(self.nominal.ocp_config.timing.ssp_s),
                              t.dsp_s / t.ssp_s)


def feasible_region(source) -> FeasibleRegion | None:
    """The (k, ssp) region of a primitive source (its ``region``; one duration for a library of
    one), None for any other (fixed-timing) source."""
    region = getattr(source, "region", None)
    return region if isinstance(region, FeasibleRegion) else None
