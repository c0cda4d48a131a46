"""The network generator: a ReLU MLP d -> hidden -> hidden -> n_components (float64) per piece,
predicted in NumPy from the exported weights. Training (torch: AdamW, then L-BFGS) and the
choice of the architecture: :mod:`learning.generators`. ``epochs`` and ``weight_decay`` are
the training settings, kept in meta.json.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crunner_gym.primitives.generators.base import Generator
from crunner_gym.primitives.generators.files import is_int, meta_value

NN_LAYERS = 3     # Linear(d, h), ReLU, Linear(h, h), ReLU, Linear(h, n_components)


def mlp_forward(layers: list, h: np.ndarray) -> np.ndarray:
    """A ReLU MLP's forward pass in float64, as torch's ``Linear`` (x W^T + b) and ``ReLU``:
    ``layers`` [(weight (out, in), bias (out,))], a ReLU between them; ``h`` (m, in)."""
    for j, (w, b) in enumerate(layers):
        h = h @ w.T + b
        if j < len(layers) - 1:
            h = np.maximum(h, 0.0)
    return h


@dataclass
class NnPiece:
    """The network of one piece: inputs X (m, d) mapped to [-1, 1] over ``lo`` .. ``hi``, and the
    output scale."""

    layers: list              # [(weight (out, in), bias (out,))] per Linear, a ReLU between them
    lo: np.ndarray            # (d,) [m (, s)]
    hi: np.ndarray
    c_scale: np.ndarray

    def scale(self, X: np.ndarray) -> np.ndarray:
        return 2.0 * (X - self.lo) / np.maximum(self.hi - self.lo, 1e-12) - 1.0

    def predict(self, X: np.ndarray) -> np.ndarray:
        return mlp_forward(self.layers, self.scale(X)) * self.c_scale


class NnGenerator(Generator):
    """The module docstring's network; training needs :class:`learning.generators.TorchNnGenerator`."""

    kind = "nn"
    TRAIN_TOL_STD = {1: 1e-4, 2: 1e-2}   # over (k, ssp): measured 8e-3 on the first 2-D library (65 entries)

    def __init__(self, n_components: int = 6, seed: int = 0, hidden: int = 256, epochs: int = 3000,
                 weight_decay: float = 1e-3, lbfgs_weight_decay: float = 0.0):
        super().__init__(n_components, seed)
        self.hidden, self.epochs, self.weight_decay = hidden, epochs, weight_decay
        self.lbfgs_weight_decay = lbfgs_weight_decay

    def _fit(self, X, C):
        raise NotImplementedError("training the network needs torch: learning.generators.make_generator('nn')")

    def _predict(self, model: NnPiece, X):
        return model.predict(X)

    def _extra_arrays(self):
        one = self.n_inputs == 1       # over k alone: the range as (2,) [m]
        out = {}
        for i, p in enumerate(self._pieces):
            out |= {f"nn_c_scale_{i}": p.c_scale,
                    (f"nn_k_range_{i}" if one else f"nn_range_{i}"): np.concatenate([p.lo, p.hi]) if one
                    else np.array([p.lo, p.hi])}
            for j, (w, b) in enumerate(p.layers):
                out |= {f"nn_weight_{i}_{j}": w, f"nn_bias_{i}_{j}": b}
        return out

    def _extra_meta(self):
        return {"hidden": self.hidden, "epochs": self.epochs, "weight_decay": self.weight_decay,
                "lbfgs_weight_decay": self.lbfgs_weight_decay}

    @classmethod
    def meta_kwargs(cls, meta, path):
        return {"hidden": meta_value(meta, "hidden", path, lambda v: is_int(v) and v >= 1, "a positive integer"),
                "epochs": meta_value(meta, "epochs", path, is_int, "an integer"),
                "weight_decay": meta_value(meta, "weight_decay", path),
                # absent in the models saved before it was a setting: they were trained without it
                "lbfgs_weight_decay": meta_value(meta, "lbfgs_weight_decay", path) if "lbfgs_weight_decay" in meta
                else 0.0}

    def _load_pieces(self, a):
        n, h, dim = self._pca.basis.shape[0], self.hidden, self.n_inputs
        sizes = [(h, dim), *[(h, h)] * (NN_LAYERS - 2), (n, h)]     # (out, in) per Linear
        self._pieces = []
        for i in range(len(self.breaks_m) + 1):
            layers = [(a.get(f"nn_weight_{i}_{j}", s), a.get(f"nn_bias_{i}_{j}", s[:1])) for j, s in enumerate(sizes)]
            if dim == 1:
                lo, hi = a.get(f"nn_k_range_{i}", (2,)).reshape(2, 1)
            else:
                lo, hi = a.get(f"nn_range_{i}", (2, 2))
            self._pieces.append(NnPiece(layers, lo, hi, a.get(f"nn_c_scale_{i}", (n,))))
