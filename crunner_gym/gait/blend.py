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

import numpy as np
from scipy.interpolate import BSpline

_CONTROL = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
_DEGREE = 3


class BlendWeight:
    """beta(t) of eq. (14) and its first two derivatives."""

    def __init__(self, t_start_s: float, t_end_s: float):
        if not (np.isfinite(t_start_s) and np.isfinite(t_end_s) and t_end_s > t_start_s):
            raise ValueError(f"blend needs t_end_s > t_start_s, got [{t_start_s}, {t_end_s}]")
        self.t_start_s, self.t_end_s = float(t_start_s), float(t_end_s)
        n_inner = len(_CONTROL) - _DEGREE - 1
        inner = np.linspace(t_start_s, t_end_s, n_inner + 2)[1:-1]
        knots = np.concatenate([[t_start_s] * (_DEGREE + 1), inner, [t_end_s] * (_DEGREE + 1)])
        self._b = BSpline(knots, _CONTROL, _DEGREE, extrapolate=False)
        self._db = self._b.derivative(1)
        self._ddb = self._b.derivative(2)

    def __call__(self, t: float) -> tuple[float, float, float]:
        """(beta, beta-dot [1/s], beta-ddot [1/s^2]) at time ``t`` [s]."""
        if t <= self.t_start_s:
            return 1.0, 0.0, 0.0
        if t >= self.t_end_s:
            return 0.0, 0.0, 0.0
        return float(self._b(t)), float(self._db(t)), float(self._ddb(t))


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
