"""Clamped B-splines on uniform knots: basis matrices with exact time derivatives.

The walking step of :mod:`crunner_gym.primitives.parameterization` is parameterised by B-splines
(paper sec. IV: "B-Splines for parameterizing y(t) and alpha(t)"). A spline of
degree d on n uniform intervals has n + d control points; its value and first
j derivatives at an end depend only on the j + 1 control points at that end,
which is what the cyclic projector and the fixed foot poses tie (see
:class:`crunner_gym.primitives.parameterization.StepParameterization`). NumPy/SciPy only, so that a
primitive can be evaluated without casadi.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline


class UniformBSpline:
    """Clamped B-spline basis of ``degree`` on ``n_intervals`` equal knot intervals of [t0, t1] [s]."""

    def __init__(self, t0: float, t1: float, n_intervals: int, degree: int):
        if not t1 > t0 or n_intervals < 1 or degree < 1:
            raise ValueError(f"need t1 > t0, n_intervals >= 1, degree >= 1; got {t0}, {t1}, {n_intervals}, {degree}")
        self.t0, self.t1, self.degree = float(t0), float(t1), int(degree)
        inner = np.linspace(t0, t1, n_intervals + 1)
        self.knots = np.concatenate([[t0] * degree, inner, [t1] * degree])
        self.n_ctrl = n_intervals + degree
        self._basis = BSpline(self.knots, np.eye(self.n_ctrl), self.degree, extrapolate=False)
        self._derivs = [self._basis] + [self._basis.derivative(nu) for nu in range(1, degree + 1)]

    def basis(self, t, nu: int = 0) -> np.ndarray:
        """Matrix B with B @ ctrl = d^nu s / dt^nu at times ``t`` (clipped to [t0, t1]), shape (len(t), n_ctrl)."""
        if not 0 <= nu <= self.degree:
            raise ValueError(f"derivative order {nu} outside 0..{self.degree}")
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self.t0, self.t1)
        return self._derivs[nu](t)
