"""Transition between two walking primitives, eq. (14).

    y(t) = beta(t) y_1(t) + (1 - beta(t)) y_2(t)

with beta a cubic B-spline (twice continuously differentiable) falling from 1
to 0 between ``t_start`` and ``t_end`` (both inside the single-support
phase), its control points (1, 1, 1, 0, 0, 0) on a clamped uniform knot
vector: beta' and beta'' vanish at both ends, so y, y-dot and y-ddot are
continuous where the blend begins and ends, and the link torque, hence the
motor position theta = q + K^-1 tau, stays continuous.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.interpolate import BSpline

from crunner_gym.fast import tick as kernels

_CONTROL = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
_DEGREE = 3


@lru_cache(maxsize=64)
def _spline(t_start_s: float, t_end_s: float) -> np.ndarray:
    """beta and its two derivative splines (SciPy's, built once per blend interval) packed for
    :func:`crunner_gym.fast.tick.blend_weight`: knots (rows 0-2, zero-padded), coefficients
    (rows 3-5), [t_start, t_end] (row 6)."""
    n_inner = len(_CONTROL) - _DEGREE - 1
    inner = np.linspace(t_start_s, t_end_s, n_inner + 2)[1:-1]
    knots = np.concatenate([[t_start_s] * (_DEGREE + 1), inner, [t_end_s] * (_DEGREE + 1)])
    b = BSpline(knots, _CONTROL, _DEGREE, extrapolate=False)
    packed = np.zeros((7, len(knots)))
    for i, sp in enumerate((b, b.derivative(1), b.derivative(2))):
        packed[i, :len(sp.t)] = sp.t
        c = np.asarray(sp.c, dtype=float).reshape(-1)
        packed[3 + i, :len(c)] = c
    packed[6, :2] = t_start_s, t_end_s
    return packed


class BlendWeight:
    """beta(t) of eq. (14) and its first two derivatives (compiled de Boor evaluation,
    :func:`crunner_gym.fast.tick.blend_weight`, equal bit for bit to SciPy's ``BSpline``)."""

    def __init__(self, t_start_s: float, t_end_s: float):
        if not (np.isfinite(t_start_s) and np.isfinite(t_end_s) and t_end_s > t_start_s):
            raise ValueError(f"blend needs t_end_s > t_start_s, got [{t_start_s}, {t_end_s}]")
        self.t_start_s, self.t_end_s = float(t_start_s), float(t_end_s)
        self._spl = _spline(self.t_start_s, self.t_end_s)

    def into(self, t: float, out: np.ndarray) -> np.ndarray:
        """(beta, beta-dot, beta-ddot) at ``t`` [s] written into ``out`` (3,)."""
        kernels.blend_weight(self._spl, float(t), out)
        return out

    def __call__(self, t: float) -> tuple[float, float, float]:
        """(beta, beta-dot [1/s], beta-ddot [1/s^2]) at time ``t`` [s]."""
        b = self.into(t, np.empty(3))
        return float(b[0]), float(b[1]), float(b[2])


def blend(beta: tuple[float, float, float], a: tuple[np.ndarray, np.ndarray, np.ndarray],
          b: tuple[np.ndarray, np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (14) and its time derivatives: (y, y-dot, y-ddot) of beta a + (1 - beta) b."""
    w, dw, ddw = beta
    (ya, dya, ddya), (yb, dyb, ddyb) = a, b
    diff, ddiff = ya - yb, dya - dyb
    y = yb + w * diff
    dy = dyb + w * ddiff + dw * diff
    ddy = ddyb + w * (ddya - ddyb) + 2.0 * dw * ddiff + ddw * diff
    return y, dy, ddy
