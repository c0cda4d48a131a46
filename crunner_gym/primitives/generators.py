"""Learned primitive generators at run time: step length k -> primitive parameters (paper sec. IV, ref. [4]).

Three models behind one interface (:class:`Generator`): ``interp`` (linear
interpolation between library neighbours, the baseline), ``gp`` (a Gaussian
process, Matern kernel around a linear mean) and ``nn`` (a ReLU MLP).
Each works on the primitives' free parameters, standardized and compressed by
PCA (``n_components`` is stored with the model and its explained variance
reported; :mod:`learning.dataset` says how many and why). Where the optima
jump to another branch (``breaks_m``, :func:`optimization.library.find_breaks`)
each model is fitted per piece; a step length in the interval of a jump is
predicted by the piece below.

This module is NumPy only: it fits ``interp``, and it *predicts* with ``gp`` and
``nn`` from stored arrays. Fitting the GP (scikit-learn) and the network (torch)
is offline, in :mod:`learning.generators` (which also holds the model selection
of the kernel and the architecture); the fitted models are exported to the
arrays this module predicts from, so a saved generator loads and predicts
without scikit-learn or torch installed.

Save/load: a folder with ``meta.json`` (kind, version, ranges, sizes) and
``arrays.npz`` (normalization, PCA basis, training data and, per piece, the GP's
or the network's arrays; read with ``allow_pickle=False``). No pickled objects.
A missing, unreadable or inconsistent file raises :class:`CorruptModelError`
naming it; a step length outside the training range raises :class:`OutOfRangeError`.
"""

from __future__ import annotations

import json
import math
import numbers
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crunner_gym.errors import InputError
from crunner_gym.io import read_npz, write_npz, write_text_atomic

# 2: Matern GP kernel, ``info`` in meta.json; 3: pieces between breaks, GP linear mean and nu;
# 4: GP and NN stored as NumPy arrays (arrays.npz, no weights.pt) for prediction without sklearn/torch
FORMAT_VERSION = 4
KINDS = ("interp", "gp", "nn")
GP_NUS = (0.5, 1.5, 2.5)     # the Matern smoothness values with a closed form (NumPy here, sklearn offline)


class OutOfRangeError(InputError):
    """A step length outside the range the generator was trained on."""


class CorruptModelError(InputError):
    """A saved generator folder is missing files or has inconsistent contents."""


def _standardize(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, scale, standardized P); a constant parameter keeps scale 1."""
    mean, scale = P.mean(axis=0), P.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    return mean, scale, (P - mean) / scale


def explained_variance_ratio(P: np.ndarray) -> np.ndarray:
    """Fraction of the standardized variance of the rows of ``P`` along each principal component."""
    s = np.linalg.svd(_standardize(np.asarray(P, float))[2], compute_uv=False)
    return s ** 2 / max(np.sum(s ** 2), 1e-300)


MIN_EXPLAINED = 1.0 - 1e-9     # fraction of the standardized parameter variance kept by the PCA (learning.dataset)


def choose_n_components(x: np.ndarray, min_explained: float = MIN_EXPLAINED) -> int:
    """The fewest principal components explaining ``min_explained`` of the standardized variance."""
    ratio = explained_variance_ratio(x)
    return int(min(np.searchsorted(np.cumsum(ratio), min_explained - 1e-15) + 1, len(ratio)))


def fit_line(k: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Least-squares line a + b k through each column of C: (2, n) = [a; b]."""
    return np.linalg.lstsq(np.c_[np.ones_like(k), k], C, rcond=None)[0]


def eval_line(trend: np.ndarray, k: np.ndarray) -> np.ndarray:
    """The lines of :func:`fit_line` at ``k`` (m,): (m, n)."""
    return np.c_[np.ones_like(k), k] @ trend


class _Pca:
    """Standardization + PCA of the parameter vectors (numpy SVD)."""

    def __init__(self, mean: np.ndarray, scale: np.ndarray, basis: np.ndarray):
        self.mean, self.scale, self.basis = mean, scale, basis     # basis: (n_components, n_params)

    @classmethod
    def fit(cls, P: np.ndarray, n_components: int) -> tuple["_Pca", float]:
        mean, scale, Z = _standardize(P)
        _, s, vt = np.linalg.svd(Z, full_matrices=False)
        n = min(n_components, len(s))
        explained = float(np.sum(s[:n] ** 2) / max(np.sum(s ** 2), 1e-300))
        return cls(mean, scale, vt[:n]), explained

    def encode(self, P: np.ndarray) -> np.ndarray:
        return ((P - self.mean) / self.scale) @ self.basis.T

    def decode(self, C: np.ndarray) -> np.ndarray:
        return (C @ self.basis) * self.scale + self.mean


# ---- reading a saved folder ---------------------------------------------------------------
def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


class _Arrays:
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


def _meta_value(meta: dict, key: str, path: Path, check=_is_real, what: str = "a number"):
    if key not in meta:
        raise CorruptModelError(f"{path} lacks {key!r}")
    if not check(meta[key]):
        raise CorruptModelError(f"{path}: {key!r} must be {what}, got {meta[key]!r}")
    return meta[key]


class Generator(ABC):
    """k [m] -> primitive parameter vector."""

    kind: str
    # stated tolerance: largest error at a training point, in units of each parameter's standard
    # deviation over the training set (PCA truncation included); checked by the tests
    train_tol_std: float

    def __init__(self, n_components: int = 6, seed: int = 0):
        if n_components < 1:
            raise ValueError(f"n_components must be >= 1, got {n_components}")
        self.n_components, self.seed = n_components, seed
        self.info: dict = {}      # free-form provenance saved in meta.json (e.g. the library fingerprint)
        self.k_train: np.ndarray | None = None
        self.P_train: np.ndarray | None = None
        self.breaks_m = np.zeros(0)
        self.explained_variance = float("nan")
        self._pca: _Pca | None = None
        self._pieces: list = []       # one fitted model per piece between the breaks

    # ---- interface -----------------------------------------------------------------------
    def fit(self, k_m: np.ndarray, P: np.ndarray, breaks_m=()) -> "Generator":
        """Fit on step lengths ``k_m`` (n,) [m] and parameters ``P`` (n, p).

        ``breaks_m``: step lengths [m] where the optima jump from one branch to another
        (:func:`optimization.library.find_breaks`); one model is fitted per piece between them,
        each piece needs two training points, and a step length at or below a break is
        predicted by the piece below it. ``gp`` and ``nn`` fit only through
        :func:`learning.generators.make_generator` (scikit-learn, torch)."""
        k_m, P = np.asarray(k_m, float).ravel(), np.asarray(P, float)
        if P.ndim != 2 or len(P) != len(k_m) or len(k_m) < 2:
            raise ValueError(f"fit needs k (n,) and P (n, p) with n >= 2, got {k_m.shape}, {P.shape}")
        if not (np.all(np.isfinite(k_m)) and np.all(np.isfinite(P))):
            raise ValueError("fit data must be finite")
        order = np.argsort(k_m)
        self.k_train, self.P_train = k_m[order], P[order]
        self.breaks_m = np.sort(np.asarray(breaks_m, float).ravel())
        counts = np.bincount(self._piece_of(self.k_train), minlength=len(self.breaks_m) + 1)
        if not np.all(np.isfinite(self.breaks_m)) or np.any(counts < 2):
            raise ValueError(f"every piece between the breaks {self.breaks_m.tolist()} m needs two "
                             f"training points, got {counts.tolist()}")
        self._pca, self.explained_variance = _Pca.fit(self.P_train, self.n_components)
        self._fit_pieces()
        return self

    def predict(self, k_m) -> np.ndarray:
        """Parameters for step length(s) ``k_m`` [m]: shape (p,) for a scalar, else (n, p)."""
        return self._predict_with(k_m, self._pieces, self._predict)

    @property
    def k_range(self) -> tuple[float, float]:
        return float(self.k_train[0]), float(self.k_train[-1])

    def save(self, folder: str | Path, info: dict | None = None) -> Path:
        """Write the model to ``folder``; ``info`` (JSON-able) replaces :attr:`info` and is saved with it."""
        if self._pca is None:
            raise RuntimeError(f"{self.kind} generator is not fitted")
        folder = Path(folder)
        if info is not None:
            self.info = dict(info)
        arrays = {"k_train": self.k_train, "P_train": self.P_train, "breaks_m": self.breaks_m,
                  "pca_mean": self._pca.mean, "pca_scale": self._pca.scale, "pca_basis": self._pca.basis,
                  **self._extra_arrays()}
        write_npz(folder / "arrays.npz", arrays)
        (folder / "weights.pt").unlink(missing_ok=True)     # format 3's torch weights, now in arrays.npz
        meta = {"kind": self.kind, "format_version": FORMAT_VERSION, "n_components": self.n_components,
                "seed": self.seed, "k_range_m": list(self.k_range), "n_params": int(self.P_train.shape[1]),
                "explained_variance": self.explained_variance, "info": self.info, **self._extra_meta()}
        write_text_atomic(json.dumps(meta, indent=1), folder / "meta.json")   # written last: marks a complete save
        return folder

    @staticmethod
    def load(folder: str | Path) -> "Generator":
        """The generator saved in ``folder``: :class:`CorruptModelError` (naming the folder or file)
        where a file is missing, unreadable, of another format version or inconsistent."""
        folder = Path(folder)
        meta_path, arrays_path = folder / "meta.json", folder / "arrays.npz"
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError) as exc:          # JSONDecodeError, UnicodeDecodeError: ValueErrors
            raise CorruptModelError(f"cannot read generator in {folder}: {meta_path}: {exc}") from exc
        arrays = read_npz(arrays_path, CorruptModelError, "generator's arrays")[1]
        if not isinstance(meta, dict):
            raise CorruptModelError(f"{meta_path}: expected a JSON object, got {type(meta).__name__}")
        kind, version = meta.get("kind"), meta.get("format_version")
        if version != FORMAT_VERSION or not isinstance(kind, str) or kind not in _CLASSES:
            raise CorruptModelError(f"{meta_path}: unknown kind/version {kind}/{version} (this code reads "
                                    f"version {FORMAT_VERSION} of {KINDS}; retrain with `crunner learn`)")
        n_components = _meta_value(meta, "n_components", meta_path, _is_int, "an integer")
        seed = _meta_value(meta, "seed", meta_path, _is_int, "an integer")
        n_params = _meta_value(meta, "n_params", meta_path, _is_int, "an integer")
        explained = _meta_value(meta, "explained_variance", meta_path)
        info = meta.get("info", {})
        if not isinstance(info, dict):
            raise CorruptModelError(f"{meta_path}: 'info' must be an object, got {info!r}")
        cls = _CLASSES[kind]
        try:
            gen = cls(n_components=n_components, seed=seed, **cls._meta_kwargs(meta, meta_path))
        except (ValueError, TypeError) as exc:
            if isinstance(exc, CorruptModelError):
                raise
            raise CorruptModelError(f"{meta_path}: {exc}") from exc
        a = _Arrays(arrays, arrays_path)
        gen.k_train = a.get("k_train", (None,))
        n = len(gen.k_train)
        gen.P_train = a.get("P_train", (n, n_params))
        gen.breaks_m = a.get("breaks_m", (None,))
        basis = a.get("pca_basis", (None, n_params))
        gen._pca = _Pca(a.get("pca_mean", (n_params,)), a.get("pca_scale", (n_params,)), basis)
        if n < 2 or np.any(np.diff(gen.k_train) < 0) or np.any(np.diff(gen.breaks_m) < 0):
            raise CorruptModelError(f"{arrays_path}: k_train must be sorted with two entries or more, "
                                    f"and breaks_m sorted")
        if not 1 <= len(basis) <= n_components:
            raise CorruptModelError(f"{arrays_path}: {len(basis)} principal components, "
                                    f"meta.json allows 1 to {n_components}")
        counts = np.bincount(gen._piece_of(gen.k_train), minlength=len(gen.breaks_m) + 1)
        if np.any(counts < 2):
            raise CorruptModelError(f"{arrays_path}: a piece between the breaks has fewer than two "
                                    f"training points ({counts.tolist()})")
        gen.explained_variance = float(explained)
        gen.info = info
        gen._load_extra(a)
        return gen

    def size_bytes(self, folder: str | Path) -> int:
        return sum(f.stat().st_size for f in Path(folder).iterdir() if f.is_file())

    # ---- pieces ---------------------------------------------------------------------------
    def _piece_of(self, k: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.breaks_m, k, side="left")

    def _piece_data(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(k, PCA components) of the training points of each piece."""
        piece, C = self._piece_of(self.k_train), self._pca.encode(self.P_train)
        return [(self.k_train[piece == i], C[piece == i]) for i in range(len(self.breaks_m) + 1)]

    def _fit_pieces(self) -> None:
        self._pieces = [self._fit(k, C) for k, C in self._piece_data()]

    def _predict_with(self, k_m, pieces: list, predict_piece) -> np.ndarray:
        """:meth:`predict` through ``predict_piece(model, k)`` on the models ``pieces``."""
        if self._pca is None:
            raise RuntimeError(f"{self.kind} generator is not fitted")
        k = np.atleast_1d(np.asarray(k_m, float))
        lo, hi = self.k_range
        tol = 1e-9 * max(1.0, hi - lo)
        if not np.all(np.isfinite(k)) or np.any(k < lo - tol) or np.any(k > hi + tol):
            raise OutOfRangeError(f"step length {k_m} m outside the trained range [{lo:.4f}, {hi:.4f}] m")
        k = np.clip(k, lo, hi)
        C = np.empty((len(k), self._pca.basis.shape[0]))
        piece = self._piece_of(k)
        for i, model in enumerate(pieces):
            if np.any(piece == i):
                C[piece == i] = predict_piece(model, k[piece == i])
        P = self._pca.decode(C)
        return P[0] if np.ndim(k_m) == 0 else P

    # ---- per model -----------------------------------------------------------------------
    @abstractmethod
    def _fit(self, k: np.ndarray, C: np.ndarray):
        """A model of one piece: k (m,) [m] -> PCA components C (m, n)."""

    @abstractmethod
    def _predict(self, model, k: np.ndarray) -> np.ndarray: ...

    @classmethod
    def _meta_kwargs(cls, meta: dict, path: Path) -> dict:
        """The constructor's model arguments from ``meta.json``."""
        return {}

    def _extra_arrays(self) -> dict:
        return {}

    def _extra_meta(self) -> dict:
        return {}

    def _load_extra(self, arrays: _Arrays) -> None:
        self._fit_pieces()


class InterpGenerator(Generator):
    """Linear interpolation between library neighbours (the baseline)."""

    kind = "interp"
    train_tol_std = 1e-9

    def _fit(self, k, C):
        return k, C

    def _predict(self, model, k):
        """Piecewise linear through the training points, extended linearly past the ends (a
        piece next to a break is asked for step lengths up to the break)."""
        k_train, C = model
        inside = np.stack([np.interp(k, k_train, c) for c in C.T], axis=1)
        slope_lo = (C[1] - C[0]) / (k_train[1] - k_train[0])
        slope_hi = (C[-1] - C[-2]) / (k_train[-1] - k_train[-2])
        below, above = np.minimum(k - k_train[0], 0.0), np.maximum(k - k_train[-1], 0.0)
        return inside + below[:, None] * slope_lo + above[:, None] * slope_hi


def _matern(d: np.ndarray, nu: float) -> np.ndarray:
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
    (``normalize_y=True``) computes it from its fitted state, around the piece's linear mean.
    Kernel: constant x Matern(length_scale, nu) + white noise; the white noise enters only the
    dual coefficients (it is zero between a prediction point and a training point)."""

    trend: np.ndarray         # (2, n): the least-squares line a + b k per PCA component
    k_train: np.ndarray       # (m,) the training inputs [m]
    alpha: np.ndarray         # (m, n) dual coefficients, K(train, train)^-1 (normalized residuals)
    constant: float           # ConstantKernel's constant_value
    length_scale: float       # Matern length scale [m]
    nu: float                 # Matern smoothness (0.5, 1.5, 2.5)
    y_mean: np.ndarray        # (n,) normalize_y: mean of the residuals of the line
    y_std: np.ndarray         # (n,) normalize_y: their standard deviation (zeros handled as 1)
    noise_level: float = 0.0  # WhiteKernel's, kept for provenance; not used in prediction

    def predict(self, k: np.ndarray) -> np.ndarray:
        ls = self.length_scale
        d = np.abs(k[:, None] / ls - self.k_train[None, :] / ls)     # cdist of X / ls and X_train / ls
        K = self.constant * _matern(d, self.nu)
        return eval_line(self.trend, k) + (K @ self.alpha) * self.y_std + self.y_mean


class GpGenerator(Generator):
    """Gaussian process on the PCA components (one kernel for all: constant x Matern + white noise)
    around a linear mean in k (least squares per piece), so that past the end of a piece the
    prediction follows the piece's trend instead of falling back to a constant.

    Predicts in NumPy from the exported posterior (:class:`GpPiece`); fitting (scikit-learn) and
    the leave-one-out choice of the kernel: :class:`learning.generators.SklearnGpGenerator`."""

    kind = "gp"
    train_tol_std = 5e-4   # the white-noise term (<= 1e-6 of the normalized variance) smooths a little

    def __init__(self, n_components: int = 6, seed: int = 0, nu: float = 1.5):
        super().__init__(n_components, seed)
        if nu not in GP_NUS:
            raise ValueError(f"Matern smoothness nu must be 0.5, 1.5 or 2.5, got {nu}")
        self.nu = nu

    def _fit(self, k, C):
        raise NotImplementedError("fitting a GP needs scikit-learn: learning.generators.make_generator('gp')")

    def _predict(self, model: GpPiece, k):
        return model.predict(k)

    def _extra_arrays(self):
        out = {}
        for i, p in enumerate(self._pieces):
            out |= {f"gp_trend_{i}": p.trend, f"gp_k_train_{i}": p.k_train, f"gp_alpha_{i}": p.alpha,
                    f"gp_constant_{i}": np.float64(p.constant), f"gp_length_scale_{i}": np.float64(p.length_scale),
                    f"gp_noise_level_{i}": np.float64(p.noise_level),
                    f"gp_y_mean_{i}": p.y_mean, f"gp_y_std_{i}": p.y_std}
        return out

    def _extra_meta(self):
        return {"nu": self.nu}

    @classmethod
    def _meta_kwargs(cls, meta, path):
        return {"nu": _meta_value(meta, "nu", path, lambda v: _is_real(v) and v in GP_NUS, f"one of {GP_NUS}")}

    def _load_extra(self, a):
        n = self._pca.basis.shape[0]
        self._pieces = []
        for i, (k, _) in enumerate(self._piece_data()):
            m = len(k)
            piece = GpPiece(trend=a.get(f"gp_trend_{i}", (2, n)), k_train=a.get(f"gp_k_train_{i}", (m,)),
                            alpha=a.get(f"gp_alpha_{i}", (m, n)), constant=a.scalar(f"gp_constant_{i}"),
                            length_scale=a.scalar(f"gp_length_scale_{i}"), nu=self.nu,
                            y_mean=a.get(f"gp_y_mean_{i}", (n,)), y_std=a.get(f"gp_y_std_{i}", (n,)),
                            noise_level=a.scalar(f"gp_noise_level_{i}"))
            if not np.array_equal(piece.k_train, k):
                raise CorruptModelError(f"{a.path}: gp_k_train_{i} is not the piece's training inputs")
            if piece.length_scale <= 0:
                raise CorruptModelError(f"{a.path}: gp_length_scale_{i} must be positive")
            self._pieces.append(piece)


NN_LAYERS = 3     # Linear(1, h), ReLU, Linear(h, h), ReLU, Linear(h, n_components)


@dataclass
class NnPiece:
    """The network of one piece, its input range [m] (mapped to [-1, 1]) and output scale."""

    layers: list              # [(weight (out, in), bias (out,))] per Linear, a ReLU between them
    k_lo_m: float
    k_hi_m: float
    c_scale: np.ndarray

    def scale_k(self, k: np.ndarray) -> np.ndarray:
        return 2.0 * (k - self.k_lo_m) / max(self.k_hi_m - self.k_lo_m, 1e-12) - 1.0

    def predict(self, k: np.ndarray) -> np.ndarray:
        """The forward pass in float64, as torch's ``Linear`` (x W^T + b) and ``ReLU``."""
        h = self.scale_k(k)[:, None]
        for j, (w, b) in enumerate(self.layers):
            h = h @ w.T + b
            if j < len(self.layers) - 1:
                h = np.maximum(h, 0.0)
        return h * self.c_scale


class NnGenerator(Generator):
    """A ReLU MLP 1 -> hidden -> hidden -> n_components (float64) per piece.

    Predicts in NumPy from the exported weights (:class:`NnPiece`); training (torch: AdamW, then
    L-BFGS) and the leave-one-out choice of the architecture:
    :class:`learning.generators.TorchNnGenerator`. ``epochs`` and ``weight_decay`` are the
    training settings, kept in meta.json."""

    kind = "nn"
    train_tol_std = 1e-4

    def __init__(self, n_components: int = 6, seed: int = 0, hidden: int = 256, epochs: int = 3000,
                 weight_decay: float = 1e-3):
        super().__init__(n_components, seed)
        self.hidden, self.epochs, self.weight_decay = hidden, epochs, weight_decay

    def _fit(self, k, C):
        raise NotImplementedError("training the network needs torch: learning.generators.make_generator('nn')")

    def _predict(self, model: NnPiece, k):
        return model.predict(k)

    def _extra_arrays(self):
        out = {}
        for i, p in enumerate(self._pieces):
            out |= {f"nn_c_scale_{i}": p.c_scale, f"nn_k_range_{i}": np.array([p.k_lo_m, p.k_hi_m])}
            for j, (w, b) in enumerate(p.layers):
                out |= {f"nn_weight_{i}_{j}": w, f"nn_bias_{i}_{j}": b}
        return out

    def _extra_meta(self):
        return {"hidden": self.hidden, "epochs": self.epochs, "weight_decay": self.weight_decay}

    @classmethod
    def _meta_kwargs(cls, meta, path):
        return {"hidden": _meta_value(meta, "hidden", path, lambda v: _is_int(v) and v >= 1, "a positive integer"),
                "epochs": _meta_value(meta, "epochs", path, _is_int, "an integer"),
                "weight_decay": _meta_value(meta, "weight_decay", path)}

    def _load_extra(self, a):
        n, h = self._pca.basis.shape[0], self.hidden
        sizes = [(h, 1), *[(h, h)] * (NN_LAYERS - 2), (n, h)]     # (out, in) per Linear
        self._pieces = []
        for i in range(len(self.breaks_m) + 1):
            layers = [(a.get(f"nn_weight_{i}_{j}", s), a.get(f"nn_bias_{i}_{j}", s[:1])) for j, s in enumerate(sizes)]
            k_lo, k_hi = a.get(f"nn_k_range_{i}", (2,))
            self._pieces.append(NnPiece(layers, float(k_lo), float(k_hi), a.get(f"nn_c_scale_{i}", (n,))))


_CLASSES = {"interp": InterpGenerator, "gp": GpGenerator, "nn": NnGenerator}
