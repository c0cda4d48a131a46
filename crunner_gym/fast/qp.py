"""Compiled glue of the balancer's force QP (:class:`crunner_gym.control.wrench_qp.WrenchQP`):
building the problem data of eq. (20)-(21) in place (alone, or straight from the balancer's
kinematics pass, :func:`balance_data`), checking DAQP's answer, the residual.

The problem data are built operation for operation as the NumPy formulation (Q is diagonal:
f = -(Q W^d) is -(q_i W^d_i) exactly), so DAQP sees bit for bit the same problems, which the
QP's pickling replay relies on.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from crunner_gym.fast import daqp_c, planar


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


FRESH, FEASIBLE = 4, 8       # bits of balance_qp's result above n


@nb.njit(cache=True)
def balance_qp(bd, anc, soles, ysrc, dysrc, y_idx, dy_idx, yd, dyd, ddyd, bal0, bal1, offset, gains, weight,
               landing, W_des, out, G, Wint, q, A, bu, bl, f, wd, ptrs, x, lam, res32, first_mutable, r, W_bal):
    """The balancer's tick from the measured state to the balancing feet's wrenches, one call:
    :func:`crunner_gym.fast.planar.balance` (its arguments up to ``landing``, then ``out``,
    ``G``, ``Wint``); the QP data of its n balancing feet in place (:func:`exact_data` on q, A,
    bu, bl, f, with ``wd`` (3 n,) the planned wrenches ``W_des`` (2, 3) of the balancing feet,
    right first); DAQP on them in the C workspace ``ptrs``, ``x``, ``lam``, ``res32``
    (:func:`crunner_gym.fast.daqp_c.solve`); r = G x - w; and where that solve is feasible,
    :func:`crunner_gym.fast.planar.finish` with x into ``out`` and ``W_bal``.

    Returns n + :data:`FRESH` (no inequality from ``first_mutable`` on active after a solved
    problem) + :data:`FEASIBLE` (solved, x finite), or 0 when the data are not finite (no solve)."""
    n = planar.balance(bd, anc, soles, ysrc, dysrc, y_idx, dy_idx, yd, dyd, ddyd, bal0, bal1, offset, gains, weight,
                       landing, out, G, Wint)
    k = 0
    for side in range(2):
        if bal0 if side == 0 else bal1:
            for c in range(3):
                wd[3 * k + c] = W_des[side, c]
            k += 1
    Gn = G[:, :3 * n]
    w = out[planar.O_W:planar.O_W + 3]
    if not exact_data(Gn, w, wd, q, A, bu, bl, f):
        return 0
    flag = daqp_c.solve(ptrs, daqp_c.UPDATE_DATA, res32)
    code = n
    solved = flag == daqp_c.OPTIMAL
    if solved and none_active(lam, first_mutable):
        code |= FRESH
    if residual(Gn, x, w, r) and solved:
        code |= FEASIBLE
        planar.finish(out, n, x.reshape((n, 3)), bal0, W_bal)
    return code


def warm_up() -> None:
    """Compile the kernels on the argument types the walking system passes."""
    G = np.zeros((3, 6))
    for g in (G, G[:, :3]):
        n = g.shape[1]
        exact_data(g, np.zeros(3), np.zeros(n), np.ones(n), np.zeros((3 + 5 * n // 3, n)), np.zeros(8), np.zeros(8),
                   np.zeros(n))
        residual(g, np.zeros(n), np.zeros(3), np.zeros(3))
    none_active(np.zeros(8), 3)
    i9 = np.arange(9, dtype=np.int32)
    y = np.zeros(9)
    bd = np.zeros((planar.NB, 7))
    bd[:, 3] = 1.0          # masses
    for bal1, n in ((False, 1), (True, 2)):
        m = 3 + 5 * n
        A, bu, bl, f = np.zeros((m, 3 * n)), np.ones(m), np.zeros(m), np.zeros(3 * n)
        A[:3, :3] = np.eye(3)
        ws = daqp_c.Workspace(np.eye(3 * n), f, A, bu, bl, np.zeros(m, dtype=np.int32))
        balance_qp(bd, np.eye(planar.NB), np.zeros((2, 3)), y, y, i9, i9, y, y, y, True, bal1, np.zeros((2, 3)),
                   np.zeros((4, 3, 3)), 1.0, np.full(planar.L_SIZE, -1.0), np.zeros((2, 3)), np.zeros(planar.O_SIZE),
                   np.zeros((3, 6)), np.zeros((2, 3)), np.ones(3 * n), A, bu, bl, f, np.zeros(3 * n), ws.ptrs, ws.x,
                   ws.lam, ws.res32, 3, np.zeros(3), np.zeros((2, 3)))
