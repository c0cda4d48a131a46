"""The Gaussian-process generator, predicted in NumPy from the exported posterior.

Per piece: a least-squares plane in the inputs (a line over k alone) and a GP on the PCA
components' residuals, kernel constant x Matern(nu) + white noise on the scaled inputs u = X /
:data:`UNIT` (over (k, ssp) anisotropic, in the library's grid cells). Fitting (scikit-learn)
and the choice of the kernel: :mod:`learning.generators`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from crunner_gym.primitives.generators.base import Generator, eval_trend
from crunner_gym.primitives.generators.files import CorruptModelError, is_real, meta_value

GP_NUS = (0.5, 1.5, 2.5)     # the Matern smoothness values with a closed form (NumPy here, sklearn offline)
# the input scaling per number of inputs: over k alone none [m]; over (k, ssp) the grid
# spacings [m, s] of the library, so the length scales read in grid cells
UNIT = {1: np.ones(1), 2: np.array([0.05, 0.1])}


def matern(d: np.ndarray, nu: float) -> np.ndarray:
    """The Matern correlation at distances ``d`` in length scales (sklearn's closed forms)."""
    if nu == 0.5:
        return np.exp(-d)
    if nu == 1.5:
        K = d * math.sqrt(3)
        return (1.0 + K) * np.exp(-K)
    if nu == 2.5:
        K = d * math.sqrt(5)
        return (1.0 + K + K ** 2 / 3.0) * np.exp(-K)
    raise ValueError(f"Matern smoothness nu must be one of {GP_NUS}, got {nu}")


@dataclass
class GpPiece:
    """The GP posterior mean of one piece, as scikit-learn's ``GaussianProcessRegressor``
    (``normalize_y=True``) computes it from its fitted state, around the piece's plane. Kernel:
    constant x Matern(length_scale (d,), nu) + white noise; the white noise enters only the dual
    coefficients (it is zero between a prediction point and a training point)."""

    trend: np.ndarray         # (1 + d, n): the least-squares plane per PCA component, in (1, k [m] (, ssp [s]))
    u_train: np.ndarray       # (m, d) the scaled training inputs
    alpha: np.ndarray         # (m, n) dual coefficients, K(train, train)^-1 (normalized residuals)
    constant: float           # ConstantKernel's constant_value
    length_scale: np.ndarray  # (d,) Matern length scales in units of u
    nu: float                 # Matern smoothness (0.5, 1.5, 2.5)
    y_mean: np.ndarray        # (n,) normalize_y: mean of the residuals of the plane
    y_std: np.ndarray         # (n,) normalize_y: their standard deviation (zeros handled as 1)
    noise_level: float = 0.0  # WhiteKernel's, kept for provenance; not used in prediction

    def predict(self, X: np.ndarray, u: np.ndarray) -> np.ndarray:
        """At the raw inputs ``X`` (m, d), scaled inputs ``u``."""
        ls = self.length_scale
        d = np.sqrt(np.sum((u[:, None, :] / ls - self.u_train[None, :, :] / ls) ** 2, axis=2))
        K = self.constant * matern(d, self.nu)
        return eval_trend(self.trend, X) + (K @ self.alpha) * self.y_std + self.y_mean


class GpGenerator(Generator):
    """The module docstring's GP; fitting needs :class:`learning.generators.SklearnGpGenerator`."""

    kind = "gp"
    TRAIN_TOL_STD = {1: 5e-4, 2: 5e-4}   # the white-noise term (<= 1e-6 of the normalized variance) smooths a little

    def __init__(self, n_components: int = 6, seed: int = 0, nu: float = 1.5):
        super().__init__(n_components, seed)
        if nu not in GP_NUS:
            raise ValueError(f"Matern smoothness nu must be 0.5, 1.5 or 2.5, got {nu}")
        self.nu = nu

    @property
    def unit(self) -> np.ndarray:
        return UNIT[self.n_inputs]

    def _fit(self, X, C):
        raise NotImplementedError("fitting a GP needs scikit-learn: learning.generators.make_generator('gp')")

    def _predict(self, model: GpPiece, X):
        return model.predict(X, X / self.unit)

    def _extra_arrays(self):
        one = self.n_inputs == 1       # over k alone: the inputs (m,) [m] and one length scale
        out = {}
        for i, p in enumerate(self._pieces):
            out |= {f"gp_trend_{i}": p.trend,
                    (f"gp_k_train_{i}" if one else f"gp_u_train_{i}"): p.u_train[:, 0] if one else p.u_train,
                    f"gp_alpha_{i}": p.alpha, f"gp_constant_{i}": np.float64(p.constant),
                    f"gp_length_scale_{i}": np.float64(p.length_scale[0]) if one else p.length_scale,
                    f"gp_noise_level_{i}": np.float64(p.noise_level), f"gp_y_mean_{i}": p.y_mean,
                    f"gp_y_std_{i}": p.y_std}
        return out

    def _extra_meta(self):
        return {"nu": self.nu}

    @classmethod
    def meta_kwargs(cls, meta, path):
        return {"nu": meta_value(meta, "nu", path, lambda v: is_real(v) and v in GP_NUS, f"one of {GP_NUS}")}

    def _load_pieces(self, a):
        n, dim = self._pca.basis.shape[0], self.n_inputs
        self._pieces = []
        for i, (X, _) in enumerate(self._piece_data()):
            m = len(X)
            if dim == 1:
                u = a.get(f"gp_k_train_{i}", (m,))[:, None]
                ls = np.array([a.scalar(f"gp_length_scale_{i}")])
            else:
                u, ls = a.get(f"gp_u_train_{i}", (m, 2)), a.get(f"gp_length_scale_{i}", (2,))
            piece = GpPiece(trend=a.get(f"gp_trend_{i}", (1 + dim, n)), u_train=u,
                            alpha=a.get(f"gp_alpha_{i}", (m, n)), constant=a.scalar(f"gp_constant_{i}"),
                            length_scale=ls, nu=self.nu, y_mean=a.get(f"gp_y_mean_{i}", (n,)),
                            y_std=a.get(f"gp_y_std_{i}", (n,)), noise_level=a.scalar(f"gp_noise_level_{i}"))
            if not np.allclose(piece.u_train, X / self.unit, rtol=0, atol=1e-12):
                raise CorruptModelError(f"{a.path}: gp_{'k' if dim == 1 else 'u'}_train_{i} is not the piece's "
                                        "training inputs")
            if np.any(piece.length_scale <= 0):
                raise CorruptModelError(f"{a.path}: gp_length_scale_{i} must be positive")
            self._pieces.append(piece)
