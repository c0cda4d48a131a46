"""Fitting the learned primitive generators offline: the GP with scikit-learn, the network with torch.

The runtime (:mod:`crunner_gym.primitives.generators`) predicts in NumPy from stored arrays;
here the models are fitted and exported to those arrays. :func:`make_generator` gives a
generator that can be fitted: ``interp`` is the runtime's own class, ``gp`` and ``nn`` are
subclasses of the runtime's (:class:`SklearnGpGenerator`, :class:`TorchNnGenerator`) whose
``fit`` trains the scikit-learn / torch model of each piece, keeps it in ``fitted_models`` and
exports it (:func:`export_gp`, :func:`export_nn`); ``predict`` is the runtime's NumPy one, and
``predict_fitted`` predicts through the scikit-learn / torch models themselves (the check that
the export is exact). ``save`` writes the runtime format, which :meth:`Generator.load` reads
without scikit-learn or torch. The model selection (kernel, architecture) is in the class
docstrings.
"""

from __future__ import annotations

import warnings

import numpy as np

from crunner_gym.primitives.generators import (KINDS, TIMING_KINDS, Generator, GpGenerator, GpPiece, GpPiece2D,
                                               GpTimingGenerator, InterpGenerator, LinearTimingGenerator,
                                               NnGenerator, NnPiece, NnPiece2D, NnTimingGenerator, TimingGenerator,
                                               eval_line, fit_line, fit_plane, plane)


class _Fitted:
    """Per piece: fit the offline model (``_fit``), keep it, export it to the runtime's piece."""

    fitted_models: list

    def _fit_pieces(self) -> None:
        self.fitted_models = [self._fit(k, C) for k, C in self._piece_data()]
        self._pieces = [self._export(model) for model in self.fitted_models]

    def predict_fitted(self, k_m) -> np.ndarray:
        """:meth:`predict` through the scikit-learn / torch models (only after :meth:`fit`)."""
        return self._predict_with(k_m, self.fitted_models, self._predict_fitted)


# ---- GP ------------------------------------------------------------------------------------
LENGTH_SCALE_SPANS = (3.0, 100.0)   # length-scale bounds in units of the piece's k range


def fit_gp(k: np.ndarray, C: np.ndarray, nu: float = 1.5, seed: int = 0):
    """A scikit-learn GP of ``C`` (m, n) over ``k`` (m,) [m]: constant x Matern(nu) + white noise,
    ``normalize_y``, hyperparameters by maximum likelihood (3 restarts from ``seed``)."""
    span = max(k[-1] - k[0], 1e-6)
    lo, hi = LENGTH_SCALE_SPANS
    return _fit_gp_inputs(k[:, None], C, lo * span, (lo * span, hi * span), nu, seed)


def _fit_gp_inputs(X: np.ndarray, C: np.ndarray, length_scale, bounds, nu: float, seed: int):
    """The GP of :func:`fit_gp` over inputs ``X`` (m, d), the Matern length scale(s) starting at
    ``length_scale`` within ``bounds`` (one per input: anisotropic)."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    kernel = (ConstantKernel(1.0, (1e-3, 1e3)) * Matern(length_scale, bounds, nu=nu)
              + WhiteKernel(1e-10, (1e-12, 1e-6)))   # near-interpolating: the optima are noise-free
    gp = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=3, random_state=seed)
    with warnings.catch_warnings():   # a length scale resting on its lower bound is by design
        warnings.simplefilter("ignore", ConvergenceWarning)
        gp.fit(X, C)
    return gp


def export_gp(trend: np.ndarray, gp) -> GpPiece:
    """The runtime piece of a fitted GP (kernel of :func:`fit_gp`) around the line ``trend``.
    Reads sklearn's fitted state: ``X_train_``, ``alpha_``, ``kernel_`` and the ``normalize_y``
    statistics ``_y_train_mean`` / ``_y_train_std`` (private; the tests compare with ``predict``)."""
    kernel = gp.kernel_
    const, matern, white = kernel.k1.k1, kernel.k1.k2, kernel.k2
    n = trend.shape[1]
    return GpPiece(trend=np.array(trend, float), k_train=np.array(gp.X_train_[:, 0], float),
                   alpha=np.array(gp.alpha_, float).reshape(len(gp.X_train_), n),
                   constant=float(const.constant_value), length_scale=float(np.squeeze(matern.length_scale)),
                   nu=float(matern.nu), y_mean=np.array(gp._y_train_mean, float).reshape(n),
                   y_std=np.array(gp._y_train_std, float).reshape(n), noise_level=float(white.noise_level))


class SklearnGpGenerator(_Fitted, GpGenerator):
    """The ``gp`` generator fitted with scikit-learn (:func:`fit_gp`) around a least-squares line
    per piece, exported to :class:`~crunner_gym.primitives.generators.GpPiece`.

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
    scale is bounded below by :data:`LENGTH_SCALE_SPANS` ``[0]`` times the piece's range."""

    def _fit(self, k, C):
        trend = fit_line(k, C)
        return trend, fit_gp(k, C - eval_line(trend, k), nu=self.nu, seed=self.seed)

    def _export(self, model) -> GpPiece:
        return export_gp(*model)

    def _predict_fitted(self, model, k):
        trend, gp = model
        return eval_line(trend, k) + np.asarray(gp.predict(k[:, None])).reshape(len(k), -1)


# ---- NN ------------------------------------------------------------------------------------
def make_net(n_out: int, hidden: int = 256, seed: int = 0, n_in: int = 1):
    """The torch ReLU MLP n_in -> hidden -> hidden -> n_out (float64), initialized from ``seed``."""
    import torch

    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(n_in, hidden), torch.nn.ReLU(),
                               torch.nn.Linear(hidden, hidden), torch.nn.ReLU(),
                               torch.nn.Linear(hidden, n_out)).double()


def fit_nn(k: np.ndarray, C: np.ndarray, hidden: int = 256, epochs: int = 3000, weight_decay: float = 1e-3,
           seed: int = 0):
    """(net, piece) for ``C`` (m, n) over ``k`` (m,) [m]: full-batch AdamW with weight decay, then
    L-BFGS on the plain mean squared error; k mapped to [-1, 1], C scaled per column. ``piece``
    is the runtime piece without its layers (:func:`export_nn` fills them)."""
    import torch

    c_std = C.std(axis=0)
    piece = NnPiece([], float(k[0]), float(k[-1]), np.where(c_std > 1e-12, c_std, 1.0))
    net = make_net(C.shape[1], hidden, seed)
    _train_net(net, piece.scale_k(k)[:, None], C / piece.c_scale, epochs, weight_decay)
    return net, piece


def _train_net(net, X: np.ndarray, Y: np.ndarray, epochs: int, weight_decay: float) -> None:
    """Full-batch AdamW with weight decay, then L-BFGS on the plain mean squared error, on one thread."""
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

        def closure():
            lbfgs.zero_grad()
            loss = torch.mean((net(x) - y) ** 2)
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
    return NnPiece(net_layers(net), piece.k_lo_m, piece.k_hi_m, np.array(piece.c_scale, float))


class TorchNnGenerator(_Fitted, NnGenerator):
    """The ``nn`` generator trained with torch (:func:`fit_nn`), exported to
    :class:`~crunner_gym.primitives.generators.NnPiece`: a ReLU MLP 1 -> hidden -> hidden ->
    n_components (float64): full-batch AdamW with weight decay, then L-BFGS on the plain mean
    squared error to pin the training points.

    Architecture chosen by leave-one-out on the 10-entry library, as for the GP (worst / median
    cost increase of the left-out entries): tanh, 64 units (the first version) +335 / +12 %;
    ReLU 64: +78 / +11 %; ReLU 256, decay 1e-4: +21 / +4.6 %; ReLU 256, decay 1e-3: +15 / +6.9 %;
    ReLU 512: +26 / +14 %; a 5-seed ensemble of ReLU 256: +24 / +3.6 % (the ``interp`` baseline:
    +2.2 / +0.7 %). A piecewise-linear network with weight decay leans towards the piecewise-linear
    interpolant, which suits optima that are not smooth in k; it does not reach it. On the shipped
    library, per piece (``crunner learn --loo``, worst / median): +1696 / +10 % (ReLU 256), and
    worse for ReLU 64 (+4428 / +54 %) and for a network around the piece's least-squares line
    (+904 / +45 %): between training points 4 to 19 per piece leave it too free."""

    def _fit(self, k, C):
        return fit_nn(k, C, self.hidden, self.epochs, self.weight_decay, self.seed)

    def _export(self, model) -> NnPiece:
        return export_nn(*model)

    def _predict_fitted(self, model, k):
        import torch

        net, piece = model
        with torch.no_grad():
            out = net(torch.tensor(piece.scale_k(k)[:, None])).numpy()
        return out * piece.c_scale


# ---- over step length x step duration (issue [recovery] item 2) ----------------------------
class _FittedTiming:
    """:class:`_Fitted` for the timing generators: ``predict_fitted(k, ssp)``."""

    fitted_models: list

    def _fit_pieces(self) -> None:
        self.fitted_models = [self._fit_model(U, C) for U, C in self._piece_data()]
        self._pieces = [self._export(model) for model in self.fitted_models]

    def predict_fitted(self, k_m, ssp_s) -> np.ndarray:
        return self._predict_with(k_m, ssp_s, self.fitted_models, self._predict_fitted)


class SklearnGpTimingGenerator(_FittedTiming, GpTimingGenerator):
    """The 2-D ``gp`` fitted with scikit-learn: per branch a least-squares plane in (k, ssp), and
    the GP of :func:`fit_gp`'s kernel, anisotropic, on the residuals over u = (k / 0.05 m,
    ssp / 0.1 s): length scales from 1 to 100 grid cells (1: the grid itself; the 1-D choice of
    3 spans does not carry over to a grid of 5 durations), by maximum likelihood."""

    def _fit_model(self, U, C):
        trend = fit_plane(U, C)
        gp = _fit_gp_inputs(U / self.UNIT, C - plane(trend, U), [3.0, 3.0], (1.0, 100.0), self.nu, self.seed)
        return trend, gp

    def _export(self, model) -> GpPiece2D:
        trend, gp = model
        kernel = gp.kernel_
        const, matern, white = kernel.k1.k1, kernel.k1.k2, kernel.k2
        n = trend.shape[1]
        return GpPiece2D(trend=np.array(trend, float), u_train=np.array(gp.X_train_, float),
                         alpha=np.array(gp.alpha_, float).reshape(len(gp.X_train_), n),
                         constant=float(const.constant_value),
                         length_scale=np.array(matern.length_scale, float).reshape(2), nu=float(matern.nu),
                         y_mean=np.array(gp._y_train_mean, float).reshape(n),
                         y_std=np.array(gp._y_train_std, float).reshape(n), noise_level=float(white.noise_level))

    def _predict_fitted(self, model, U):
        trend, gp = model
        return plane(trend, U) + np.asarray(gp.predict(U / self.UNIT)).reshape(len(U), -1)


class TorchNnTimingGenerator(_FittedTiming, NnTimingGenerator):
    """The 2-D ``nn`` trained with torch: the 1-D network's recipe (:func:`fit_nn`) with two
    inputs, (k, ssp) each mapped to [-1, 1] over the branch's range."""

    def _fit_model(self, U, C):
        c_std = C.std(axis=0)
        piece = NnPiece2D([], U.min(axis=0), U.max(axis=0), np.where(c_std > 1e-12, c_std, 1.0))
        net = make_net(C.shape[1], self.hidden, self.seed, n_in=2)
        _train_net(net, piece.scale(U), C / piece.c_scale, self.epochs, self.weight_decay)
        return net, piece

    def _export(self, model) -> NnPiece2D:
        net, piece = model
        return NnPiece2D(net_layers(net), piece.lo, piece.hi, np.array(piece.c_scale, float))

    def _predict_fitted(self, model, U):
        import torch

        net, piece = model
        with torch.no_grad():
            out = net(torch.tensor(piece.scale(U))).numpy()
        return out * piece.c_scale


def make_timing_generator(kind: str, **kwargs) -> TimingGenerator:
    """A timing generator of ``kind`` (linear, gp, nn) to fit; kwargs go to its constructor."""
    classes = {"linear": LinearTimingGenerator, "gp": SklearnGpTimingGenerator, "nn": TorchNnTimingGenerator}
    if kind not in classes:
        raise ValueError(f"unknown timing generator kind {kind!r}; choose one of {TIMING_KINDS}")
    return classes[kind](**kwargs)


def make_generator(kind: str, **kwargs) -> Generator:
    """A generator of ``kind`` (interp, gp, nn) to fit; kwargs go to its constructor."""
    classes = {"interp": InterpGenerator, "gp": SklearnGpGenerator, "nn": TorchNnGenerator}
    if kind not in classes:
        raise ValueError(f"unknown generator kind {kind!r}; choose one of {KINDS}")
    return classes[kind](**kwargs)
