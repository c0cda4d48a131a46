"""The generators' output compression: the free parameters standardized and reduced by PCA.

Each generator works on the primitives' free parameters, standardized per parameter and
compressed to ``n_components`` principal components (stored with the model, its explained
variance reported; :mod:`learning.dataset` says how many and why).
"""

from __future__ import annotations

import numpy as np

MIN_EXPLAINED = 1.0 - 1e-9     # fraction of the standardized parameter variance kept by the PCA (learning.dataset)


def standardize(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, scale, standardized P); a constant parameter keeps scale 1."""
    mean, scale = P.mean(axis=0), P.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    return mean, scale, (P - mean) / scale


def explained_variance_ratio(P: np.ndarray) -> np.ndarray:
    """Fraction of the standardized variance of the rows of ``P`` along each principal component."""
    s = np.linalg.svd(standardize(np.asarray(P, float))[2], compute_uv=False)
    return s ** 2 / max(np.sum(s ** 2), 1e-300)


def choose_n_components(x: np.ndarray, min_explained: float = MIN_EXPLAINED) -> int:
    """The fewest principal components explaining ``min_explained`` of the standardized variance."""
    ratio = explained_variance_ratio(x)
    return int(min(np.searchsorted(np.cumsum(ratio), min_explained - 1e-15) + 1, len(ratio)))


class Pca:
    """Standardization + PCA of the parameter vectors (NumPy SVD)."""

    def __init__(self, mean: np.ndarray, scale: np.ndarray, basis: np.ndarray):
        self.mean, self.scale, self.basis = mean, scale, basis     # basis: (n_components, n_params)

    @classmethod
    def fit(cls, P: np.ndarray, n_components: int) -> tuple["Pca", float]:
        """The PCA of the rows of ``P`` with at most ``n_components``, and its explained variance."""
        mean, scale, Z = standardize(P)
        _, s, vt = np.linalg.svd(Z, full_matrices=False)
        n = min(n_components, len(s))
        explained = float(np.sum(s[:n] ** 2) / max(np.sum(s ** 2), 1e-300))
        return cls(mean, scale, vt[:n]), explained

    def encode(self, P: np.ndarray) -> np.ndarray:
        return ((P - self.mean) / self.scale) @ self.basis.T

    def decode(self, C: np.ndarray) -> np.ndarray:
        return (C @ self.basis) * self.scale + self.mean
