"""Primitives over step length x step duration (issue [recovery]): the 2-D library and its source.

The 2-D library is a folder of ordinary 1-D libraries (:mod:`crunner_gym.primitives.library`),
one per single-support duration, ``ssp_0.40.npz`` ... ``ssp_0.80.npz`` (e.g.
``optimization/data/timing/``), each made with the OCP time-scaled as a whole
(:func:`crunner_gym.primitives.ocp_config.with_ssp`: double support ssp / 3, knot interval and
solve grid scaled), so every entry has the same free parameters on the same knots per phase and
a primitive is a function of the phase t / T. Each file stores its own OCP mapping, hence its
timing.

Generalization (:class:`GridInterpolator`, the baseline a learned 2-D generator with the same
``predict(k_m, ssp_s)`` can replace): per duration, linear interpolation in k between that
library's entries, piece by piece between its branch breaks
(:class:`~crunner_gym.primitives.generators.linear.LinearGenerator`); between two neighbouring durations
ssp_i <= ssp <= ssp_i+1, linear in ssp:

    x(k, ssp) = (1 - w) x_i(k) + w x_i+1(k),   w = (ssp - ssp_i) / (ssp_i+1 - ssp_i),

each x_i(k) at k clamped into duration i's own range, and the step's parameterization is
that of ``with_ssp(cfg_i, ssp)``. At a grid duration the
primitive is exactly that library's (:class:`~crunner_gym.primitives.source.PrimitiveSource`), so a
grid of one duration walks bit for bit as the 1-D library.

Feasible region (:class:`FeasibleRegion`): per duration the k range of its library; between
durations the bounds interpolated linearly (a convex-in-k, piecewise-linear-in-ssp region).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, Sequence

import numpy as np

from crunner_gym.errors import InputError
from crunner_gym.primitives.library import LibraryFormatError, PrimitiveLibrary
from crunner_gym.primitives.ocp_config import parameterization, with_ssp
from crunner_gym.primitives.primitive import Primitive
from crunner_gym.primitives.source import PrimitiveSource

NOMINAL_SSP_S = 0.6          # [paper] the standard single support; the grid's nearest duration is nominal
SSP_RESOLUTION_S = 0.003     # durations quantized so that ssp and T = 4/3 ssp are whole 1 ms ticks
TOL_S = 1e-9


class TimingGridError(InputError):
    """The libraries of a 2-D grid do not fit together (parameters, robot or time scaling)."""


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


class Predictor2D(Protocol):
    """(k [m], ssp [s]) -> free parameters of the step (the interpolation or a learned model)."""

    def predict(self, k_m: float, ssp_s: float) -> np.ndarray: ...


class TimingGrid:
    """1-D libraries at several single-support durations, checked to be one time-scaled family."""

    def __init__(self, libraries: Sequence[PrimitiveLibrary], nominal_ssp_s: float = NOMINAL_SSP_S):
        if not libraries:
            raise TimingGridError("a timing grid needs at least one library")
        libs = sorted(libraries, key=lambda lib: lib.ocp_config.timing.ssp_s)
        ssp = np.array([lib.ocp_config.timing.ssp_s for lib in libs])
        if np.any(np.diff(ssp) < TOL_S):
            raise TimingGridError(f"two libraries with the same single support: {ssp.tolist()} s")
        first = libs[0]
        for lib in libs[1:]:
            expected = with_ssp(first.ocp_config, lib.ocp_config.timing.ssp_s)
            if lib.par.n_free != first.par.n_free or abs(lib.ocp_config.timing.dsp_s - expected.timing.dsp_s) > 1e-9 \
                    or abs(lib.ocp_config.spline.knot_interval_s - expected.spline.knot_interval_s) > 1e-9:
                raise TimingGridError(f"{lib.path} is not {first.path} time-scaled to ssp "
                                      f"{lib.ocp_config.timing.ssp_s} s (with_ssp: dsp, knots, parameters)")
            if lib.robot_params != first.robot_params:
                raise TimingGridError(f"{lib.path} was optimized for another robot than {first.path}")
        self.libraries = libs
        self.ssp_s = ssp
        self.nominal = libs[int(np.argmin(np.abs(ssp - nominal_ssp_s)))]
        t = first.ocp_config.timing
        self.region = FeasibleRegion(tuple(map(float, ssp)), tuple(float(lib.step_lengths.min()) for lib in libs),
                                     tuple(float(lib.step_lengths.max()) for lib in libs),
                                     float(self.nominal.ocp_config.timing.ssp_s), t.dsp_s / t.ssp_s)

    @classmethod
    def from_folder(cls, folder: str | Path, nominal_ssp_s: float = NOMINAL_SSP_S) -> "TimingGrid":
        """The libraries ``folder/ssp_*.npz``; :class:`LibraryFormatError` if there are none."""
        files = sorted(Path(folder).glob("ssp_*.npz"))
        if not files:
            raise LibraryFormatError(f"{folder}: no ssp_*.npz libraries (a 2-D primitive library folder)")
        return cls([PrimitiveLibrary(f) for f in files], nominal_ssp_s)


class GridInterpolator:
    """The module docstring's interpolation: per duration in k (per branch), linear in ssp."""

    def __init__(self, grid: TimingGrid):
        self.grid = grid
        self.sources = [PrimitiveSource(lib) for lib in grid.libraries]

    def bracket(self, ssp_s: float) -> tuple[int, int, float]:
        """Neighbouring grid durations (i, j) and the weight w of j."""
        ssp = self.grid.ssp_s
        j = int(np.clip(np.searchsorted(ssp, ssp_s), 1, max(len(ssp) - 1, 1)))
        if len(ssp) == 1:
            return 0, 0, 0.0
        i = j - 1
        return i, j, float(np.clip((ssp_s - ssp[i]) / (ssp[j] - ssp[i]), 0.0, 1.0))

    def predict(self, k_m: float, ssp_s: float) -> np.ndarray:
        i, j, w = self.bracket(ssp_s)
        gens = [self.sources[n].generator for n in (i, j)]
        x = [g.predict(float(np.clip(k_m, *g.k_range()))) for g in gens]
        return x[0] if w == 0.0 else (x[1] if w == 1.0 else (1.0 - w) * x[0] + w * x[1])


class TimedPrimitiveSource:
    """(step length [m], single support [s]) -> primitive, anywhere in the grid's feasible region.

    ``source(k)`` is the nominal duration's (exactly :class:`PrimitiveSource` of the nominal
    library); ``source(k, ssp_s)`` takes ``ssp_s`` onto the walkable durations
    (:meth:`FeasibleRegion.quantize`): at a grid duration that library's primitive, elsewhere
    ``predictor`` (default :class:`GridInterpolator`) with k quantized to ``resolution_m`` and
    clamped into the region (counted in :attr:`clamped`). A grid duration that is not a
    multiple of :data:`SSP_RESOLUTION_S` (0.40 s: T = 0.5333 s) is walked at its neighbour
    (0.402 s), interpolated."""

    def __init__(self, grid: TimingGrid, predictor: Predictor2D | None = None, resolution_m: float = 1e-3,
                 cache_size: int = 128):
        self.grid = grid
        self.region = grid.region
        self.interpolator = GridInterpolator(grid)
        self.predictor = predictor or self.interpolator
        self.library = grid.nominal
        self._nominal = self.interpolator.sources[grid.libraries.index(grid.nominal)]
        self.resolution_m, self.cache_size = float(resolution_m), int(cache_size)
        self._extra_clamps = 0
        self._cache: OrderedDict = OrderedDict()

    @property
    def clamped(self) -> int:
        return self._extra_clamps + sum(s.clamped for s in self.interpolator.sources)

    @property
    def k_range(self) -> tuple[float, float]:
        return self._nominal.k_range

    def __call__(self, k_m: float, ssp_s: float | None = None):
        if ssp_s is None:
            return self._nominal(k_m)
        if not (np.isfinite(k_m) and np.isfinite(ssp_s)):
            raise ValueError(f"step length and duration must be finite, got {k_m}, {ssp_s}")
        ssp_q = self.region.quantize(ssp_s)
        on_grid = np.flatnonzero(np.abs(self.grid.ssp_s - ssp_q) < TOL_S)
        if len(on_grid):
            return self.interpolator.sources[int(on_grid[0])](k_m)
        lo, hi = self.region.k_range(ssp_q)
        self._extra_clamps += int(not lo <= k_m <= hi)
        k = float(np.clip(np.round(k_m / self.resolution_m) * self.resolution_m, lo, hi))
        key = (round(k / self.resolution_m), round(ssp_q / SSP_RESOLUTION_S))
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        i, _, _ = self.interpolator.bracket(ssp_q)
        lib = self.grid.libraries[i]
        par = parameterization(with_ssp(lib.ocp_config, ssp_q))
        x = np.asarray(self.predictor.predict(k, ssp_q), dtype=float)
        prim = Primitive(k, par.full(x, k), par, lib.robot, {})
        self._cache[key] = prim
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return prim


def feasible_region(source) -> FeasibleRegion | None:
    """The (k, ssp) region of a primitive source: a :class:`TimedPrimitiveSource`'s, the one duration
    of a 1-D :class:`PrimitiveSource`'s library, None for any other (fixed-timing) source."""
    region = getattr(source, "region", None)
    if isinstance(region, FeasibleRegion):
        return region
    if isinstance(source, PrimitiveSource):
        t = source.library.ocp_config.timing
        lo, hi = source.k_range
        return FeasibleRegion((t.ssp_s,), (lo,), (hi,), t.ssp_s, t.dsp_s / t.ssp_s)
    return None
