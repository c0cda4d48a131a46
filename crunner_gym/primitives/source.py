"""Step length -> walking primitive, for any k in the library's range (paper sec. IV).

The pattern generator and the step planner ask for continuous step lengths;
a :class:`~crunner_gym.primitives.generators.Generator` (linear, gp or nn) predicts the
primitive's free parameters, which the library's parameterization turns into
a full, cyclic step. Step lengths are quantized to ``resolution_m`` for a
small cache (a primitive tabulates itself once on a 1 ms grid), and clamped
to the trained range: the clamp is reported in :attr:`clamped`.

``generator`` may be a fitted :class:`~crunner_gym.primitives.generators.Generator` or a saved
generator folder (e.g. the shipped ``learning/data/gp``); a saved one must match the
library's parameterisation and, when it records one, the library's fingerprint
(:mod:`learning.dataset`), else ValueError: a model trained on another library.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np

from crunner_gym.primitives.generators import Generator, choose_n_components, load_generator
from crunner_gym.primitives.generators.linear import LinearGenerator


class PrimitiveSource:
    def __init__(self, library, generator: Generator | str | Path | None = None, resolution_m: float = 1e-3,
                 cache_size: int = 64):
        """``library``: a :class:`~crunner_gym.primitives.library.PrimitiveLibrary`; ``generator``
        (a Generator or a saved generator folder) defaults to linear interpolation of the library's
        free parameters between its branch breaks (:func:`crunner_gym.primitives.library.find_breaks`)."""
        if not resolution_m > 0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        self.library = library
        if isinstance(generator, (str, Path)):
            generator = load_generator(generator)
        if generator is None:
            x = library.data["x"]
            generator = LinearGenerator(n_components=choose_n_components(x)).fit(library.step_lengths, x,
                                                                                 library.breaks_m)
        n_params = generator.P_train.shape[1]
        if n_params != library.par.n_free:
            raise ValueError(f"{generator.kind} generator predicts {n_params} parameters, the library "
                             f"{library.path} has {library.par.n_free}")
        trained_on = generator.info.get("library_fingerprint")
        fingerprint = library.fingerprint
        if trained_on is not None and trained_on != fingerprint:
            raise ValueError(f"{generator.kind} generator was trained on library {trained_on}, not on "
                             f"{library.path} ({fingerprint}); retrain it with `crunner learn`")
        self.generator = generator
        self.resolution_m, self.cache_size = float(resolution_m), int(cache_size)
        self.clamped = 0          # requests outside the trained range, answered at its edge
        self._cache: OrderedDict = OrderedDict()

    @property
    def k_range(self) -> tuple[float, float]:
        return self.generator.k_range()

    def __call__(self, k_m: float):
        if not np.isfinite(k_m):
            raise ValueError(f"step length must be finite, got {k_m}")
        lo, hi = self.k_range
        if not lo <= k_m <= hi:
            self.clamped += 1
        k = float(np.clip(np.round(k_m / self.resolution_m) * self.resolution_m, lo, hi))
        key = round(k / self.resolution_m)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        prim = self.library.primitive_from_parameters(k, self.generator.predict(k))
        self._cache[key] = prim
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return prim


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
