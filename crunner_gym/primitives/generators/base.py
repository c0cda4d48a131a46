"""The generator interface: (step length k [m], single-support duration ssp [s]) -> the free
primitive parameters x (paper sec. IV, ref. [4]).

A generator is fitted on a library's entries, over step length alone (the 1-D library: one
duration, not an input) or over (k, ssp) (the 2-D library, one file per duration). Every
duration's parameterization has the same free parameters and the same cyclic projection (the
knots sit at the same phases, :func:`~crunner_gym.primitives.ocp_config.with_ssp`), so x is a
function of the phase t / T and ``parameterization(with_ssp(cfg, ssp)).full(x, k)`` is a
cyclic, impact-invariant step (eq. (8), (12), (13)).

The models (:mod:`.linear`, :mod:`.gp`, :mod:`.nn`) work on PCA components of x (:mod:`.pca`),
one model per piece between the branch breaks: where the optima jump to another branch
(:func:`crunner_gym.primitives.library.find_breaks` per duration, drawn as curves k_j(ssp)
linear between the durations, :func:`break_curves`); a point at or below a curve belongs to the
piece below it. Domain: ssp within the trained durations; k within the trained range of the
duration, linear in ssp between two durations; outside: :class:`OutOfRangeError`.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np

from crunner_gym.errors import InputError
from crunner_gym.io import write_npz, write_text_atomic
from crunner_gym.primitives.generators.files import LAYOUTS, Arrays, CorruptModelError, Layout
from crunner_gym.primitives.generators.pca import Pca


class OutOfRangeError(InputError):
    """A step length or duration outside the range the generator was trained on."""


def break_curves(durations_s: np.ndarray, breaks: list) -> np.ndarray:
    """The branch breaks of a 2-D library as curves over the duration: ``breaks`` [m], one
    sorted list per duration (:func:`crunner_gym.primitives.library.find_breaks` of its file),
    as an array (n_breaks, n_durations). Every duration needs as many breaks (break j of each
    duration is the same jump, drawn as a piecewise-linear curve k_j(ssp) between them);
    ValueError otherwise."""
    counts = [len(b) for b in breaks]
    if len(breaks) != len(durations_s) or len(set(counts)) > 1:
        raise ValueError(f"every duration needs the same number of branch breaks to join them into curves, "
                         f"got {dict(zip([float(d) for d in durations_s], counts))}")
    return np.array([np.sort(np.asarray(b, float)) for b in breaks], float).reshape(len(durations_s), -1).T


def fit_trend(X: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Least-squares plane a + b k (+ c ssp) through each column of C over the inputs X (m, d): (1 + d, n)."""
    return np.linalg.lstsq(np.c_[np.ones(len(X)), X], C, rcond=None)[0]


def eval_trend(trend: np.ndarray, X: np.ndarray) -> np.ndarray:
    """The planes of :func:`fit_trend` at the inputs X (m, d): (m, n)."""
    return np.c_[np.ones(len(X)), X] @ trend


class Generator(ABC):
    """(k [m], ssp [s]) -> free primitive parameters x; over k alone when fitted without durations.

    A subclass is one model (``kind``): how a piece is fitted (:meth:`_fit`) and predicted
    (:meth:`_predict`), and which arrays and ``meta.json`` keys it saves and loads."""

    kind: str
    # stated tolerance: largest error at a training point, in units of each parameter's standard
    # deviation over the training set (PCA truncation included), per number of inputs; checked by the tests
    TRAIN_TOL_STD: dict

    def __init__(self, n_components: int = 6, seed: int = 0):
        if n_components < 1:
            raise ValueError(f"n_components must be >= 1, got {n_components}")
        self.n_components, self.seed = n_components, seed
        self.info: dict = {}      # free-form provenance saved in meta.json (e.g. the library fingerprint)
        self.X_train: np.ndarray | None = None     # (m, n_inputs): k [m] (, ssp [s])
        self.P_train: np.ndarray | None = None     # (m, p)
        self.durations_s = np.zeros(0)             # the trained durations (none over k alone)
        self.breaks_m = np.zeros((0, 1))           # (n_breaks, n_durations): the break curves
        self.explained_variance = float("nan")
        self._grid_s = np.zeros(1)                 # the durations the per-duration values are on
        self._k_lo_m = self._k_hi_m = np.zeros(1)  # trained k range per duration
        self._pca: Pca | None = None
        self._pieces: list = []                    # one fitted model per piece between the breaks

    # ---- interface -------------------------------------------------------------------------
    @property
    def n_inputs(self) -> int:
        """1: over step length alone; 2: over (step length, single-support duration)."""
        return 1 if self.X_train is None else self.X_train.shape[1]

    @property
    def train_tol_std(self) -> float:
        return self.TRAIN_TOL_STD[self.n_inputs]

    def fit(self, k_m, P, breaks_m=None, ssp_s=None) -> "Generator":
        """Fit on step lengths ``k_m`` (m,) [m] and parameters ``P`` (m, p); ``ssp_s`` (m,) [s] the
        single-support durations (two distinct values or more: the library files; None: over k
        alone). ``breaks_m``: where the optima jump to another branch, sorted step lengths [m]
        over k alone, else the curves (n_breaks, n_durations) of :func:`break_curves`; None: one
        piece. Every piece needs two training points at every duration."""
        k, P = np.asarray(k_m, float).ravel(), np.asarray(P, float)
        s = None if ssp_s is None else np.asarray(ssp_s, float).ravel()
        if P.ndim != 2 or len(P) != len(k) or len(k) < 2 or (s is not None and len(s) != len(k)):
            raise ValueError(f"fit needs k (m,), P (m, p) with m >= 2 and ssp None or (m,), got {k.shape}, "
                             f"{P.shape}, {None if s is None else s.shape}")
        if not (np.all(np.isfinite(k)) and np.all(np.isfinite(P)) and (s is None or np.all(np.isfinite(s)))):
            raise ValueError("fit data must be finite")
        if s is None:
            order = np.argsort(k)
            X = k[order][:, None]
        else:
            order = np.lexsort((k, s))
            X = np.c_[k, s][order]
        self._set_inputs(X)
        if s is not None and len(self.durations_s) < 2:
            raise ValueError(f"fit needs two durations or more, got {self.durations_s.tolist()} (one duration: "
                             "fit over k alone, ssp_s None)")
        self.P_train = P[order]
        n_d = len(self._grid_s)
        breaks = np.zeros((0, n_d)) if breaks_m is None else np.asarray(breaks_m, float)
        self.breaks_m = np.sort(breaks.ravel())[:, None] if s is None else breaks.reshape(-1, n_d)
        if not np.all(np.isfinite(self.breaks_m)):
            raise ValueError(f"breaks must be finite, got {self.breaks_m.tolist()}")
        self._check_pieces()
        self._pca, self.explained_variance = Pca.fit(self.P_train, self.n_components)
        self._fit_pieces()
        return self

    def predict(self, k_m, ssp_s=None) -> np.ndarray:
        """Parameters x for step length(s) ``k_m`` [m] at single-support duration(s) ``ssp_s`` [s]
        (broadcast; None over k alone): shape (p,) for scalars, else (n, p)."""
        return self._predict_with(k_m, ssp_s, self._pieces, self._predict)

    def k_range(self, ssp_s: float | None = None) -> tuple[float, float]:
        """The trained step-length range [m] (at duration ``ssp_s`` [s]: linear between durations)."""
        s = self._durations_of(np.atleast_1d(np.asarray(ssp_s, float)) if ssp_s is not None else None, 1)
        return float(np.interp(s[0], self._grid_s, self._k_lo_m)), float(np.interp(s[0], self._grid_s, self._k_hi_m))

    @property
    def ssp_range(self) -> tuple[float, float]:
        """The trained single-support durations [s] (over k alone: ValueError)."""
        if self.n_inputs == 1:
            raise ValueError(f"this {self.kind} generator is over step length alone: it has no durations")
        return float(self.durations_s[0]), float(self.durations_s[-1])

    def size_bytes(self, folder: str | Path) -> int:
        return sum(f.stat().st_size for f in Path(folder).iterdir() if f.is_file())

    # ---- inputs, pieces, domain --------------------------------------------------------------
    def _set_inputs(self, X: np.ndarray) -> None:
        """The training inputs (m, d), sorted (by duration, then step length), and what follows."""
        self.X_train = X
        s = self._ssp_of(X)
        self.durations_s = np.unique(X[:, 1]) if X.shape[1] == 2 else np.zeros(0)
        self._grid_s = np.unique(s)
        self._k_lo_m = np.array([X[s == v, 0].min() for v in self._grid_s])
        self._k_hi_m = np.array([X[s == v, 0].max() for v in self._grid_s])

    @staticmethod
    def _ssp_of(X: np.ndarray) -> np.ndarray:
        """The duration column of inputs X; over k alone one duration, 0."""
        return X[:, 1] if X.shape[1] == 2 else np.zeros(len(X))

    def _durations_of(self, ssp_s: np.ndarray | None, n: int) -> np.ndarray:
        """The durations (n,) asked for, checked against the trained ones."""
        if self.n_inputs == 1:
            if ssp_s is not None:
                raise ValueError(f"this {self.kind} generator is over step length alone: give no ssp_s")
            return np.zeros(n)
        if ssp_s is None:
            raise ValueError(f"this {self.kind} generator is over (k, ssp): give ssp_s")
        lo, hi = self.ssp_range
        bad = ~(np.isfinite(ssp_s) & (ssp_s >= lo - 1e-9) & (ssp_s <= hi + 1e-9))
        if np.any(bad):
            raise OutOfRangeError(f"duration {ssp_s[bad][0]} s outside the trained range [{lo:.3f}, {hi:.3f}] s")
        return ssp_s

    def _piece_of(self, X: np.ndarray) -> np.ndarray:
        """The piece of each input: the number of break curves strictly below k at its duration."""
        if not len(self.breaks_m):
            return np.zeros(len(X), int)
        s = self._ssp_of(X)
        curves = np.array([np.interp(s, self._grid_s, b) for b in self.breaks_m])   # (n_b, m)
        return np.sum(curves < X[None, :, 0], axis=0)

    def _check_pieces(self) -> None:
        piece, s = self._piece_of(self.X_train), self._ssp_of(self.X_train)
        counts = [[int(np.sum((piece == i) & (s == v))) for v in self._grid_s] for i in range(len(self.breaks_m) + 1)]
        if min(min(c) for c in counts) < 2:
            raise ValueError(f"every piece between the breaks {self.breaks_m.tolist()} m needs two training "
                             f"points at every duration, got {counts}")

    def _piece_data(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(inputs, PCA components) of the training points of each piece."""
        X = self.X_train
        piece, C = self._piece_of(X), self._pca.encode(self.P_train)
        return [(X[piece == i], C[piece == i]) for i in range(len(self.breaks_m) + 1)]

    def _fit_pieces(self) -> None:
        self._pieces = [self._fit(X, C) for X, C in self._piece_data()]

    def _require_fitted(self) -> None:
        if self._pca is None:
            raise RuntimeError(f"{self.kind} generator is not fitted")

    def _predict_with(self, k_m, ssp_s, pieces: list, predict_piece) -> np.ndarray:
        """:meth:`predict` through ``predict_piece(model, X)`` on the models ``pieces``."""
        self._require_fitted()
        k = np.atleast_1d(np.asarray(k_m, float))
        if ssp_s is not None:
            k, s = np.broadcast_arrays(k, np.atleast_1d(np.asarray(ssp_s, float)))
        s = self._durations_of(None if ssp_s is None else s, len(k))
        lo, hi = np.interp(s, self._grid_s, self._k_lo_m), np.interp(s, self._grid_s, self._k_hi_m)
        tol = 1e-9 * np.maximum(1.0, hi - lo)
        bad = ~(np.isfinite(k) & (k >= lo - tol) & (k <= hi + tol))
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            at = "" if ssp_s is None else f" at ssp {s[i]} s"
            raise OutOfRangeError(f"step length {k_m if ssp_s is None else k[i]} m outside the trained range "
                                  f"[{lo[i]:.4f}, {hi[i]:.4f}] m{at}")
        k = np.clip(k, lo, hi)
        X = k[:, None] if ssp_s is None else np.c_[k, np.clip(s, *self.ssp_range)]
        P = self._decode(X, pieces, predict_piece)
        return P[0] if np.ndim(k_m) == 0 and np.ndim(ssp_s) == 0 else P

    def _decode(self, X: np.ndarray, pieces: list, predict_piece) -> np.ndarray:
        """Parameters (n, p) at the inputs ``X`` (inside the domain) through ``predict_piece(model, X)``."""
        C = np.empty((len(X), self._pca.basis.shape[0]))
        piece = self._piece_of(X)
        for i, model in enumerate(pieces):
            if np.any(piece == i):
                C[piece == i] = predict_piece(model, X[piece == i])
        return self._pca.decode(C)

    # ---- save / load -----------------------------------------------------------------------
    @property
    def layout(self) -> Layout:
        return LAYOUTS[self.n_inputs]

    def save(self, folder: str | Path, info: dict | None = None) -> Path:
        """Write the model to ``folder`` (:mod:`.files`); ``info`` (JSON-able) replaces :attr:`info`
        and is saved with it."""
        self._require_fitted()
        folder = Path(folder)
        if info is not None:
            self.info = dict(info)
        if self.n_inputs == 1:
            inputs = {"k_train": self.X_train[:, 0]}
            input_meta = {"k_range_m": list(self.k_range())}
            breaks = self.breaks_m[:, 0]
        else:
            inputs = {"U_train": self.X_train}
            input_meta = {"format": self.layout.format, "durations_s": self.durations_s.tolist()}
            breaks = self.breaks_m
        arrays = {**inputs, "P_train": self.P_train, "breaks_m": breaks, "pca_mean": self._pca.mean,
                  "pca_scale": self._pca.scale, "pca_basis": self._pca.basis, **self._extra_arrays()}
        write_npz(folder / "arrays.npz", arrays)
        (folder / "weights.pt").unlink(missing_ok=True)     # 1-D format 3's torch weights, now in arrays.npz
        meta = {**input_meta, "kind": self.layout.stored_kinds[self.kind], "format_version": self.layout.version,
                "n_components": self.n_components, "seed": self.seed, "n_params": int(self.P_train.shape[1]),
                "explained_variance": self.explained_variance, "info": self.info, **self._extra_meta()}
        write_text_atomic(json.dumps(meta, indent=1), folder / "meta.json")   # written last: marks a complete save
        return folder

    def load_arrays(self, meta: dict, layout: Layout, a: Arrays, n_params: int) -> None:
        """Set the fitted state from a saved folder's ``meta`` and arrays ``a`` (:func:`.load_generator`);
        ``ValueError`` / :class:`CorruptModelError` where they are inconsistent."""
        if layout.n_inputs == 1:
            k = a.get("k_train", (None,))
            breaks = a.get("breaks_m", (None,))
            if len(k) < 2 or np.any(np.diff(k) < 0) or np.any(np.diff(breaks) < 0):
                raise ValueError("k_train must be sorted with two entries or more, and breaks_m sorted")
            self._set_inputs(k[:, None])
            self.breaks_m = breaks[:, None]
        else:
            U = a.get("U_train", (None, 2))
            self._set_inputs(U)
            if not np.allclose(self.durations_s, np.asarray(meta.get("durations_s", []), float)):
                raise ValueError("the training durations differ from meta.json's")
            self.breaks_m = a.get("breaks_m", (None, len(self.durations_s)))
        self.P_train = a.get("P_train", (len(self.X_train), n_params))
        self._check_pieces()
        n_components = self.n_components
        basis = a.get("pca_basis", (None, n_params))
        if not 1 <= len(basis) <= n_components:
            raise CorruptModelError(f"{a.path}: {len(basis)} principal components, "
                                    f"meta.json allows 1 to {n_components}")
        self._pca = Pca(a.get("pca_mean", (n_params,)), a.get("pca_scale", (n_params,)), basis)
        self._load_pieces(a)

    # ---- per model -----------------------------------------------------------------------
    @abstractmethod
    def _fit(self, X: np.ndarray, C: np.ndarray):
        """A model of one piece: its inputs X (m, d) -> PCA components C (m, n)."""

    @abstractmethod
    def _predict(self, model, X: np.ndarray) -> np.ndarray: ...

    @classmethod
    def meta_kwargs(cls, meta: dict, path: Path) -> dict:
        """The constructor's model arguments from ``meta.json``."""
        return {}

    def _extra_arrays(self) -> dict:
        return {}

    def _extra_meta(self) -> dict:
        return {}

    def _load_pieces(self, a: Arrays) -> None:
        self._fit_pieces()
