"""Learned primitive generators: step length k -> primitive parameters (paper sec. IV, ref. [4]).

Three models behind one interface (:class:`Generator`): ``interp`` (linear
interpolation between library neighbours, the baseline), ``gp`` (a Gaussian
process, scikit-learn, Matern 3/2 kernel around a linear mean) and ``nn`` (a ReLU MLP, torch).
Each works on the primitives' free parameters, standardized and compressed by
PCA (``n_components`` is stored with the model and its explained variance
reported; :mod:`learning.dataset` says how many and why). Where the optima
jump to another branch (``breaks_m``, :func:`optimization.library.find_breaks`)
each model is fitted per piece; a step length in the interval of a jump is
predicted by the piece below. The GP kernel was chosen by leave-one-out on the
shipped library, the network on the first, 10-entry one (class docstrings).

Save/load: a folder with ``meta.json`` (kind, version, ranges, sizes),
``arrays.npz`` (normalization, PCA basis, training data; read with
``allow_pickle=False``) and, for ``nn``, ``weights.pt`` (a torch state dict,
loaded with ``weights_only=True``). No pickled objects. A step length outside
the training range raises :class:`OutOfRangeError`.
"""

from __future__ import annotations

import io
import json
import warnings
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crunner_gym.io import atomic_write, write_text_atomic

FORMAT_VERSION = 3   # 2: Matern GP kernel, ``info`` in meta.json; 3: pieces between breaks, GP linear mean and nu
KINDS = ("interp", "gp", "nn")


class OutOfRangeError(ValueError):
    """A step length outside the range the generator was trained on."""


class CorruptModelError(ValueError):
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


def _line_fit(k: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Least-squares line a + b k through each column of C: (2, n) = [a; b]."""
    return np.linalg.lstsq(np.c_[np.ones_like(k), k], C, rcond=None)[0]


def _line(trend: np.ndarray, k: np.ndarray) -> np.ndarray:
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
        predicted by the piece below it."""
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
        for i, model in enumerate(self._pieces):
            if np.any(piece == i):
                C[piece == i] = self._predict(model, k[piece == i])
        P = self._pca.decode(C)
        return P[0] if np.ndim(k_m) == 0 else P

    @property
    def k_range(self) -> tuple[float, float]:
        return float(self.k_train[0]), float(self.k_train[-1])

    def save(self, folder: str | Path, info: dict | None = None) -> Path:
        """Write the model to ``folder``; ``info`` (JSON-able) replaces :attr:`info` and is saved with it."""
        folder = Path(folder)
        if info is not None:
            self.info = dict(info)
        arrays = {"k_train": self.k_train, "P_train": self.P_train, "breaks_m": self.breaks_m,
                  "pca_mean": self._pca.mean, "pca_scale": self._pca.scale, "pca_basis": self._pca.basis,
                  **self._extra_arrays()}
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        atomic_write(folder / "arrays.npz", lambda f: f.write(buf.getvalue()), binary=True)
        self._save_extra(folder)
        meta = {"kind": self.kind, "format_version": FORMAT_VERSION, "n_components": self.n_components,
                "seed": self.seed, "k_range_m": list(self.k_range), "n_params": int(self.P_train.shape[1]),
                "explained_variance": self.explained_variance, "info": self.info, **self._extra_meta()}
        write_text_atomic(json.dumps(meta, indent=1), folder / "meta.json")   # written last: marks a complete save
        return folder

    @staticmethod
    def load(folder: str | Path) -> "Generator":
        folder = Path(folder)
        try:
            meta = json.loads((folder / "meta.json").read_text())
            with np.load(folder / "arrays.npz", allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, json.JSONDecodeError) as exc:
            raise CorruptModelError(f"cannot read generator in {folder}: {exc}") from exc
        if meta.get("format_version") != FORMAT_VERSION or meta.get("kind") not in KINDS:
            raise CorruptModelError(f"{folder}: unknown kind/version {meta.get('kind')}/{meta.get('format_version')}")
        gen = make_generator(meta["kind"], n_components=meta["n_components"], seed=meta["seed"])
        try:
            gen.k_train, gen.P_train, gen.breaks_m = arrays["k_train"], arrays["P_train"], arrays["breaks_m"]
            gen._pca = _Pca(arrays["pca_mean"], arrays["pca_scale"], arrays["pca_basis"])
        except KeyError as exc:
            raise CorruptModelError(f"{folder}/arrays.npz lacks {exc}") from exc
        if gen.P_train.shape[1] != meta["n_params"] or gen._pca.basis.shape[1] != meta["n_params"]:
            raise CorruptModelError(f"{folder}: parameter sizes disagree with meta.json")
        gen.explained_variance = meta["explained_variance"]
        gen.info = meta.get("info", {})
        gen._load_extra(folder, meta, arrays)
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

    # ---- per model -----------------------------------------------------------------------
    @abstractmethod
    def _fit(self, k: np.ndarray, C: np.ndarray):
        """A model of one piece: k (m,) [m] -> PCA components C (m, n)."""

    @abstractmethod
    def _predict(self, model, k: np.ndarray) -> np.ndarray: ...

    def _extra_arrays(self) -> dict:
        return {}

    def _extra_meta(self) -> dict:
        return {}

    def _save_extra(self, folder: Path) -> None:
        pass

    def _load_extra(self, folder: Path, meta: dict, arrays: dict) -> None:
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


class GpGenerator(Generator):
    """Gaussian process on the PCA components (one kernel for all: constant x Matern + white noise)
    around a linear mean in k (least squares per piece), so that past the end of a piece the
    prediction follows the piece's trend instead of falling back to a constant.

    Kernel and mean chosen by leave-one-out on the shipped library (``crunner learn --loo``:
    every entry but the two ends predicted from the others with the library's breaks, then
    re-checked with the OCP; the entries next to a break are then extrapolations, what the
    held-out points in a break interval ask for). Worst cost increase / worst violation:
    Matern 1/2 +1.33 % / 16.8 %, Matern 3/2 +1.81 % / 8.7 %, Matern 5/2 +2.03 % / 14.2 %
    (linear mean, ``--gp-nu``); with the mean line taken out of the model, Matern 1/2
    +297 % / 548 % (it reverts to a constant past a piece's end), Matern 3/2 +1.81 % /
    18.2 %; the ``interp`` baseline
    +1.33 % / 7.8 %. On the first, 10-entry library without breaks, smooth kernels
    overshot across the jump (Matern 3/2 +39 %), which is what the pieces remove. The length
    scale is bounded below by ``LENGTH_SCALE_SPANS[0]`` times the piece's range."""

    kind = "gp"
    train_tol_std = 5e-4   # the white-noise term (<= 1e-6 of the normalized variance) smooths a little
    LENGTH_SCALE_SPANS = (3.0, 100.0)   # length-scale bounds in units of the trained k range

    def __init__(self, n_components: int = 6, seed: int = 0, nu: float = 1.5):
        super().__init__(n_components, seed)
        if nu not in (0.5, 1.5, 2.5):
            raise ValueError(f"Matern smoothness nu must be 0.5, 1.5 or 2.5, got {nu}")
        self.nu = nu

    def _fit(self, k, C, theta: np.ndarray | None = None):
        trend = _line_fit(k, C)
        return trend, self._fit_gp(k, C - _line(trend, k), theta)

    def _fit_gp(self, k, C, theta):
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

        span = max(k[-1] - k[0], 1e-6)
        lo, hi = self.LENGTH_SCALE_SPANS
        kernel = (ConstantKernel(1.0, (1e-3, 1e3)) * Matern(lo * span, (lo * span, hi * span), nu=self.nu)
                  + WhiteKernel(1e-10, (1e-12, 1e-6)))   # near-interpolating: the optima are noise-free
        if theta is None:
            gp = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=3, random_state=self.seed)
        else:   # reload: the fitted hyperparameters, no optimization -> the same posterior
            gp = GaussianProcessRegressor(kernel.clone_with_theta(theta), normalize_y=True, optimizer=None)
        with warnings.catch_warnings():   # the length scale resting on its lower bound is by design
            warnings.simplefilter("ignore", ConvergenceWarning)
            gp.fit(k[:, None], C)
        return gp

    def _predict(self, model, k):
        trend, gp = model
        return _line(trend, k) + np.asarray(gp.predict(k[:, None])).reshape(len(k), -1)

    def _extra_arrays(self):
        return {f"gp_theta_{i}": gp.kernel_.theta for i, (_, gp) in enumerate(self._pieces)}

    def _extra_meta(self):
        return {"nu": self.nu}

    def _load_extra(self, folder, meta, arrays):
        if "nu" not in meta:
            raise CorruptModelError(f"{folder}/meta.json lacks the GP kernel's nu")
        self.nu = meta["nu"]
        thetas = [arrays.get(f"gp_theta_{i}") for i in range(len(self.breaks_m) + 1)]
        if any(t is None for t in thetas):
            raise CorruptModelError(f"{folder}/arrays.npz lacks the GP hyperparameters of a piece")
        self._pieces = [self._fit(k, C, theta=t) for (k, C), t in zip(self._piece_data(), thetas)]


class NnGenerator(Generator):
    """A ReLU MLP 1 -> hidden -> hidden -> n_components (float64): full-batch AdamW with weight
    decay, then L-BFGS on the plain mean squared error to pin the training points.

    Architecture chosen by leave-one-out on the 10-entry library, as for the GP (worst / median
    cost increase of the left-out entries): tanh, 64 units (the first version) +335 / +12 %;
    ReLU 64: +78 / +11 %; ReLU 256, decay 1e-4: +21 / +4.6 %; ReLU 256, decay 1e-3: +15 / +6.9 %;
    ReLU 512: +26 / +14 %; a 5-seed ensemble of ReLU 256: +24 / +3.6 % (the ``interp`` baseline:
    +2.2 / +0.7 %). A piecewise-linear network with weight decay leans towards the piecewise-linear
    interpolant, which suits optima that are not smooth in k; it does not reach it. On the shipped
    library, per piece (``crunner learn --loo``, worst / median): +1696 / +10 % (ReLU 256), and
    worse for ReLU 64 (+4428 / +54 %) and for a network around the piece's least-squares line
    (+904 / +45 %): between training points 4 to 19 per piece leave it too free."""

    kind = "nn"
    train_tol_std = 1e-4

    def __init__(self, n_components: int = 6, seed: int = 0, hidden: int = 256, epochs: int = 3000,
                 weight_decay: float = 1e-3):
        super().__init__(n_components, seed)
        self.hidden, self.epochs, self.weight_decay = hidden, epochs, weight_decay

    def _net(self, n_out: int):
        import torch

        torch.manual_seed(self.seed)
        return torch.nn.Sequential(torch.nn.Linear(1, self.hidden), torch.nn.ReLU(),
                                   torch.nn.Linear(self.hidden, self.hidden), torch.nn.ReLU(),
                                   torch.nn.Linear(self.hidden, n_out)).double()

    def _fit(self, k, C):
        import torch

        piece = _NnPiece(self._net(C.shape[1]), k[0], k[-1], np.where(C.std(axis=0) > 1e-12, C.std(axis=0), 1.0))
        x = torch.tensor(piece.scale_k(k)[:, None])
        y = torch.tensor(C / piece.c_scale)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)   # a tiny full-batch problem: one thread is faster, and the same on every machine
        try:
            opt = torch.optim.AdamW(piece.net.parameters(), lr=3e-3, weight_decay=self.weight_decay)
            for _ in range(self.epochs):
                opt.zero_grad()
                loss = torch.mean((piece.net(x) - y) ** 2)
                loss.backward()
                opt.step()
            lbfgs = torch.optim.LBFGS(piece.net.parameters(), max_iter=500, tolerance_grad=1e-12,
                                      tolerance_change=1e-15, line_search_fn="strong_wolfe")

            def closure():
                lbfgs.zero_grad()
                loss = torch.mean((piece.net(x) - y) ** 2)
                loss.backward()
                return loss

            lbfgs.step(closure)
        finally:
            torch.set_num_threads(threads)
        return piece

    def _predict(self, model, k):
        import torch

        with torch.no_grad():
            out = model.net(torch.tensor(model.scale_k(k)[:, None])).numpy()
        return out * model.c_scale

    def _extra_arrays(self):
        return {f"nn_c_scale_{i}": piece.c_scale for i, piece in enumerate(self._pieces)}

    def _extra_meta(self):
        return {"hidden": self.hidden, "epochs": self.epochs, "weight_decay": self.weight_decay}

    def _save_extra(self, folder):
        import torch

        state = {f"{i}.{name}": v for i, piece in enumerate(self._pieces) for name, v in piece.net.state_dict().items()}
        buf = io.BytesIO()
        torch.save(state, buf)
        atomic_write(folder / "weights.pt", lambda f: f.write(buf.getvalue()), binary=True)

    def _load_extra(self, folder, meta, arrays):
        import torch

        try:
            self.hidden, self.epochs, self.weight_decay = meta["hidden"], meta["epochs"], meta["weight_decay"]
            state = torch.load(folder / "weights.pt", weights_only=True)
            self._pieces = []
            for i, (k, _) in enumerate(self._piece_data()):
                c_scale = arrays[f"nn_c_scale_{i}"]
                piece = _NnPiece(self._net(len(c_scale)), k[0], k[-1], c_scale)
                piece.net.load_state_dict({name[len(f"{i}."):]: v for name, v in state.items()
                                           if name.startswith(f"{i}.")})
                self._pieces.append(piece)
        except (OSError, RuntimeError, KeyError) as exc:
            raise CorruptModelError(f"cannot load NN weights from {folder}: {exc}") from exc


@dataclass
class _NnPiece:
    """The network of one piece, its input range [m] (mapped to [-1, 1]) and output scale."""

    net: object
    k_lo_m: float
    k_hi_m: float
    c_scale: np.ndarray

    def scale_k(self, k: np.ndarray) -> np.ndarray:
        return 2.0 * (k - self.k_lo_m) / max(self.k_hi_m - self.k_lo_m, 1e-12) - 1.0


def make_generator(kind: str, **kwargs) -> Generator:
    classes = {"interp": InterpGenerator, "gp": GpGenerator, "nn": NnGenerator}
    if kind not in classes:
        raise ValueError(f"unknown generator kind {kind!r}; choose one of {KINDS}")
    return classes[kind](**kwargs)
