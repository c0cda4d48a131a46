"""The baseline generator: linear interpolation of the library's entries, per piece.

Over k alone: piecewise linear between neighbouring entries (extended linearly past a piece's
end, where a piece next to a break is asked for step lengths up to the break). Over (k, ssp):
that within each duration, then linear in ssp between the two durations around ssp, a bilinear
interpolation on the library's (k, ssp) grid.
"""

from __future__ import annotations

import numpy as np

from crunner_gym.primitives.generators.base import Generator


def interp_extended(k_train: np.ndarray, C: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Piecewise linear through (``k_train`` (m,) sorted, ``C`` (m, n)) at ``k``, extended
    linearly past the ends (a piece next to a break is asked for step lengths up to the break)."""
    inside = np.stack([np.interp(k, k_train, c) for c in C.T], axis=1)
    slope_lo = (C[1] - C[0]) / (k_train[1] - k_train[0])
    slope_hi = (C[-1] - C[-2]) / (k_train[-1] - k_train[-2])
    below, above = np.minimum(k - k_train[0], 0.0), np.maximum(k - k_train[-1], 0.0)
    return inside + below[:, None] * slope_lo + above[:, None] * slope_hi


class LinearGenerator(Generator):
    """The module docstring's interpolation (``kind`` linear; stored as ``interp`` over k alone)."""

    kind = "linear"
    TRAIN_TOL_STD = {1: 1e-9, 2: 1e-9}

    def _fit(self, X, C):
        s = self._ssp_of(X)
        return [(X[s == v, 0], C[s == v]) for v in self._grid_s]     # per duration: (k, C)

    def _predict(self, model, X):
        if len(model) == 1:
            return interp_extended(*model[0], X[:, 0])
        grid = self._grid_s
        j = np.clip(np.searchsorted(grid, X[:, 1], side="right") - 1, 0, len(grid) - 2)
        w = ((X[:, 1] - grid[j]) / (grid[j + 1] - grid[j]))[:, None]
        out = np.empty((len(X), model[0][1].shape[1]))
        for i in np.unique(j):
            rows = j == i
            c0 = interp_extended(*model[i], X[rows, 0])
            c1 = interp_extended(*model[i + 1], X[rows, 0])
            out[rows] = (1.0 - w[rows]) * c0 + w[rows] * c1
        return out
