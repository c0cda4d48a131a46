"""(step length k [m], single-support duration [s]) -> walking primitive, anywhere in the library's
region (paper sec. IV).

:class:`PrimitiveSource` serves a library over one duration (a 1-D library file) or several (a
folder of them, :class:`~crunner_gym.primitives.grid.LibraryGrid`) with one code path.
``source(k)`` is a step of the nominal duration; ``source(k, ssp_s)`` takes ``ssp_s`` onto the
walkable durations (:meth:`~crunner_gym.primitives.grid.FeasibleRegion.quantize`).

At a library's duration a generator over k (:class:`~crunner_gym.primitives.generators.Generator`)
predicts the primitive's free parameters, which that library's parameterization turns into a
full, cyclic step: by default linear interpolation between the library's entries within its
branch breaks (:func:`crunner_gym.primitives.library.find_breaks`), or a learned generator over k
(a library of one duration). Between durations a predictor over (k, ssp) (anything with
``predict(k_m, ssp_s)``: a generator over (k, ssp), e.g. a saved one of
``learning/data/timing``; default :class:`GridInterpolator`) with the parameterization of
``with_ssp(cfg_i, ssp)``. Step lengths are quantized to ``resolution_m`` for a small cache (a
primitive tabulates itself once on a 1 ms grid) and clamped to the trained range: the clamps are
counted in :attr:`PrimitiveSource.clamped`.

A saved generator must match the library's parameterisation and, when it records one, the
library's fingerprint (:mod:`learning.dataset`), else ValueError: a model trained on another
library.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Protocol

import numpy as np

from crunner_gym.primitives.generators import Generator, choose_n_components, load_generator
from crunner_gym.primitives.generators.linear import LinearGenerator
from crunner_gym.primitives.grid import SSP_RESOLUTION_S, TOL_S, LibraryGrid
from crunner_gym.primitives.library import PrimitiveLibrary
from crunner_gym.primitives.ocp_config import parameterization, with_ssp
from crunner_gym.primitives.primitive import Primitive


class Predictor(Protocol):
    """(k [m], ssp [s]) -> free parameters of the step (the grid's interpolation or a learned model)."""

    def predict(self, k_m: float, ssp_s: float) -> np.ndarray: ...


def _check_trained_on(generator: Generator, n_params: int, fingerprint: str, what: str) -> None:
    """ValueError where ``generator`` predicts another number of parameters than the library's, or
    records another library's fingerprint."""
    if generator.P_train.shape[1] != n_params:
        raise ValueError(f"{generator.kind} generator predicts {generator.P_train.shape[1]} parameters, the library "
                         f"{what} has {n_params}")
    trained_on = generator.info.get("library_fingerprint", generator.info.get("timing_fingerprint"))
    if trained_on is not None and trained_on != fingerprint:
        raise ValueError(f"{generator.kind} generator was trained on library {trained_on}, not on "
                         f"{what} ({fingerprint}); retrain it with `crunner learn`")


class _Cache:
    """The last ``size`` primitives by key (least recently used dropped first)."""

    def __init__(self, size: int):
        self.size = size
        self._items: OrderedDict = OrderedDict()

    def get(self, key, make):
        """The primitive of ``key``, made by ``make()`` when it is not cached."""
        if key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        prim = self._items[key] = make()
        if len(self._items) > self.size:
            self._items.popitem(last=False)
        return prim


class _DurationSource:
    """The steps of one library (one duration): k -> primitive through a generator over k."""

    def __init__(self, library: PrimitiveLibrary, generator: Generator | None, resolution_m: float, cache_size: int):
        self.library = library
        if generator is None:
            x = library.data["x"]
            generator = LinearGenerator(n_components=choose_n_components(x)).fit(library.step_lengths, x,
                                                                                 library.breaks_m)
        _check_trained_on(generator, library.par.n_free, library.fingerprint, str(library.path))
        self.generator = generator
        self.k_range = generator.k_range()
        self.resolution_m = resolution_m
        self.clamped = 0          # requests outside the trained range, answered at its edge
        self._cache = _Cache(cache_size)

    def __call__(self, k_m: float):
        lo, hi = self.k_range
        if not lo <= k_m <= hi:
            self.clamped += 1
        k = float(np.clip(np.round(k_m / self.resolution_m) * self.resolution_m, lo, hi))
        return self._cache.get(round(k / self.resolution_m),
                               lambda: self.library.primitive_from_parameters(k, self.generator.predict(k)))


class GridInterpolator:
    """The default predictor between durations: per duration its library's interpolation in k
    (per branch; at k clamped into that duration's own range), linear in ssp between two
    neighbouring durations ssp_i <= ssp <= ssp_i+1:

        x(k, ssp) = (1 - w) x_i(k) + w x_i+1(k),   w = (ssp - ssp_i) / (ssp_i+1 - ssp_i).

    Each duration keeps its own PCA (the sources' generators), so at a grid duration it is that
    library's prediction exactly (a linear generator fitted over (k, ssp) shares one PCA)."""

    def __init__(self, grid: LibraryGrid, sources: list[_DurationSource]):
        self.ssp_s = grid.ssp_s
        self.generators = [s.generator for s in sources]

    def bracket(self, ssp_s: float) -> tuple[int, int, float]:
        """Neighbouring grid durations (i, j) and the weight w of j."""
        ssp = self.ssp_s
        j = int(np.clip(np.searchsorted(ssp, ssp_s), 1, max(len(ssp) - 1, 1)))
        if len(ssp) == 1:
            return 0, 0, 0.0
        i = j - 1
        return i, j, float(np.clip((ssp_s - ssp[i]) / (ssp[j] - ssp[i]), 0.0, 1.0))

    def predict(self, k_m: float, ssp_s: float) -> np.ndarray:
        i, j, w = self.bracket(ssp_s)
        gens = [self.generators[n] for n in (i, j)]
        x = [g.predict(float(np.clip(k_m, *g.k_range()))) for g in gens]
        return x[0] if w == 0.0 else (x[1] if w == 1.0 else (1.0 - w) * x[0] + w * x[1])


class PrimitiveSource:
    """(k [m] [, ssp [s]]) -> primitive of a library over one or more durations."""

    def __init__(self, library: PrimitiveLibrary | LibraryGrid | str | Path,
                 generator: Generator | Predictor | str | Path | None = None, resolution_m: float = 1e-3,
                 cache_size: int = 64):
        """``library``: a library, a grid of them, or a file / folder (:meth:`LibraryGrid.load`);
        ``generator`` (a generator, a saved generator folder, or with several durations any
        ``predict(k_m, ssp_s)``): over k for a library of one duration (default: interpolation
        of its entries), over (k, ssp) for several (used between the durations; default
        :class:`GridInterpolator`)."""
        if not resolution_m > 0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        grid = LibraryGrid.load(library)
        if isinstance(generator, (str, Path)):
            generator = load_generator(generator)
        one = len(grid.libraries) == 1
        if isinstance(generator, Generator) and (generator.n_inputs == 1) != one:
            raise ValueError(f"a library of {len(grid.libraries)} duration(s) takes a generator over "
                             f"{'step length' if one else '(k, ssp)'}, got one with {generator.n_inputs} input(s)")
        if not one and generator is not None and not callable(getattr(generator, "predict", None)):
            raise ValueError("a library over durations takes a predictor with predict(k_m, ssp_s), got "
                             f"{type(generator).__name__}")
        if isinstance(generator, Generator) and not one:
            _check_trained_on(generator, grid.nominal.par.n_free, grid.fingerprint, "grid")
        self.grid, self.library = grid, grid.nominal
        self.resolution_m = float(resolution_m)
        self.sources = [_DurationSource(lib, generator if one else None, self.resolution_m, int(cache_size))
                        for lib in grid.libraries]
        self.region = grid.region([s.k_range for s in self.sources])
        self.interpolator = GridInterpolator(grid, self.sources)
        self.predictor = self.interpolator if one or generator is None else generator
        self._nominal = self.sources[grid.libraries.index(grid.nominal)]
        self._extra_clamps = 0
        self._cache = _Cache(int(cache_size))

    @property
    def generator(self) -> Generator:
        """The nominal duration's generator over k."""
        return self._nominal.generator

    @property
    def clamped(self) -> int:
        """Requests outside the region, answered at its edge."""
        return self._extra_clamps + sum(s.clamped for s in self.sources)

    @property
    def k_range(self) -> tuple[float, float]:
        """The step lengths [m] of the nominal duration."""
        return self._nominal.k_range

    def __call__(self, k_m: float, ssp_s: float | None = None):
        if ssp_s is None:
            if not np.isfinite(k_m):
                raise ValueError(f"step length must be finite, got {k_m}")
            return self._nominal(k_m)
        if not (np.isfinite(k_m) and np.isfinite(ssp_s)):
            raise ValueError(f"step length and duration must be finite, got {k_m}, {ssp_s}")
        ssp_q = self.region.quantize(ssp_s)
        on_grid = np.flatnonzero(np.abs(self.grid.ssp_s - ssp_q) < TOL_S)
        if len(on_grid):
            return self.sources[int(on_grid[0])](k_m)
        lo, hi = self.region.k_range(ssp_q)
        self._extra_clamps += int(not lo <= k_m <= hi)
        k = float(np.clip(np.round(k_m / self.resolution_m) * self.resolution_m, lo, hi))
        return self._cache.get((round(k / self.resolution_m), round(ssp_q / SSP_RESOLUTION_S)),
                               lambda: self._between_durations(k, ssp_q))

    def _between_durations(self, k_m: float, ssp_s: float) -> Primitive:
        """The predictor's step (k, ssp) with the parameterization of ``with_ssp(cfg_i, ssp)``."""
        i, _, _ = self.interpolator.bracket(ssp_s)
        lib = self.grid.libraries[i]
        par = parameterization(with_ssp(lib.ocp_config, ssp_s))
        x = np.asarray(self.predictor.predict(k_m, ssp_s), dtype=float)
        return Primitive(k_m, par.full(x, k_m), par, lib.robot, {})


class LibraryEntries:
    """The library's own entries, no generator: the entry nearest to the asked step length
    (the primitives exactly as optimized, e.g. to replay a library as it is)."""

    def __init__(self, library):
        self.library = library
        self.clamped = 0      # never: every request is answered by an entry
        self._entries: dict[float, object] = {}

    def __call__(self, k_m: float):
        ks = self.library.step_lengths
        k = float(ks[int(np.argmin(np.abs(ks - k_m)))])
        if k not in self._entries:
            self._entries[k] = self.library.primitive(k)
        return self._entries[k]
