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

Over step length x step duration (issue [recovery]): :class:`TimingGenerator` and its kinds
``linear`` (the baseline: bilinear on the library's (k, ssp) grid, per branch), ``gp`` (an
anisotropic Matern GP over (k, ssp) around a plane) and ``nn`` (a 2-input ReLU MLP), each
``predict(k_m, ssp_s) -> x`` for the parameterization of that duration
(``parameterization(with_ssp(cfg, ssp_s))``: the same 72 parameters and projection at every
duration). Their own format (``meta.json`` format ``crunner-timing-generator``, version
:data:`TIMING_FORMAT_VERSION`); the 1-D format above is unchanged.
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


class _PiecewisePca(ABC):
    """What :class:`Generator` (over k) and :class:`TimingGenerator` (over (k, ssp)) share:
    the parameters standardized and compressed by PCA, one model per piece between the branch
    breaks, and the folder format (``meta.json`` written last, ``arrays.npz``).

    A subclass names its inputs X (``k_train`` (n,) or ``U_train`` (n, 2)) and says how a point
    falls into a piece (:meth:`_piece_of`), how its training inputs are saved, loaded and
    checked, and which keys its ``meta.json`` adds."""

    kind: str
    # stated tolerance: largest error at a training point, in units of each parameter's standard
    # deviation over the training set (PCA truncation included); checked by the tests
    train_tol_std: float
    what: str                  # "generator" / "timing generator", in messages
    format_version: int
    retrain: str               # the command that writes this format

    def __init__(self, n_components: int, seed: int):
        if n_components < 1:
            raise ValueError(f"n_components must be >= 1, got {n_components}")
        self.n_components, self.seed = n_components, seed
        self.info: dict = {}      # free-form provenance saved in meta.json (e.g. the library fingerprint)
        self.P_train: np.ndarray | None = None
        self.breaks_m = np.zeros(0)
        self.explained_variance = float("nan")
        self._pca: _Pca | None = None
        self._pieces: list = []       # one fitted model per piece between the breaks

    # ---- inputs (per subclass) -------------------------------------------------------------
    @property
    @abstractmethod
    def _X_train(self) -> np.ndarray:
        """The training inputs, one row (or entry) per training point."""

    @abstractmethod
    def _piece_of(self, X: np.ndarray) -> np.ndarray:
        """The piece of each input."""

    @classmethod
    @abstractmethod
    def _registry(cls) -> dict:
        """kind -> class of this format."""

    @abstractmethod
    def _input_arrays(self) -> dict:
        """The training inputs as arrays.npz entries."""

    @abstractmethod
    def _input_meta(self) -> dict:
        """The meta.json keys of this format (besides the common ones)."""

    @abstractmethod
    def _load_inputs(self, a: "_Arrays", meta: dict, n_params: int) -> None:
        """Set the training inputs, ``P_train`` and ``breaks_m`` from ``a``; a ``ValueError`` where
        they are inconsistent."""

    # ---- save / load -----------------------------------------------------------------------
    def _require_fitted(self) -> None:
        if self._pca is None:
            raise RuntimeError(f"{self.kind} {self.what} is not fitted")

    def save(self, folder: str | Path, info: dict | None = None) -> Path:
        """Write the model to ``folder``; ``info`` (JSON-able) replaces :attr:`info` and is saved with it."""
        self._require_fitted()
        folder = Path(folder)
        if info is not None:
            self.info = dict(info)
        arrays = {**self._input_arrays(), "P_train": self.P_train, "breaks_m": self.breaks_m,
                  "pca_mean": self._pca.mean, "pca_scale": self._pca.scale, "pca_basis": self._pca.basis,
                  **self._extra_arrays()}
        write_npz(folder / "arrays.npz", arrays)
        (folder / "weights.pt").unlink(missing_ok=True)     # 1-D format 3's torch weights, now in arrays.npz
        meta = {**self._input_meta(), "kind": self.kind, "format_version": self.format_version,
                "n_components": self.n_components, "seed": self.seed, "n_params": int(self.P_train.shape[1]),
                "explained_variance": self.explained_variance, "info": self.info, **self._extra_meta()}
        write_text_atomic(json.dumps(meta, indent=1), folder / "meta.json")   # written last: marks a complete save
        return folder

    @classmethod
    def _load(cls, folder: str | Path):
        """The model saved in ``folder``: :class:`CorruptModelError` (naming the folder or file)
        where a file is missing, unreadable, of another format or version, or inconsistent."""
        folder = Path(folder)
        meta_path, arrays_path = folder / "meta.json", folder / "arrays.npz"
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError) as exc:          # JSONDecodeError, UnicodeDecodeError: ValueErrors
            raise CorruptModelError(f"cannot read {cls.what} in {folder}: {meta_path}: {exc}") from exc
        arrays = read_npz(arrays_path, CorruptModelError, f"{cls.what}'s arrays")[1]
        if not isinstance(meta, dict):
            raise CorruptModelError(f"{meta_path}: expected a JSON object, got {type(meta).__name__}")
        for key, value in cls._format_keys().items():
            if meta.get(key) != value:
                raise CorruptModelError(f"{meta_path}: not a {cls.what} ({key} {value!r})")
        kind, version, classes = meta.get("kind"), meta.get("format_version"), cls._registry()
        if version != cls.format_version or not isinstance(kind, str) or kind not in classes:
            raise CorruptModelError(f"{meta_path}: unknown kind/version {kind}/{version} (this code reads "
                                    f"version {cls.format_version} of {tuple(classes)}; retrain with "
                                    f"`{cls.retrain}`)")
        n_components = _meta_value(meta, "n_components", meta_path, _is_int, "an integer")
        seed = _meta_value(meta, "seed", meta_path, _is_int, "an integer")
        n_params = _meta_value(meta, "n_params", meta_path, _is_int, "an integer")
        explained = _meta_value(meta, "explained_variance", meta_path)
        info = meta.get("info", {})
        if not isinstance(info, dict):
            raise CorruptModelError(f"{meta_path}: 'info' must be an object, got {info!r}")
        sub = classes[kind]
        try:
            gen = sub(n_components=n_components, seed=seed, **sub._meta_kwargs(meta, meta_path))
        except (ValueError, TypeError) as exc:
            if isinstance(exc, CorruptModelError):
                raise
            raise CorruptModelError(f"{meta_path}: {exc}") from exc
        a = _Arrays(arrays, arrays_path)
        try:
            gen._load_inputs(a, meta, n_params)
        except ValueError as exc:
            if isinstance(exc, CorruptModelError):
                raise
            raise CorruptModelError(f"{arrays_path}: {exc}") from exc
        basis = a.get("pca_basis", (None, n_params))
        if not 1 <= len(basis) <= n_components:
            raise CorruptModelError(f"{arrays_path}: {len(basis)} principal components, "
                                    f"meta.json allows 1 to {n_components}")
        gen._pca = _Pca(a.get("pca_mean", (n_params,)), a.get("pca_scale", (n_params,)), basis)
        gen.explained_variance = float(explained)
        gen.info = info
        gen._load_extra(a)
        return gen

    @classmethod
    def _format_keys(cls) -> dict:
        """meta.json keys that must hold these values (beyond kind and version)."""
        return {}

    def size_bytes(self, folder: str | Path) -> int:
        return sum(f.stat().st_size for f in Path(folder).iterdir() if f.is_file())

    # ---- pieces ----------------------------------------------------------------------------
    def _piece_data(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(inputs, PCA components) of the training points of each piece."""
        X = self._X_train
        piece, C = self._piece_of(X), self._pca.encode(self.P_train)
        return [(X[piece == i], C[piece == i]) for i in range(len(self.breaks_m) + 1)]

    def _fit_pieces(self) -> None:
        self._pieces = [self._fit(X, C) for X, C in self._piece_data()]

    def _decode(self, X: np.ndarray, pieces: list, predict_piece) -> np.ndarray:
        """Parameters (n, p) at the inputs ``X`` (inside the domain) through ``predict_piece(model,
        X)`` on the models ``pieces``."""
        C = np.empty((len(X), self._pca.basis.shape[0]))
        piece = self._piece_of(X)
        for i, model in enumerate(pieces):
            if np.any(piece == i):
                C[piece == i] = predict_piece(model, X[piece == i])
        return self._pca.decode(C)

    # ---- per model -----------------------------------------------------------------------
    @abstractmethod
    def _fit(self, X: np.ndarray, C: np.ndarray):
        """A model of one piece: its inputs X -> PCA components C (m, n)."""

    @abstractmethod
    def _predict(self, model, X: np.ndarray) -> np.ndarray: ...

    @classmethod
    def _meta_kwargs(cls, meta: dict, path: Path) -> dict:
        """The constructor's model arguments from ``meta.json``."""
        return {}

    def _extra_arrays(self) -> dict:
        return {}

    def _extra_meta(self) -> dict:
        return {}

    def _load_extra(self, arrays: "_Arrays") -> None:
        self._fit_pieces()


class Generator(_PiecewisePca):
    """k [m] -> primitive parameter vector."""

    what, format_version, retrain = "generator", FORMAT_VERSION, "crunner learn"

    def __init__(self, n_components: int = 6, seed: int = 0):
        super().__init__(n_components, seed)
        self.k_train: np.ndarray | None = None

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
        if not np.all(np.isfinite(self.breaks_m)):
            raise ValueError(f"breaks must be finite, got {self.breaks_m.tolist()}")
        self._check_pieces()
        self._pca, self.explained_variance = _Pca.fit(self.P_train, self.n_components)
        self._fit_pieces()
        return self

    def predict(self, k_m) -> np.ndarray:
        """Parameters for step length(s) ``k_m`` [m]: shape (p,) for a scalar, else (n, p)."""
        return self._predict_with(k_m, self._pieces, self._predict)

    @property
    def k_range(self) -> tuple[float, float]:
        return float(self.k_train[0]), float(self.k_train[-1])

    @staticmethod
    def load(folder: str | Path) -> "Generator":
        """The generator saved in ``folder``: :class:`CorruptModelError` (naming the folder or file)
        where a file is missing, unreadable, of another format version or inconsistent."""
        return Generator._load(folder)

    # ---- inputs ----------------------------------------------------------------------------
    @property
    def _X_train(self) -> np.ndarray:
        return self.k_train

    @classmethod
    def _registry(cls) -> dict:
        return _CLASSES

    def _input_arrays(self) -> dict:
        return {"k_train": self.k_train}

    def _input_meta(self) -> dict:
        return {"k_range_m": list(self.k_range)}

    def _load_inputs(self, a: "_Arrays", meta: dict, n_params: int) -> None:
        self.k_train = a.get("k_train", (None,))
        self.P_train = a.get("P_train", (len(self.k_train), n_params))
        self.breaks_m = a.get("breaks_m", (None,))
        if len(self.k_train) < 2 or np.any(np.diff(self.k_train) < 0) or np.any(np.diff(self.breaks_m) < 0):
            raise ValueError("k_train must be sorted with two entries or more, and breaks_m sorted")
        self._check_pieces()

    def _piece_of(self, k: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.breaks_m, k, side="left")

    def _check_pieces(self) -> None:
        counts = np.bincount(self._piece_of(self.k_train), minlength=len(self.breaks_m) + 1)
        if np.any(counts < 2):
            raise ValueError(f"every piece between the breaks {self.breaks_m.tolist()} m needs two "
                             f"training points, got {counts.tolist()}")

    def _predict_with(self, k_m, pieces: list, predict_piece) -> np.ndarray:
        """:meth:`predict` through ``predict_piece(model, k)`` on the models ``pieces``."""
        self._require_fitted()
        k = np.atleast_1d(np.asarray(k_m, float))
        lo, hi = self.k_range
        tol = 1e-9 * max(1.0, hi - lo)
        if not np.all(np.isfinite(k)) or np.any(k < lo - tol) or np.any(k > hi + tol):
            raise OutOfRangeError(f"step length {k_m} m outside the trained range [{lo:.4f}, {hi:.4f}] m")
        P = self._decode(np.clip(k, lo, hi), pieces, predict_piece)
        return P[0] if np.ndim(k_m) == 0 else P


class InterpGenerator(Generator):
    """Linear interpolation between library neighbours (the baseline)."""

    kind = "interp"
    train_tol_std = 1e-9

    def _fit(self, k, C):
        return k, C

    def _predict(self, model, k):
        return interp_extended(*model, k)


def interp_extended(k_train: np.ndarray, C: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Piecewise linear through (``k_train`` (m,) sorted, ``C`` (m, n)) at ``k``, extended
    linearly past the ends (a piece next to a break is asked for step lengths up to the break)."""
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
        return mlp_forward(self.layers, self.scale_k(k)[:, None]) * self.c_scale


def mlp_forward(layers: list, h: np.ndarray) -> np.ndarray:
    """A ReLU MLP's forward pass in float64, as torch's ``Linear`` (x W^T + b) and ``ReLU``:
    ``layers`` [(weight (out, in), bias (out,))], a ReLU between them; ``h`` (m, in)."""
    for j, (w, b) in enumerate(layers):
        h = h @ w.T + b
        if j < len(layers) - 1:
            h = np.maximum(h, 0.0)
    return h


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


# ---- over step length x step duration (issue [recovery] item 2) ----------------------------
TIMING_FORMAT = "crunner-timing-generator"
TIMING_FORMAT_VERSION = 1


def break_curves(durations_s: np.ndarray, breaks: list) -> np.ndarray:
    """The branch breaks of a timing library as curves over the duration: ``breaks`` [m], one
    sorted list per duration (:func:`crunner_gym.primitives.library.find_breaks` of its file),
    as an array (n_breaks, n_durations). Every duration needs as many breaks (break j of each
    duration is the same jump, drawn as a piecewise-linear curve k_j(ssp) between them);
    ValueError otherwise."""
    counts = [len(b) for b in breaks]
    if len(breaks) != len(durations_s) or len(set(counts)) > 1:
        raise ValueError(f"every duration needs the same number of branch breaks to join them into curves, "
                         f"got {dict(zip([float(d) for d in durations_s], counts))}")
    return np.array([np.sort(np.asarray(b, float)) for b in breaks], float).reshape(len(durations_s), -1).T


@dataclass
class GpPiece2D:
    """The GP posterior mean of one branch over u = (k / k_unit, ssp / ssp_unit), as
    scikit-learn's ``GaussianProcessRegressor`` (``normalize_y=True``, anisotropic kernel
    constant x Matern(length_scale (2,), nu) + white noise) computes it, around the branch's
    least-squares plane a + b k + c ssp."""

    trend: np.ndarray         # (3, n): the plane per PCA component, in (1, k [m], ssp [s])
    u_train: np.ndarray       # (m, 2) the scaled training inputs
    alpha: np.ndarray         # (m, n) dual coefficients
    constant: float
    length_scale: np.ndarray  # (2,) in units of u
    nu: float
    y_mean: np.ndarray        # (n,)
    y_std: np.ndarray         # (n,)
    noise_level: float = 0.0  # provenance only

    def predict(self, U: np.ndarray, u: np.ndarray) -> np.ndarray:
        """At the raw inputs ``U`` (m, 2) = (k [m], ssp [s]), scaled inputs ``u``."""
        d = np.sqrt(np.sum((u[:, None, :] / self.length_scale - self.u_train[None, :, :] / self.length_scale) ** 2,
                           axis=2))
        K = self.constant * _matern(d, self.nu)
        return plane(self.trend, U) + (K @ self.alpha) * self.y_std + self.y_mean


def fit_plane(U: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Least-squares plane a + b k + c ssp through each column of C over U = (k, ssp): (3, n)."""
    return np.linalg.lstsq(np.c_[np.ones(len(U)), U], C, rcond=None)[0]


def plane(trend: np.ndarray, U: np.ndarray) -> np.ndarray:
    return np.c_[np.ones(len(U)), U] @ trend


class TimingGenerator(_PiecewisePca):
    """(step length k [m], single-support duration ssp [s]) -> free primitive parameters x.

    Trained on a timing library (``optimization/data/timing``: one library per duration, each
    the default OCP time-scaled by ssp / 0.6, :func:`~crunner_gym.primitives.ocp_config.with_ssp`).
    Every duration's parameterization has the same 72 free parameters and the same cyclic
    projection S (equal to 1e-12: the knots sit at the same phases), so x is a function of the
    phase t / T and ``predict(k_m, ssp_s)`` is the parameter vector of a step of that duration:
    ``parameterization(with_ssp(cfg, ssp_s)).full(x, k_m)`` is its control vector, cyclic and
    impact-invariant by construction (eq. (8), (12), (13)).

    The models work on PCA components of x (as the 1-D :class:`Generator`), one per branch: the
    branch breaks of the durations (:func:`break_curves`) drawn as curves k_j(ssp) linear
    between the durations; a point at or below a curve belongs to the branch below it.
    Domain: ssp within the trained durations; k within the trained range of the duration, linear
    in ssp between two durations (so the frontier, not its hull); outside: :class:`OutOfRangeError`.
    """

    what, format_version, retrain = "timing generator", TIMING_FORMAT_VERSION, "crunner learn --timing"

    def __init__(self, n_components: int = 20, seed: int = 0):
        super().__init__(n_components, seed)
        self.U_train: np.ndarray | None = None       # (m, 2): k [m], ssp [s]
        self.durations_s = np.zeros(0)
        self.k_lo_m = self.k_hi_m = np.zeros(0)        # trained k range per duration
        self.breaks_m = np.zeros((0, 0))               # (n_breaks, n_durations)

    # ---- interface -----------------------------------------------------------------------
    def fit(self, k_m, ssp_s, P, breaks_m: np.ndarray | None = None) -> "TimingGenerator":
        """Fit on step lengths ``k_m`` (m,) [m], durations ``ssp_s`` (m,) [s] (a few distinct
        values: the library files) and parameters ``P`` (m, p); ``breaks_m`` (n_breaks,
        n_durations) [m] the break curves (:func:`break_curves`; None: one branch). Every branch
        needs two points at every duration."""
        k, s, P = np.asarray(k_m, float).ravel(), np.asarray(ssp_s, float).ravel(), np.asarray(P, float)
        if P.ndim != 2 or not len(k) == len(s) == len(P) or not (np.all(np.isfinite(k)) and np.all(np.isfinite(s))
                                                               and np.all(np.isfinite(P))):
            raise ValueError(f"fit needs finite k (m,), ssp (m,) and P (m, p), got {k.shape}, {s.shape}, {P.shape}")
        order = np.lexsort((k, s))
        self._set_inputs(np.c_[k, s][order])
        if len(self.durations_s) < 2:
            raise ValueError(f"fit needs two durations or more, got {self.durations_s.tolist()}")
        self.P_train = P[order]
        self.breaks_m = (np.zeros((0, len(self.durations_s))) if breaks_m is None
                         else np.asarray(breaks_m, float).reshape(-1, len(self.durations_s)))
        self._check_pieces()
        self._pca, self.explained_variance = _Pca.fit(self.P_train, self.n_components)
        self._fit_pieces()
        return self

    def predict(self, k_m, ssp_s) -> np.ndarray:
        """Parameters x for step length(s) ``k_m`` [m] at single-support duration(s) ``ssp_s``
        [s] (broadcast): shape (p,) for scalars, else (n, p)."""
        return self._predict_with(k_m, ssp_s, self._pieces, self._predict)

    def k_range(self, ssp_s: float) -> tuple[float, float]:
        """The trained step-length range [m] at duration ``ssp_s`` [s] (linear between durations)."""
        s = float(ssp_s)
        lo_s, hi_s = self.ssp_range
        if not (np.isfinite(s) and lo_s - 1e-9 <= s <= hi_s + 1e-9):
            raise OutOfRangeError(f"duration {ssp_s} s outside the trained range [{lo_s:.3f}, {hi_s:.3f}] s")
        return (float(np.interp(s, self.durations_s, self.k_lo_m)), float(np.interp(s, self.durations_s, self.k_hi_m)))

    @property
    def ssp_range(self) -> tuple[float, float]:
        return float(self.durations_s[0]), float(self.durations_s[-1])

    @staticmethod
    def load(folder: str | Path) -> "TimingGenerator":
        """The timing generator saved in ``folder``; :class:`CorruptModelError` naming the file."""
        return TimingGenerator._load(folder)

    # ---- inputs ----------------------------------------------------------------------------
    @property
    def _X_train(self) -> np.ndarray:
        return self.U_train

    @classmethod
    def _registry(cls) -> dict:
        return _TIMING_CLASSES

    @classmethod
    def _format_keys(cls) -> dict:
        return {"format": TIMING_FORMAT}

    def _input_arrays(self) -> dict:
        return {"U_train": self.U_train}

    def _input_meta(self) -> dict:
        return {"format": TIMING_FORMAT, "durations_s": self.durations_s.tolist()}

    def _set_inputs(self, U: np.ndarray) -> None:
        """The training inputs (m, 2), sorted by duration then step length, and what follows from them."""
        self.U_train, self.durations_s = U, np.unique(U[:, 1])
        self.k_lo_m = np.array([U[U[:, 1] == v, 0].min() for v in self.durations_s])
        self.k_hi_m = np.array([U[U[:, 1] == v, 0].max() for v in self.durations_s])

    def _load_inputs(self, a: "_Arrays", meta: dict, n_params: int) -> None:
        U = a.get("U_train", (None, 2))
        self._set_inputs(U)
        if not np.allclose(self.durations_s, np.asarray(meta.get("durations_s", []), float)):
            raise ValueError("the training durations differ from meta.json's")
        self.P_train = a.get("P_train", (len(U), n_params))
        self.breaks_m = a.get("breaks_m", (None, len(self.durations_s)))
        self._check_pieces()

    def _piece_of(self, U: np.ndarray) -> np.ndarray:
        """The branch of each (k, ssp): the number of break curves strictly below k at ssp."""
        if not len(self.breaks_m):
            return np.zeros(len(U), int)
        curves = np.array([np.interp(U[:, 1], self.durations_s, b) for b in self.breaks_m])   # (n_b, m)
        return np.sum(curves < U[None, :, 0], axis=0)

    def _check_pieces(self) -> None:
        piece, d = self._piece_of(self.U_train), self.U_train[:, 1]
        for i in range(len(self.breaks_m) + 1):
            counts = [int(np.sum((piece == i) & (d == v))) for v in self.durations_s]
            if min(counts) < 2:
                raise ValueError(f"branch {i} between the break curves has fewer than two points at a duration "
                                 f"({dict(zip(self.durations_s.tolist(), counts))})")

    def _predict_with(self, k_m, ssp_s, pieces: list, predict_piece) -> np.ndarray:
        self._require_fitted()
        k, s = np.broadcast_arrays(np.atleast_1d(np.asarray(k_m, float)), np.atleast_1d(np.asarray(ssp_s, float)))
        for kk, ss in zip(k, s):
            lo, hi = self.k_range(ss)
            if not (np.isfinite(kk) and lo - 1e-9 <= kk <= hi + 1e-9):
                raise OutOfRangeError(f"step length {kk} m outside the trained range [{lo:.4f}, {hi:.4f}] m "
                                      f"at ssp {ss} s")
        P = self._decode(np.c_[k, np.clip(s, *self.ssp_range)], pieces, predict_piece)
        return P[0] if np.ndim(k_m) == 0 and np.ndim(ssp_s) == 0 else P


class LinearTimingGenerator(TimingGenerator):
    """The baseline: per branch, piecewise linear in k within each duration (extended linearly
    past a branch's end, as :class:`InterpGenerator`), then linear in ssp between the two
    durations around ssp: a bilinear interpolation on the library's (k, ssp) grid."""

    kind = "linear"
    train_tol_std = 1e-9

    def _fit(self, U, C):
        d = U[:, 1]
        return [(U[d == v, 0], C[d == v]) for v in self.durations_s]

    def _predict(self, model, U):
        j = np.clip(np.searchsorted(self.durations_s, U[:, 1], side="right") - 1, 0, len(self.durations_s) - 2)
        d0, d1 = self.durations_s[j], self.durations_s[j + 1]
        w = ((U[:, 1] - d0) / (d1 - d0))[:, None]
        out = np.empty((len(U), model[0][1].shape[1]))
        for i in np.unique(j):
            rows = j == i
            c0 = interp_extended(*model[i], U[rows, 0])
            c1 = interp_extended(*model[i + 1], U[rows, 0])
            out[rows] = (1.0 - w[rows]) * c0 + w[rows] * c1
        return out


class GpTimingGenerator(TimingGenerator):
    """A GP per branch over (k, ssp) around a least-squares plane: constant x anisotropic Matern
    (nu) + white noise on u = (k / 0.05 m, ssp / 0.1 s) (the library's grid spacings), so the
    length scales read in grid cells. NumPy prediction from :class:`GpPiece2D`; fitting
    (scikit-learn) in :class:`learning.generators.SklearnGpTimingGenerator`."""

    kind = "gp"
    train_tol_std = 5e-4
    UNIT = np.array([0.05, 0.1])     # [m, s] the grid spacings the inputs are scaled by

    def __init__(self, n_components: int = 20, seed: int = 0, nu: float = 1.5):
        super().__init__(n_components, seed)
        if nu not in GP_NUS:
            raise ValueError(f"Matern smoothness nu must be 0.5, 1.5 or 2.5, got {nu}")
        self.nu = nu

    def _fit(self, U, C):
        raise NotImplementedError("fitting a GP needs scikit-learn: learning.generators.make_timing_generator('gp')")

    def _predict(self, model: GpPiece2D, U):
        return model.predict(U, U / self.UNIT)

    def _extra_arrays(self):
        out = {}
        for i, p in enumerate(self._pieces):
            out |= {f"gp_trend_{i}": p.trend, f"gp_u_train_{i}": p.u_train, f"gp_alpha_{i}": p.alpha,
                    f"gp_constant_{i}": np.float64(p.constant), f"gp_length_scale_{i}": p.length_scale,
                    f"gp_noise_level_{i}": np.float64(p.noise_level), f"gp_y_mean_{i}": p.y_mean,
                    f"gp_y_std_{i}": p.y_std}
        return out

    def _extra_meta(self):
        return {"nu": self.nu}

    @classmethod
    def _meta_kwargs(cls, meta, path):
        return {"nu": _meta_value(meta, "nu", path, lambda v: _is_real(v) and v in GP_NUS, f"one of {GP_NUS}")}

    def _load_extra(self, a):
        n = self._pca.basis.shape[0]
        self._pieces = []
        for i, (U, _) in enumerate(self._piece_data()):
            m = len(U)
            piece = GpPiece2D(trend=a.get(f"gp_trend_{i}", (3, n)), u_train=a.get(f"gp_u_train_{i}", (m, 2)),
                              alpha=a.get(f"gp_alpha_{i}", (m, n)), constant=a.scalar(f"gp_constant_{i}"),
                              length_scale=a.get(f"gp_length_scale_{i}", (2,)), nu=self.nu,
                              y_mean=a.get(f"gp_y_mean_{i}", (n,)), y_std=a.get(f"gp_y_std_{i}", (n,)),
                              noise_level=a.scalar(f"gp_noise_level_{i}"))
            if not np.allclose(piece.u_train, U / self.UNIT, rtol=0, atol=1e-12):
                raise CorruptModelError(f"{a.path}: gp_u_train_{i} is not the branch's training inputs")
            if np.any(piece.length_scale <= 0):
                raise CorruptModelError(f"{a.path}: gp_length_scale_{i} must be positive")
            self._pieces.append(piece)


@dataclass
class NnPiece2D:
    """The network of one branch: inputs (k, ssp) mapped to [-1, 1] over ``lo`` .. ``hi``."""

    layers: list
    lo: np.ndarray            # (2,) [m, s]
    hi: np.ndarray
    c_scale: np.ndarray

    def scale(self, U: np.ndarray) -> np.ndarray:
        return 2.0 * (U - self.lo) / np.maximum(self.hi - self.lo, 1e-12) - 1.0

    def predict(self, U: np.ndarray) -> np.ndarray:
        return mlp_forward(self.layers, self.scale(U)) * self.c_scale


class NnTimingGenerator(TimingGenerator):
    """A ReLU MLP 2 -> hidden -> hidden -> n_components (float64) per branch; NumPy prediction
    from :class:`NnPiece2D`; training (torch) in :class:`learning.generators.TorchNnTimingGenerator`."""

    kind = "nn"
    train_tol_std = 1e-2      # measured 8e-3 on the shipped timing library (65 entries, 72 outputs)

    def __init__(self, n_components: int = 20, seed: int = 0, hidden: int = 256, epochs: int = 3000,
                 weight_decay: float = 1e-3):
        super().__init__(n_components, seed)
        self.hidden, self.epochs, self.weight_decay = hidden, epochs, weight_decay

    def _fit(self, U, C):
        raise NotImplementedError("training the network needs torch: learning.generators.make_timing_generator('nn')")

    def _predict(self, model: NnPiece2D, U):
        return model.predict(U)

    def _extra_arrays(self):
        out = {}
        for i, p in enumerate(self._pieces):
            out |= {f"nn_c_scale_{i}": p.c_scale, f"nn_range_{i}": np.array([p.lo, p.hi])}
            for j, (w, b) in enumerate(p.layers):
                out |= {f"nn_weight_{i}_{j}": w, f"nn_bias_{i}_{j}": b}
        return out

    def _extra_meta(self):
        return {"hidden": self.hidden, "epochs": self.epochs, "weight_decay": self.weight_decay}

    _meta_kwargs = NnGenerator._meta_kwargs

    def _load_extra(self, a):
        n, h = self._pca.basis.shape[0], self.hidden
        sizes = [(h, 2), *[(h, h)] * (NN_LAYERS - 2), (n, h)]
        self._pieces = []
        for i in range(len(self.breaks_m) + 1):
            layers = [(a.get(f"nn_weight_{i}_{j}", s), a.get(f"nn_bias_{i}_{j}", s[:1])) for j, s in enumerate(sizes)]
            lo, hi = a.get(f"nn_range_{i}", (2, 2))
            self._pieces.append(NnPiece2D(layers, lo, hi, a.get(f"nn_c_scale_{i}", (n,))))


_TIMING_CLASSES = {"linear": LinearTimingGenerator, "gp": GpTimingGenerator, "nn": NnTimingGenerator}
TIMING_KINDS = tuple(_TIMING_CLASSES)
