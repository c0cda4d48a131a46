"""Fitting the learned primitive generators offline: the GP with scikit-learn, the network with torch.

The runtime (:mod:`crunner_gym.primitives.generators`) predicts in NumPy from stored arrays;
here the models are fitted and exported to those arrays. :func:`make_generator` gives a
generator that can be fitted, over step length alone or over (k, ssp): ``linear`` is the
runtime's own class, ``gp`` and ``nn`` are subclasses of the runtime's
(:class:`SklearnGpGenerator`, :class:`TorchNnGenerator`) whose ``fit`` trains the scikit-learn /
torch model of each piece, keeps it in ``fitted_models`` and exports it (:func:`export_gp`,
:func:`export_nn`); ``predict`` is the runtime's NumPy one, and ``predict_fitted`` predicts
through the scikit-learn / torch models themselves (the check that the export is exact).
``save`` writes the runtime format, which
:func:`~crunner_gym.primitives.generators.load_generator` reads without scikit-learn or torch.
The model selection (kernel, architecture) is in the class docstrings.
"""

from __future__ import annotations

import warnings

import numpy as np

from crunner_gym.primitives.generators import KINDS
from crunner_gym.primitives.generators.base import Generator, eval_trend, fit_trend
from crunner_gym.primitives.generators.gp import GpGenerator, GpPiece
from crunner_gym.primitives.generators.linear import LinearGenerator
from crunner_gym.primitives.generators.nn import NnGenerator, NnPiece


class _Fitted:
    """Per piece: fit the offline model (``_fit``), keep it, export it to the runtime's piece."""

    fitted_models: list

    def _fit_pieces(self) -> None:
        self.fitted_models = [self._fit(X, C) for X, C in self._piece_data()]
        self._pieces = [self._export(model) for model in self.fitted_models]

    def predict_fitted(self, k_m, ssp_s=None) -> np.ndarray:
        """:meth:`predict` through the scikit-learn / torch models (only after :meth:`fit`)."""
        return self._predict_with(k_m, ssp_s, self.fitted_models, self._predict_fitted)


# ---- GP ------------------------------------------------------------------------------------
LENGTH_SCALE_SPANS = (3.0, 100.0)   # over k alone: length-scale bounds in units of the piece's k range
LENGTH_SCALE_CELLS = (1.0, 100.0)   # over (k, ssp): bounds in grid cells (gp.UNIT), starting at 3 cells


def fit_gp(X: np.ndarray, C: np.ndarray, nu: float = 1.5, seed: int = 0):
    """A scikit-learn GP of ``C`` (m, n) over the scaled inputs ``X`` (m, d): constant x Matern(nu)
    + white noise, ``normalize_y``, hyperparameters by maximum likelihood (3 restarts from
    ``seed``). The Matern length scale(s): over k alone (d = 1) from 3 to 100 spans of the
    piece's k range; over (k, ssp) anisotropic, from 1 to 100 grid cells (1: the grid itself;
    the 1-D choice of 3 spans does not carry over to a grid of 5 durations), starting at 3."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    if X.shape[1] == 1:
        span = max(X[-1, 0] - X[0, 0], 1e-6)
        lo, hi = LENGTH_SCALE_SPANS
        length_scale, bounds = lo * span, (lo * span, hi * span)
    else:
        length_scale, bounds = [3.0] * X.shape[1], LENGTH_SCALE_CELLS
    kernel = (ConstantKernel(1.0, (1e-3, 1e3)) * Matern(length_scale, bounds, nu=nu)
              + WhiteKernel(1e-10, (1e-12, 1e-6)))   # near-interpolating: the optima are noise-free
    gp = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=3, random_state=seed)
    with warnings.catch_warnings():   # a length scale resting on its lower bound is by design
        warnings.simplefilter("ignore", ConvergenceWarning)
        gp.fit(X, C)
    return gp


def export_gp(trend: np.ndarray, gp) -> GpPiece:
    """The runtime piece of a fitted GP (kernel of :func:`fit_gp`) around the plane ``trend``.
    Reads sklearn's fitted state: ``X_train_``, ``alpha_``, ``kernel_`` and the ``normalize_y``
    statistics ``_y_train_mean`` / ``_y_train_std`` (private; the tests compare with ``predict``)."""
    kernel = gp.kernel_
    const, matern, white = kernel.k1.k1, kernel.k1.k2, kernel.k2
    n, d = trend.shape[1], gp.X_train_.shape[1]
    return GpPiece(trend=np.array(trend, float), u_train=np.array(gp.X_train_, float),
                   alpha=np.array(gp.alpha_, float).reshape(len(gp.X_train_), n),
                   constant=float(const.constant_value),
                   length_scale=np.array(matern.length_scale, float).reshape(d), nu=float(matern.nu),
                   y_mean=np.array(gp._y_train_mean, float).reshape(n),
                   y_std=np.array(gp._y_train_std, float).reshape(n), noise_level=float(white.noise_level))


class SklearnGpGenerator(_Fitted, GpGenerator):
    """The ``gp`` generator fitted with scikit-learn (:func:`fit_gp`) around a least-squares plane
    per piece (a line over k alone), exported to :class:`~crunner_gym.primitives.generators.gp.GpPiece`.

    Kernel and mean chosen over k by leave-one-out on the shipped library (``crunner learn --loo``:
    every entry but the two ends predicted from the others with the library's breaks, then
    re-checked with the OCP; the entries next to a break are then extrapolations, what the
    held-out points in a break interval ask for). Worst cost increase / worst violation:
    Matern 1/2 +1.33 % / 16.8 %, Matern 3/2 +1.81 % / 8.7 %, Matern 5/2 +2.03 % / 14.2 %
    (linear mean, ``--gp-nu``); with the mean line taken out of the model, Matern 1/2
    +297 % / 548 % (it reverts to a constant past a piece's end), Matern 3/2 +1.81 % /
    18.2 %; the ``linear`` baseline
    +1.33 % / 7.8 %. On the first, 10-entry library without breaks, smooth kernels
    overshot across the jump (Matern 3/2 +39 %), which is what the pieces remove. The length
    scale is bounded below by :data:`LENGTH_SCALE_SPANS` ``[0]`` times the piece's range."""

    def _fit(self, X, C):
        trend = fit_trend(X, C)
        return trend, fit_gp(X / self.unit, C - eval_trend(trend, X), nu=self.nu, seed=self.seed)

    def _export(self, model) -> GpPiece:
        return export_gp(*model)

    def _predict_fitted(self, model, X):
        trend, gp = model
        return eval_trend(trend, X) + np.asarray(gp.predict(X / self.unit)).reshape(len(X), -1)


# ---- NN ------------------------------------------------------------------------------------
def make_net(n_out: int, hidden: int = 256, seed: int = 0, n_in: int = 1):
    """The torch ReLU MLP n_in -> hidden -> hidden -> n_out (float64), initialized from ``seed``."""
    import torch

    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(n_in, hidden), torch.nn.ReLU(),
                               torch.nn.Linear(hidden, hidden), torch.nn.ReLU(),
                               torch.nn.Linear(hidden, n_out)).double()


def fit_nn(X: np.ndarray, C: np.ndarray, hidden: int = 256, epochs: int = 3000, weight_decay: float = 1e-3,
           seed: int = 0, lbfgs_weight_decay: float = 0.0):
    """(net, piece) for ``C`` (m, n) over the inputs ``X`` (m, d): full-batch AdamW with weight
    decay, then L-BFGS on the mean squared error plus ``lbfgs_weight_decay`` times the sum of the
    squared weights (not the biases; 0: the plain error, which pins the training points); each
    input mapped to [-1, 1] over its range, C scaled per column. ``piece`` is the runtime piece
    without its layers (:func:`export_nn` fills them)."""
    c_std = C.std(axis=0)
    piece = NnPiece([], X.min(axis=0), X.max(axis=0), np.where(c_std > 1e-12, c_std, 1.0))
    net = make_net(C.shape[1], hidden, seed, n_in=X.shape[1])
    _train_net(net, piece.scale(X), C / piece.c_scale, epochs, weight_decay, lbfgs_weight_decay)
    return net, piece


def _train_net(net, X: np.ndarray, Y: np.ndarray, epochs: int, weight_decay: float,
               lbfgs_weight_decay: float = 0.0) -> None:
    """Full-batch AdamW with weight decay, then L-BFGS on the mean squared error plus
    ``lbfgs_weight_decay`` x the sum of the squared weights, on one thread."""
    import torch

    x, y = torch.tensor(X), torch.tensor(Y)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)   # a tiny full-batch problem: one thread is faster, and the same on every machine
    try:
        opt = torch.optim.AdamW(net.parameters(), lr=3e-3, weight_decay=weight_decay)
        for _ in range(epochs):
            opt.zero_grad()
            loss = torch.mean((net(x) - y) ** 2)
            loss.backward()
            opt.step()
        lbfgs = torch.optim.LBFGS(net.parameters(), max_iter=500, tolerance_grad=1e-12,
                                  tolerance_change=1e-15, line_search_fn="strong_wolfe")
        weights = [m.weight for m in net if isinstance(m, torch.nn.Linear)]

        def closure():
            lbfgs.zero_grad()
            loss = torch.mean((net(x) - y) ** 2)
            if lbfgs_weight_decay:
                loss = loss + lbfgs_weight_decay * sum(torch.sum(w * w) for w in weights)
            loss.backward()
            return loss

        lbfgs.step(closure)
    finally:
        torch.set_num_threads(threads)


def net_layers(net) -> list:
    """The Linear layers of the torch network ``net`` as float64 (weight, bias) copies."""
    import torch

    return [(m.weight.detach().cpu().double().numpy().copy(), m.bias.detach().cpu().double().numpy().copy())
            for m in net if isinstance(m, torch.nn.Linear)]


def export_nn(net, piece: NnPiece) -> NnPiece:
    """``piece`` with the weights of the torch network ``net``."""
    return NnPiece(net_layers(net), piece.lo, piece.hi, np.array(piece.c_scale, float))


class TorchNnGenerator(_Fitted, NnGenerator):
    """The ``nn`` generator trained with torch (:func:`fit_nn`), exported to
    :class:`~crunner_gym.primitives.generators.nn.NnPiece`: a ReLU MLP d -> hidden -> hidden ->
    n_components (float64): full-batch AdamW with weight decay, then L-BFGS on the plain mean
    squared error to pin the training points.

    Architecture chosen over k by leave-one-out on the 10-entry library, as for the GP (worst /
    median cost increase of the left-out entries): tanh, 64 units (the first version) +335 / +12 %;
    ReLU 64: +78 / +11 %; ReLU 256, decay 1e-4: +21 / +4.6 %; ReLU 256, decay 1e-3: +15 / +6.9 %;
    ReLU 512: +26 / +14 %; a 5-seed ensemble of ReLU 256: +24 / +3.6 % (the ``linear`` baseline:
    +2.2 / +0.7 %). A piecewise-linear network with weight decay leans towards the piecewise-linear
    interpolant, which suits optima that are not smooth in k; it does not reach it. On the shipped
    library, per piece (``crunner learn --loo``, worst / median): +1696 / +10 % (ReLU 256), and
    worse for ReLU 64 (+4428 / +54 %) and for a network around the piece's least-squares line
    (+904 / +45 %): between training points 4 to 19 per piece leave it too free. A weight penalty
    in the L-BFGS phase (``lbfgs_weight_decay``, a smoother instead of an interpolant) was
    compared by the same leave-one-out and is not the default: the choice (1e-5) misses the
    held-out bar (learning/data/README.md, issue #26)."""

    def _fit(self, X, C):
        return fit_nn(X, C, self.hidden, self.epochs, self.weight_decay, self.seed, self.lbfgs_weight_decay)

    def _export(self, model) -> NnPiece:
        return export_nn(*model)

    def _predict_fitted(self, model, X):
        import torch

        net, piece = model
        with torch.no_grad():
            out = net(torch.tensor(piece.scale(X))).numpy()
        return out * piece.c_scale


def make_generator(kind: str, **kwargs) -> Generator:
    """A generator of ``kind`` (linear, gp, nn) to fit; kwargs go to its constructor."""
    classes = {"linear": LinearGenerator, "gp": SklearnGpGenerator, "nn": TorchNnGenerator}
    if kind not in classes:
        raise ValueError(f"unknown generator kind {kind!r}; choose one of {KINDS}")
    return classes[kind](**kwargs)
