"""Compiled glue of the balancer's force QP (:class:`crunner_gym.control.wrench_qp.WrenchQP`):
building the problem data of eq. (20)-(21) in place, checking DAQP's answer, the residual.

The problem data are built operation for operation as the NumPy formulation (Q is diagonal:
f = -(Q W^d) is -(q_i W^d_i) exactly), so DAQP sees bit for bit the same problems, which the
QP's pickling replay relies on.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def exact_data(G, w, wd, q, A, bu, bl, f):
    """Eq. (20)-(21) data for DAQP in place: f = -(Q W^d) (Q = diag(q)), the equality rows
    A[:3] = G, bu[:3] = bl[:3] = w. Returns False (and builds nothing) if an input is not finite."""
    for v in w:
        if not np.isfinite(v):
            return False
    for v in wd:
        if not np.isfinite(v):
            return False
    for r in range(G.shape[0]):
        for c in range(G.shape[1]):
            if not np.isfinite(G[r, c]):
                return False
    for i in range(wd.shape[0]):
        f[i] = -(q[i] * wd[i])
    for r in range(3):
        for c in range(G.shape[1]):
            A[r, c] = G[r, c]
        bu[r] = w[r]
        bl[r] = w[r]
    return True


@nb.njit(cache=True)
def none_active(lam, start):
    """No multiplier from ``start`` on is nonzero (no inequality active)."""
    for i in range(start, lam.shape[0]):
        if lam[i] != 0.0:
            return False
    return True


@nb.njit(cache=True)
def residual(G, x, w, out):
    """out = G x - w; returns whether x is finite."""
    ok = True
    for v in x:
        if not np.isfinite(v):
            ok = False
    for r in range(G.shape[0]):
        s = 0.0
        for c in range(G.shape[1]):
            s += G[r, c] * x[c]
        out[r] = s - w[r]
    return ok


def warm_up() -> None:
    """Compile the kernels on the argument types the walking system passes."""
    G = np.zeros((3, 6))
    for g in (G, G[:, :3]):
        n = g.shape[1]
        exact_data(g, np.zeros(3), np.zeros(n), np.ones(n), np.zeros((3 + 5 * n // 3, n)), np.zeros(8), np.zeros(8),
                   np.zeros(n))
        residual(g, np.zeros(n), np.zeros(3), np.zeros(3))
    none_active(np.zeros(8), 3)
