"""A primitive's samples compiled: :func:`crunner_gym.primitives.parameterization.walking_step` per sample time.

The same formulas as the Jet arithmetic of :mod:`crunner_gym.primitives.jet` (leg inverse
kinematics, planar kinematics, the inverse dynamics O of eq. (2), the minimum-norm load sharing
of eq. (9) by Gaussian elimination without pivoting, the motor side of eq. (3), (10)), in the
same order of operations, on truncated Taylor series held as tuples: five coefficients
(order 4) for the configuration, three (order 2) for forces and torques, a coefficient being
f^(k) / k!. A series truncated early has the same leading coefficients as the longer one
truncated later, so the results equal the Jet evaluation's to rounding (tests/test_fast_tick.py
checks 1e-12). One sample costs a few microseconds instead of the Jet arithmetic's NumPy calls,
so the 1 ms table of a new step length takes about a millisecond.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from crunner_gym.fast.tick import R_DDTAU, R_DDY, R_DTAU, R_DY, ROW

NB = 7
NDOF = 9


# ---- order 4 (five coefficients) -------------------------------------------------------------
@nb.njit(cache=True)
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4])


@nb.njit(cache=True)
def _sub(a, b):         # a + (-b), as Jet.__sub__
    return (a[0] + -b[0], a[1] + -b[1], a[2] + -b[2], a[3] + -b[3], a[4] + -b[4])


@nb.njit(cache=True)
def _neg(a):
    return (-a[0], -a[1], -a[2], -a[3], -a[4])


@nb.njit(cache=True)
def _scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s, a[3] * s, a[4] * s)


@nb.njit(cache=True)
def _mul(a, b):
    return (a[0] * b[0],
            a[0] * b[1] + a[1] * b[0],
            a[0] * b[2] + a[1] * b[1] + a[2] * b[0],
            a[0] * b[3] + a[1] * b[2] + a[2] * b[1] + a[3] * b[0],
            a[0] * b[4] + a[1] * b[3] + a[2] * b[2] + a[3] * b[1] + a[4] * b[0])


@nb.njit(cache=True)
def _rec(u):
    inv0 = 1.0 / u[0]
    r0 = inv0
    r1 = -(u[1] * r0) * inv0
    r2 = -(u[1] * r1 + u[2] * r0) * inv0
    r3 = -(u[1] * r2 + u[2] * r1 + u[3] * r0) * inv0
    r4 = -(u[1] * r3 + u[2] * r2 + u[3] * r1 + u[4] * r0) * inv0
    return (r0, r1, r2, r3, r4)


@nb.njit(cache=True)
def _sqrt(u):
    s0 = math.sqrt(u[0])
    h = 0.5 / s0
    s1 = (u[1] - 0.0) * h
    s2 = (u[2] - s1 * s1) * h
    s3 = (u[3] - (s1 * s2 + s2 * s1)) * h
    s4 = (u[4] - (s1 * s3 + s2 * s2 + s3 * s1)) * h
    return (s0, s1, s2, s3, s4)


@nb.njit(cache=True)
def _sincos(u):
    s0, c0 = math.sin(u[0]), math.cos(u[0])
    s1 = (1 * u[1] * c0) * (1.0 / 1)
    c1 = -(1 * u[1] * s0) * (1.0 / 1)
    s2 = (1 * u[1] * c1 + 2 * u[2] * c0) * (1.0 / 2)
    c2 = -(1 * u[1] * s1 + 2 * u[2] * s0) * (1.0 / 2)
    s3 = (1 * u[1] * c2 + 2 * u[2] * c1 + 3 * u[3] * c0) * (1.0 / 3)
    c3 = -(1 * u[1] * s2 + 2 * u[2] * s1 + 3 * u[3] * s0) * (1.0 / 3)
    s4 = (1 * u[1] * c3 + 2 * u[2] * c2 + 3 * u[3] * c1 + 4 * u[4] * c0) * (1.0 / 4)
    c4 = -(1 * u[1] * s3 + 2 * u[2] * s2 + 3 * u[3] * s1 + 4 * u[4] * s0) * (1.0 / 4)
    return (s0, s1, s2, s3, s4), (c0, c1, c2, c3, c4)


@nb.njit(cache=True)
def _integrate(f0, u, g):
    """f with f(0) = f0 and f' = g u' (Jet's _integrate)."""
    f1 = (1 * u[1] * g[0]) * (1.0 / 1)
    f2 = (1 * u[1] * g[1] + 2 * u[2] * g[0]) * (1.0 / 2)
    f3 = (1 * u[1] * g[2] + 2 * u[2] * g[1] + 3 * u[3] * g[0]) * (1.0 / 3)
    f4 = (1 * u[1] * g[3] + 2 * u[2] * g[2] + 3 * u[3] * g[1] + 4 * u[4] * g[0]) * (1.0 / 4)
    return (f0, f1, f2, f3, f4)


@nb.njit(cache=True)
def _arccos(u):
    one_minus = _neg(_mul(u, u))
    one_minus = (one_minus[0] + 1.0, one_minus[1], one_minus[2], one_minus[3], one_minus[4])
    g = _neg(_rec(_sqrt(one_minus)))
    return _integrate(math.acos(u[0]), u, g)


@nb.njit(cache=True)
def _d(a):
    """The series of the time derivative, padded (only its first four coefficients are used)."""
    return (1 * a[1], 2 * a[2], 3 * a[3], 4 * a[4], 0.0)


@nb.njit(cache=True)
def _arctan2(y, x):
    num = _sub(_mul(x, _d(y)), _mul(y, _d(x)))
    rate = _mul(num, _rec(_add(_mul(x, x), _mul(y, y))))
    return (math.atan2(y[0], x[0]), rate[0] * (1.0 / 1), rate[1] * (1.0 / 2), rate[2] * (1.0 / 3),
            rate[3] * (1.0 / 4))


@nb.njit(cache=True)
def _rotate(s, c, rx, rz):
    """R(phi) r: (cos rx + sin rz, -sin rx + cos rz)."""
    return _add(_scale(c, rx), _scale(s, rz)), _add(_scale(_neg(s), rx), _scale(c, rz))


@nb.njit(cache=True)
def _const(v):
    return (v, 0.0, 0.0, 0.0, 0.0)


@nb.njit(cache=True)
def _addc(a, v):
    return (a[0] + v, a[1], a[2], a[3], a[4])


@nb.njit(cache=True)
def _leg_ik(l1, l2, hip_x, hip_z, pitch, ank_x, ank_z, foot):
    dx = _sub(ank_x, hip_x)
    dz = _sub(ank_z, hip_z)
    L2 = _add(_mul(dx, dx), _mul(dz, dz))
    L = _sqrt(L2)
    knee = _addc(_neg(_arccos(_scale(_addc(_neg(L2), l1 * l1 + l2 * l2), 1.0 / (2 * l1 * l2)))), np.pi)
    beta = _arccos(_mul(_addc(L2, l1 * l1 - l2 * l2), _rec(_scale(L, 2 * l1))))
    a_thigh = _sub(_arctan2(_neg(dx), _neg(dz)), beta)
    return _sub(a_thigh, pitch), knee, _sub(foot, _add(a_thigh, knee))


# ---- order 2 (three coefficients) ------------------------------------------------------------
@nb.njit(cache=True)
def _m3(a, b):
    return (a[0] * b[0], a[0] * b[1] + a[1] * b[0], a[0] * b[2] + a[1] * b[1] + a[2] * b[0])


@nb.njit(cache=True)
def _rec3(u):
    inv0 = 1.0 / u[0]
    r1 = -(u[1] * inv0) * inv0
    r2 = -(u[1] * r1 + u[2] * inv0) * inv0
    return (inv0, r1, r2)


@nb.njit(cache=True)
def _dd(a):
    """Second time derivative as a series of three coefficients (Jet.d().d())."""
    return (1 * (2 * a[2]), 2 * (3 * a[3]), 3 * (4 * a[4]))


@nb.njit(cache=True)
def _t3(a):
    return (a[0], a[1], a[2])


@nb.njit(cache=True)
def samples(bodies, soles, legs, gravity, base, swing, alpha, compliance, inertia_m, y_out, tau_out, dtau_out,
            tau_m_out, theta_out, dtheta_out, W_out):
    """walking_step at every sample p: base (3, 5, P) and swing (3, 5, P) Taylor coefficients of
    order 4, alpha (3, P) of order 2; ``bodies`` (NB, 7) as :func:`crunner_gym.fast.planar.pack_model`,
    ``soles`` (2, 3), ``legs`` (2, 2) thigh and shank lengths, ``compliance`` K^-1 (0 rigid),
    ``inertia_m`` B. Writes y, dy, ddy (3, P, 9), tau, dtau, tau_m, theta, dtheta (P, 6) and the
    foot wrenches (P, 2, 3)."""
    P = base.shape[2]
    anc = np.zeros((NB, NB), dtype=np.bool_)
    for i in range(NB):
        b = i
        while b >= 0:
            anc[b, i] = True
            b = int(bodies[b, 0])
    # structural nonzeros of A A^T and of its elimination (the Jet code's None entries)
    moved = np.zeros((2, NDOF), dtype=np.bool_)
    for side in range(2):
        moved[side, 0] = moved[side, 1] = moved[side, 2] = True
        for b in range(1, NB):
            if anc[b, int(soles[side, 0])]:
                moved[side, b + 2] = True
    present = np.zeros((NDOF, NDOF), dtype=np.bool_)
    for side in range(2):
        for i in range(NDOF):
            for j in range(NDOF):
                if moved[side, i] and moved[side, j]:
                    present[i, j] = True
    for i in range(3, NDOF):
        present[i, i] = True
    pattern = np.zeros((NDOF, NDOF, NDOF), dtype=np.bool_)     # present before elimination step i
    for i in range(NDOF):
        pattern[i] = present
        for r in range(i + 1, NDOF):
            if present[r, i]:
                for c in range(i + 1, NDOF):
                    if present[i, c]:
                        present[r, c] = True
    final = present.copy()
    M = np.zeros((NDOF, NDOF, 3))
    Ob = np.zeros((NDOF, 3))
    lam = np.zeros((NDOF, 3))
    Jx = np.zeros((2, NDOF, 3, 5))      # sole Jacobian columns (rows x, z, pitch), order 4
    ang = np.zeros((NB, 5))
    orgx = np.zeros((NB, 5))
    orgz = np.zeros((NB, 5))
    comx = np.zeros((NB, 5))
    comz = np.zeros((NB, 5))
    sins = np.zeros((NB, 5))
    coss = np.zeros((NB, 5))
    q = np.zeros((6, 5))
    for p in range(P):
        b0 = (base[0, 0, p], base[0, 1, p], base[0, 2, p], base[0, 3, p], base[0, 4, p])
        b1 = (base[1, 0, p], base[1, 1, p], base[1, 2, p], base[1, 3, p], base[1, 4, p])
        b2 = (base[2, 0, p], base[2, 1, p], base[2, 2, p], base[2, 3, p], base[2, 4, p])
        s0 = (swing[0, 0, p], swing[0, 1, p], swing[0, 2, p], swing[0, 3, p], swing[0, 4, p])
        s1 = (swing[1, 0, p], swing[1, 1, p], swing[1, 2, p], swing[1, 3, p], swing[1, 4, p])
        s2 = (swing[2, 0, p], swing[2, 1, p], swing[2, 2, p], swing[2, 3, p], swing[2, 4, p])
        al = (alpha[0, p], alpha[1, p], alpha[2, p])
        zero = _const(0.0 * b0[0])
        ankle_rx = _const(0.0 + -soles[0, 1])
        ankle_rz = _const(0.0 + -soles[0, 2])
        ss, cs = _sincos(s2)
        rlx, rlz = _rotate(ss, cs, soles[1, 1], soles[1, 2])
        ankle_lx = _sub(s0, rlx)
        ankle_lz = _sub(s1, rlz)
        qr = _leg_ik(legs[0, 0], legs[0, 1], b0, b1, b2, ankle_rx, ankle_rz, zero)
        ql = _leg_ik(legs[1, 0], legs[1, 1], b0, b1, b2, ankle_lx, ankle_lz, s2)
        for k in range(5):
            q[0, k], q[1, k], q[2, k] = qr[0][k], qr[1][k], qr[2][k]
            q[3, k], q[4, k], q[5, k] = ql[0][k], ql[1][k], ql[2][k]
        # kinematics of every body
        for b in range(NB):
            if b == 0:
                a = b2
                ox, oz = b0, b1
            else:
                pb = int(bodies[b, 0])
                sp = (sins[pb, 0], sins[pb, 1], sins[pb, 2], sins[pb, 3], sins[pb, 4])
                cp = (coss[pb, 0], coss[pb, 1], coss[pb, 2], coss[pb, 3], coss[pb, 4])
                rx, rz = _rotate(sp, cp, bodies[b, 1], bodies[b, 2])
                qa = (q[b - 1, 0], q[b - 1, 1], q[b - 1, 2], q[b - 1, 3], q[b - 1, 4])
                a = _add((ang[pb, 0], ang[pb, 1], ang[pb, 2], ang[pb, 3], ang[pb, 4]), qa)
                ox = _add((orgx[pb, 0], orgx[pb, 1], orgx[pb, 2], orgx[pb, 3], orgx[pb, 4]), rx)
                oz = _add((orgz[pb, 0], orgz[pb, 1], orgz[pb, 2], orgz[pb, 3], orgz[pb, 4]), rz)
            sb, cb = _sincos(a)
            rcx, rcz = _rotate(sb, cb, bodies[b, 4], bodies[b, 5])
            cx, cz = _add(ox, rcx), _add(oz, rcz)
            for k in range(5):
                ang[b, k], orgx[b, k], orgz[b, k] = a[k], ox[k], oz[k]
                sins[b, k], coss[b, k], comx[b, k], comz[b, k] = sb[k], cb[k], cx[k], cz[k]
        # inverse dynamics O (order 2)
        for k in range(NDOF):
            Ob[k, 0] = Ob[k, 1] = Ob[k, 2] = 0.0
        fx0 = fz0 = (0.0, 0.0, 0.0)
        for i in range(NB):
            m = bodies[i, 3]
            cx = (comx[i, 0], comx[i, 1], comx[i, 2], comx[i, 3], comx[i, 4])
            cz = (comz[i, 0], comz[i, 1], comz[i, 2], comz[i, 3], comz[i, 4])
            ddz = _dd(cz)
            fx = _dd(cx)
            fx = (m * fx[0], m * fx[1], m * fx[2])
            fz = (m * (ddz[0] + gravity), m * ddz[1], m * ddz[2])
            if i == 0:
                fx0, fz0 = fx, fz
            else:
                fx0 = (fx0[0] + fx[0], fx0[1] + fx[1], fx0[2] + fx[2])
                fz0 = (fz0[0] + fz[0], fz0[1] + fz[1], fz0[2] + fz[2])
        Ob[0, 0], Ob[0, 1], Ob[0, 2] = fx0
        Ob[1, 0], Ob[1, 1], Ob[1, 2] = fz0
        for k in range(2, NDOF):
            root = 0 if k == 2 else k - 2
            o_x = (orgx[root, 0], orgx[root, 1], orgx[root, 2])
            o_z = (orgz[root, 0], orgz[root, 1], orgz[root, 2])
            first = True
            acc = (0.0, 0.0, 0.0)
            for i in range(NB):
                if not anc[root, i]:
                    continue
                m = bodies[i, 3]
                cx = (comx[i, 0], comx[i, 1], comx[i, 2], comx[i, 3], comx[i, 4])
                cz = (comz[i, 0], comz[i, 1], comz[i, 2], comz[i, 3], comz[i, 4])
                ddz = _dd(cz)
                fx = _dd(cx)
                fx = (m * fx[0], m * fx[1], m * fx[2])
                fz = (m * (ddz[0] + gravity), m * ddz[1], m * ddz[2])
                aa = (ang[i, 0], ang[i, 1], ang[i, 2], ang[i, 3], ang[i, 4])
                mom = _dd(aa)
                I = bodies[i, 6]
                mom = (I * mom[0], I * mom[1], I * mom[2])
                rz_ = (cz[0] + -o_z[0], cz[1] + -o_z[1], cz[2] + -o_z[2])
                rx_ = (cx[0] + -o_x[0], cx[1] + -o_x[1], cx[2] + -o_x[2])
                t1 = _m3(rz_, fx)
                t2 = _m3(rx_, fz)
                term = (t1[0] + -t2[0] + mom[0], t1[1] + -t2[1] + mom[1], t1[2] + -t2[2] + mom[2])
                if first:
                    acc = term
                    first = False
                else:
                    acc = (acc[0] + term[0], acc[1] + term[1], acc[2] + term[2])
            Ob[k, 0], Ob[k, 1], Ob[k, 2] = acc
        # sole Jacobian columns (x, z, pitch rows), order 4
        for side in range(2):
            sb_ = int(soles[side, 0])
            sp = (sins[sb_, 0], sins[sb_, 1], sins[sb_, 2], sins[sb_, 3], sins[sb_, 4])
            cp = (coss[sb_, 0], coss[sb_, 1], coss[sb_, 2], coss[sb_, 3], coss[sb_, 4])
            rx, rz = _rotate(sp, cp, soles[side, 1], soles[side, 2])
            px = _add((orgx[sb_, 0], orgx[sb_, 1], orgx[sb_, 2], orgx[sb_, 3], orgx[sb_, 4]), rx)
            pz = _add((orgz[sb_, 0], orgz[sb_, 1], orgz[sb_, 2], orgz[sb_, 3], orgz[sb_, 4]), rz)
            for k in range(2, NDOF):
                if not moved[side, k]:
                    continue
                o = 0 if k == 2 else k - 2
                cx_ = _sub(pz, (orgz[o, 0], orgz[o, 1], orgz[o, 2], orgz[o, 3], orgz[o, 4]))
                cz_ = _sub((orgx[o, 0], orgx[o, 1], orgx[o, 2], orgx[o, 3], orgx[o, 4]), px)
                for c in range(5):
                    Jx[side, k, 0, c] = cx_[c]
                    Jx[side, k, 1, c] = cz_[c]
        # eq. (9): (A A^T) lambda = O, A A^T = diag(0, 0, 0, 1...) + alpha^2 J1^T J1 + (1 - alpha)^2 J2^T J2
        oma = (-al[0] + 1.0, -al[1], -al[2])           # 1 - alpha, as (-alpha) + 1
        wts = (_m3(al, al), _m3(oma, oma))
        for i in range(NDOF):
            for j in range(NDOF):
                M[i, j, 0] = M[i, j, 1] = M[i, j, 2] = 0.0
        for side in range(2):
            w = wts[side]
            for i in range(NDOF):
                if not moved[side, i]:
                    continue
                for j in range(NDOF):
                    if not moved[side, j]:
                        continue
                    # c_i . c_j of the columns (1, 0, 0), (0, 1, 0), (a, b, 1) (the Jet code's float cases)
                    if i < 2 and j < 2:
                        v = 1.0 if i == j else 0.0
                        term = (w[0] * v, w[1] * v, w[2] * v)
                    elif i < 2 or j < 2:
                        g = j if i < 2 else i
                        e = i if i < 2 else j            # 0: the x row, 1: the z row of column g
                        cg = (Jx[side, g, e, 0], Jx[side, g, e, 1], Jx[side, g, e, 2])
                        term = _m3(w, cg)
                    else:
                        ai = (Jx[side, i, 0, 0], Jx[side, i, 0, 1], Jx[side, i, 0, 2])
                        bi = (Jx[side, i, 1, 0], Jx[side, i, 1, 1], Jx[side, i, 1, 2])
                        aj = (Jx[side, j, 0, 0], Jx[side, j, 0, 1], Jx[side, j, 0, 2])
                        bj = (Jx[side, j, 1, 0], Jx[side, j, 1, 1], Jx[side, j, 1, 2])
                        p1 = _m3(ai, aj)
                        p2 = _m3(bi, bj)
                        term = _m3(w, (p1[0] + p2[0] + 1.0, p1[1] + p2[1], p1[2] + p2[2]))
                    M[i, j, 0] += term[0]
                    M[i, j, 1] += term[1]
                    M[i, j, 2] += term[2]
        for i in range(3, NDOF):
            M[i, i, 0] += 1.0
        # Gaussian elimination without pivoting over the structural nonzeros
        for i in range(NDOF):
            pres = pattern[i]
            inv = _rec3((M[i, i, 0], M[i, i, 1], M[i, i, 2]))
            for r in range(i + 1, NDOF):
                if not pres[r, i]:
                    continue
                f = _m3((M[r, i, 0], M[r, i, 1], M[r, i, 2]), inv)
                for c in range(i + 1, NDOF):
                    if pres[i, c]:
                        fa = _m3(f, (M[i, c, 0], M[i, c, 1], M[i, c, 2]))
                        if pres[r, c]:
                            M[r, c, 0] += -fa[0]
                            M[r, c, 1] += -fa[1]
                            M[r, c, 2] += -fa[2]
                        else:
                            M[r, c, 0], M[r, c, 1], M[r, c, 2] = -fa[0], -fa[1], -fa[2]
                fb = _m3(f, (Ob[i, 0], Ob[i, 1], Ob[i, 2]))
                Ob[r, 0] += -fb[0]
                Ob[r, 1] += -fb[1]
                Ob[r, 2] += -fb[2]
        for i in range(NDOF - 1, -1, -1):
            acc = (Ob[i, 0], Ob[i, 1], Ob[i, 2])
            for c in range(i + 1, NDOF):
                if final[i, c]:
                    t = _m3((M[i, c, 0], M[i, c, 1], M[i, c, 2]), (lam[c, 0], lam[c, 1], lam[c, 2]))
                    acc = (acc[0] + -t[0], acc[1] + -t[1], acc[2] + -t[2])
            x = _m3(acc, _rec3((M[i, i, 0], M[i, i, 1], M[i, i, 2])))
            lam[i, 0], lam[i, 1], lam[i, 2] = x
        # foot wrenches W_side = w_side J_side lambda (values only)
        for side in range(2):
            w = wts[side]
            vx = 0.0 + lam[0, 0]
            vz = 0.0 + lam[1, 0]
            vp = 0.0
            vx = vx + 0.0 * lam[1, 0]
            vz = 0.0 * lam[0, 0] + vz
            first = True
            for k in range(2, NDOF):
                if not moved[side, k]:
                    continue
                vx = vx + Jx[side, k, 0, 0] * lam[k, 0]
                vz = vz + Jx[side, k, 1, 0] * lam[k, 0]
                vp = (0.0 + lam[k, 0]) if first else vp + lam[k, 0]
                first = False
            vp = 0.0 * lam[0, 0] + 0.0 * lam[1, 0] + vp
            W_out[p, side, 0] = w[0] * vx
            W_out[p, side, 1] = w[0] * vz
            W_out[p, side, 2] = w[0] * vp
        # y and its derivatives; the motor side, eq. (3), (10)
        for k in range(3):
            fk = 2.0 if k == 2 else 1.0
            y_out[k, p, 0] = b0[k] * fk
            y_out[k, p, 1] = b1[k] * fk
            y_out[k, p, 2] = b2[k] * fk
            for j in range(6):
                y_out[k, p, 3 + j] = q[j, k] * fk
        for j in range(6):
            tau0, tau1, tau2 = lam[3 + j, 0], lam[3 + j, 1] * 1.0, lam[3 + j, 2] * 2.0
            tau_out[p, j] = tau0
            dtau_out[p, j] = tau1
            theta_out[p, j] = q[j, 0] + tau0 * compliance[j]
            dtheta_out[p, j] = q[j, 1] * 1.0 + tau1 * compliance[j]
            tau_m_out[p, j] = inertia_m[j] * (q[j, 2] * 2.0 + tau2 * compliance[j]) + tau0


@nb.njit(cache=True)
def table_row(table, dt, t, out):
    """The packed row (:data:`crunner_gym.fast.tick.ROW` layout) of a 1 ms table at any ``t`` [s] in
    its span: linear between the neighbouring rows (a row exactly on a grid instant; the error
    between them is dt^2/8 times the second derivative, ~1e-7 of a quantity for 1 ms)."""
    x = t / dt
    n = table.shape[0]
    i = min(max(int(math.floor(x)), 0), n - 2)
    f = min(max(x - i, 0.0), 1.0)
    for c in range(ROW):
        out[c] = table[i, c] + f * (table[i + 1, c] - table[i, c])


GRID_TOL = 1e-6          # a time within this many table steps of a row takes the row


@nb.njit(cache=True)
def table_sample(table, dt, t, interpolate, out):
    """The packed row of a 1 ms table at ``t`` [s] into ``out``: a grid instant's row (within
    :data:`GRID_TOL` steps), else with ``interpolate`` :func:`table_row` inside the table's span;
    False (nothing written) otherwise (:meth:`crunner_gym.primitives.primitive.Primitive.row`)."""
    i = t / dt
    j = int(math.floor(i + 0.5))
    if abs(i - j) < GRID_TOL and 0 <= j < table.shape[0]:
        out[:] = table[j]
        return True
    if interpolate and 0.0 <= t <= (table.shape[0] - 1) * dt:
        table_row(table, dt, t, out)
        return True
    return False


@nb.njit(cache=True)
def chain_rule(row, rate, rate_dot):
    """A packed row of y(tau) sampled at tau(t), rewritten in place as the derivatives in t:
    y' tau', y'' tau'^2 + y' tau'' (``rate`` = tau', ``rate_dot`` = tau''), for y and for tau
    (the wrenches and values unchanged)."""
    r2 = rate * rate
    for i in range(15):
        d1, d2 = (R_DY + i, R_DDY + i) if i < 9 else (R_DTAU + i - 9, R_DDTAU + i - 9)
        v1 = row[d1]
        row[d2] = row[d2] * r2 + v1 * rate_dot
        row[d1] = v1 * rate


def warm_up() -> None:
    """Compile the kernel on the argument types the primitives pass."""
    row = np.zeros(ROW)
    table_row(np.zeros((3, ROW)), 1e-3, 1.5e-3, row)
    table_sample(np.zeros((3, ROW)), 1e-3, 1.5e-3, True, row)
    chain_rule(row, 1.1, 0.1)
    bodies = np.zeros((NB, 7))
    bodies[:, 0] = [-1, 0, 1, 2, 0, 4, 5]
    bodies[:, 3] = 1.0
    bodies[:, 6] = 0.1
    bodies[1:, 2] = -0.4
    soles = np.array([[3.0, 0.0, -0.08], [6.0, 0.0, -0.08]])
    legs = np.full((2, 2), 0.4)
    base = np.zeros((3, 5, 1))
    base[1, 0] = 0.7
    P = 1
    samples(bodies, soles, legs, 9.81, base, np.zeros((3, 5, P)), np.ones((3, P)), np.zeros(6), np.ones(6),
            np.zeros((3, P, 9)), *(np.zeros((P, 6)) for _ in range(5)), np.zeros((P, 2, 3)))
