"""One walking step as a function of its spline parameters (paper sec. IV).

A step of duration T = t_ssp + t_dsp starts at lift-off of the rear (left)
foot and ends at lift-off of the right foot. Frame: the stance (right) sole
point below the ankle is the origin, flat, for the whole step (eq. (8)).

Parameterisation (all clamped uniform B-splines, :mod:`crunner_gym.primitives.splines`):

* base b(t) = [x, z, pitch] of the trunk (hip axis) on [0, T], degree d;
* swing-foot sole pose s(t) = [x, z, pitch] on [0, T], degree d;
* load-sharing weight alpha(t) of eq. (9) on the double support [t_ssp, T].

The joints follow from the analytic leg inverse kinematics (stance leg to the
fixed right foot, swing leg to s(t)), so the stance contact (8), the start and
touch-down step geometry (12)-(13) and the impact-invariant touch-down (zero
swing-foot velocity) hold exactly, not only at grid points. The cyclic
projector :class:`StepParameterization` ties the end of the base spline to its
start shifted by the step length k (legs swapped: the left foot is the next
stance foot), so y, its first d - 1 derivatives, tau and tau-dot repeat from
step to step. Degree d >= 5 makes q four times continuously differentiable,
hence tau-ddot and the motor torque of eq. (10) continuous.

Wrenches and torques (eq. (2), (9)): with O the inverse dynamics,
[tau; W1'; W2'] is the minimum-norm solution of
O = [0; tau] + alpha J1^T W1' + (1 - alpha) J2^T W2', and the foot wrenches are
W1 = alpha W1', W2 = (1 - alpha) W2'. Since that system has full row rank,
the solution is x = A^T lambda with (A A^T) lambda = O, where
A A^T = diag(0, 0, 0, 1, ..., 1) + alpha^2 J1^T J1 + (1 - alpha)^2 J2^T J2,
so tau = lambda[3:], W1 = alpha^2 J1 lambda, W2 = (1 - alpha)^2 J2 lambda. In
single support alpha = 1: the unique single-support solution. The norm is the
plain Euclidean one of eq. (9) (N and N m mixed).

Motor side, eq. (3), (10): theta = q + K^-1 tau, dtheta = dq + K^-1 dtau,
tau_m = B (ddq + K^-1 ddtau) + tau, with dtau, ddtau exact from the jets. The
equivalent rigid robot (``SeaBiped.rigid``, the motor inertia on the link) is
the limit K^-1 = 0: theta = q, tau_m = B ddq + tau.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crunner_gym.robot.params import RobotParams
from crunner_gym.primitives.dynamics import (NDOF, PlanarModel, foot_point, inverse_dynamics, jacobian_columns,
                                   jacobian_transpose_times,
                                   jacobian_times, kinematics, leg_ik, rotate, sole_pose)
from crunner_gym.primitives.jet import Jet
from crunner_gym.primitives.splines import UniformBSpline

RIGHT, LEFT = 0, 1


@dataclass(frozen=True)
class SeaBiped:
    """What the step needs of the robot: the planar link model and the SEA constants."""

    model: PlanarModel
    stiffness: np.ndarray        # K per joint [N m/rad], LINK_JOINTS order
    motor_inertia: np.ndarray    # B per joint [kg m^2]
    sole_extent: tuple[float, float]   # heel and toe relative to the sole point below the ankle [m]
    rigid: bool = False          # the equivalent rigid robot: theta = q, tau_m = tau + B ddq

    @classmethod
    def from_params(cls, p: RobotParams, rigid: bool = False) -> "SeaBiped":
        a = p.actuators
        return cls(PlanarModel.from_params(p), np.tile(a.stiffness_Nm_per_rad.as_tuple(), 2),
                   np.full(6, a.motor_inertia_kgm2), p.foot.cop_range_m, rigid)


class StepParameterization:
    """Free parameters x -> spline control points, affine in x and in the step length k [m].

    Ties (the linear projector of sec. IV): base: the last d control points follow from
    the first d so that b and its first d - 1 derivatives at T equal those at 0, x shifted
    by k (cyclic gait); swing foot: the first d equal the start pose
    (-k, 0, 0) (H_start, eq. (12)), all that reach into double support equal the
    touch-down pose (k, 0, 0) (H_DSP, eq. (13)); alpha: 1 at the start of double support
    and 0 at its end, with two vanishing derivatives there (three points each end).
    """

    def __init__(self, ssp_s: float, dsp_s: float, knot_interval_s: float, degree: int,
                 alpha_intervals: int, alpha_degree: int):
        self.ssp_s, self.dsp_s = float(ssp_s), float(dsp_s)
        self.duration_s = self.ssp_s + self.dsp_s
        n_ssp = ssp_s / knot_interval_s
        n_int = self.duration_s / knot_interval_s
        if abs(n_ssp - round(n_ssp)) > 1e-9 or abs(n_int - round(n_int)) > 1e-9:
            raise ValueError(f"knot interval {knot_interval_s} s must divide the single support "
                             f"{ssp_s} s and the step duration {self.duration_s} s")
        self.n_ssp, n_int, d = int(round(n_ssp)), int(round(n_int)), int(degree)
        if d < 5:
            raise ValueError(f"spline degree {d} < 5: the motor torque (eq. (10)) would jump")
        if alpha_degree < 3:
            raise ValueError(f"alpha degree {alpha_degree} < 3: alpha-ddot, hence tau_m, would jump")
        self.spline = UniformBSpline(0.0, self.duration_s, n_int, d)
        self.alpha_spline = UniformBSpline(self.ssp_s, self.duration_s, alpha_intervals, alpha_degree)
        n, na = self.spline.n_ctrl, self.alpha_spline.n_ctrl
        if n < 2 * d or self.n_ssp < d + 1 or na < 7:
            raise ValueError("too few knot intervals for the ties of the cyclic step")
        self.degree = d
        # layout of the full control vector: base (n x 3, column-major by channel), swing (n x 3), alpha (na)
        self.n_full = 6 * n + na
        cols, shift, const = [], np.zeros(self.n_full), np.zeros(self.n_full)

        def free(index: int) -> None:
            e = np.zeros(self.n_full)
            e[index] = 1.0
            cols.append(e)

        # base: derivatives 0..d-1 at T equal those at 0 (clamped ends are mirror images, so the
        # last d control points are G times the first d, G = D_T^-1 D_0), x shifted by k
        sp = self.spline
        D0 = np.array([sp.basis(0.0, nu)[0, :d] for nu in range(d)])
        DT = np.array([sp.basis(self.duration_s, nu)[0, n - d:] for nu in range(d)])
        G = np.linalg.solve(DT, D0)
        for ch in range(3):
            for i in range(n - d):
                e = np.zeros(self.n_full)
                e[ch * n + i] = 1.0
                if i < d:
                    e[ch * n + n - d: ch * n + n] = G[:, i]
                cols.append(e)
            if ch == 0:
                shift[n - d: n] = 1.0                           # x at the end = x at the start + k
        for ch in range(3):                                     # swing foot
            off = 3 * n + ch * n
            for i in range(d, self.n_ssp):
                free(off + i)
            if ch == 0:
                shift[off: off + d] = -1.0                      # start at x = -k
                shift[off + self.n_ssp: off + n] = 1.0          # touch down at x = +k
        off = 6 * n                                             # alpha
        const[off: off + 3] = 1.0
        for i in range(3, na - 3):
            free(off + i)
        self.S = np.array(cols).T          # (n_full, n_free)
        self.shift, self.const = shift, const
        self.n_free = self.S.shape[1]

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_basis_cache"}

    def full(self, x, k: float):
        """Full control vector S x + k shift + const (NumPy or casadi x)."""
        return self.S @ x + k * self.shift + self.const

    def split(self, full) -> tuple:
        """(base (n, 3), swing (n, 3), alpha (na,)) control points from a full NumPy vector."""
        n = self.spline.n_ctrl
        full = np.asarray(full, dtype=float)
        return (full[:3 * n].reshape(3, n).T, full[3 * n: 6 * n].reshape(3, n).T, full[6 * n:])

    def basis_stack(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Taylor-coefficient basis: E (len(t), d_order + 1, n) for the order-4 jets of base and
        swing, and Ea (len(t), 3, na) for the order-2 jet of alpha (alpha = 1 before t_ssp).
        The last few sample grids' bases are kept (every primitive of a library is tabulated on
        the same 1 ms grid)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        key = (t.shape, t.tobytes())
        cache = self.__dict__.setdefault("_basis_cache", {})
        hit = cache.get(key)
        if hit is not None:
            return hit
        fact = [1.0, 1.0, 2.0, 6.0, 24.0]
        E = np.stack([self.spline.basis(t, nu) / fact[nu] for nu in range(5)], axis=1)
        Ea = np.stack([self.alpha_spline.basis(t, nu) / fact[nu] for nu in range(3)], axis=1)
        E.flags.writeable = Ea.flags.writeable = False      # shared by every caller of this grid
        if len(cache) >= 4:
            cache.pop(next(iter(cache)))
        cache[key] = (E, Ea)
        return E, Ea

    def coefficients(self, full, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Taylor coefficients at times ``t`` from a full NumPy control vector: base and swing
        foot (3 channels, 5 coefficients, len(t)) and alpha (3, len(t))."""
        base, swing, alpha = self.split(full)
        E, Ea = self.basis_stack(t)
        P, n = E.shape[0], E.shape[2]
        bs = E.reshape(P * 5, n) @ np.concatenate([base, swing], axis=1)            # (P * 5, 6)
        bs = np.ascontiguousarray(bs.reshape(P, 5, 6).transpose(2, 1, 0))           # (6, 5, P)
        return bs[:3], bs[3:], np.ascontiguousarray((Ea.reshape(P * 3, -1) @ alpha).reshape(P, 3).T)

    def jets(self, full, t) -> tuple[list[Jet], list[Jet], Jet]:
        """Base, swing-foot and alpha jets at times ``t`` from a full NumPy control vector."""
        bc, sc, ac = self.coefficients(full, t)
        return [Jet(list(bc[ch])) for ch in range(3)], [Jet(list(sc[ch])) for ch in range(3)], Jet(list(ac))


def _solve_spd(M: list[list], rhs: list) -> list:
    """Solve M x = rhs for a symmetric positive definite matrix of jets (None = structural
    zero) by Gaussian elimination without pivoting."""
    n = len(rhs)
    A = [row[:] for row in M]
    b = rhs[:]
    for i in range(n):
        inv = A[i][i].reciprocal()
        for r in range(i + 1, n):
            if A[r][i] is None:
                continue
            f = A[r][i] * inv
            for c in range(i + 1, n):
                if A[i][c] is not None:
                    A[r][c] = -(f * A[i][c]) if A[r][c] is None else A[r][c] - f * A[i][c]
            b[r] = b[r] - f * b[i]
    x = [None] * n
    for i in reversed(range(n)):
        acc = b[i]
        for c in range(i + 1, n):
            if A[i][c] is not None:
                acc = acc - A[i][c] * x[c]
        x[i] = acc * A[i][i].reciprocal()
    return x


def _shared_support(J: list, O: list[Jet], alpha: Jet) -> tuple[list, list]:
    """tau and the foot wrenches by the minimum-norm solution of eq. (9) (module docstring)."""
    w = [alpha * alpha, (1.0 - alpha) * (1.0 - alpha)]
    M = [[None] * NDOF for _ in range(NDOF)]               # A A^T, None = structural zero
    for side in (RIGHT, LEFT):
        cols = J[side]
        for i in range(NDOF):
            for j in range(NDOF):
                if cols[i] is None or cols[j] is None:
                    continue
                term = w[side] * (cols[i][0] * cols[j][0] + cols[i][1] * cols[j][1] + cols[i][2] * cols[j][2])
                M[i][j] = term if M[i][j] is None else M[i][j] + term
    for i in range(3, NDOF):
        M[i][i] = M[i][i] + 1.0
    lam = _solve_spd(M, O)
    W = [tuple(w[side] * v for v in jacobian_times(J[side], lam)) for side in (RIGHT, LEFT)]
    return lam[3:], W


def walking_step(robot: SeaBiped, base: list[Jet], swing: list[Jet], alpha: Jet | None) -> dict:
    """Everything along the step from base and swing-foot jets (order 4) and alpha (order >= 2).

    ``alpha=None`` means single support (alpha = 1): the same solution in closed form, the
    right-foot wrench from the base rows of eq. (2), W1 = J1b^-T O_b (J1b^T is unit lower
    triangular), and tau = O_q - J1q^T W1; cheaper expressions for the OCP.

    Returns jets ``y`` (9, order 4), ``tau`` (6, order 2), ``W`` (2 feet x 3, order 2) and plain
    values ``theta``, ``dtheta``, ``tau_m`` (6 each), ``swing_heel_z``, ``swing_toe_z`` [m]."""
    m = robot.model
    zero = Jet.const(0.0 * base[0].c[0], 4)
    r_sole_r, r_sole_l = m.soles[RIGHT][1], m.soles[LEFT][1]
    ankle_r = tuple(zero - v for v in r_sole_r)                       # right sole at the origin, flat
    sc = swing[2].sin_cos()
    rl = rotate(sc, r_sole_l)
    ankle_l = (swing[0] - rl[0], swing[1] - rl[1])
    hip = (base[0], base[1])
    q = (leg_ik(m.segment_lengths(RIGHT), hip, base[2], ankle_r, zero)
         + leg_ik(m.segment_lengths(LEFT), hip, base[2], ankle_l, swing[2]))
    y = [base[0], base[1], base[2], *q]
    kin = kinematics(m, y)
    O = inverse_dynamics(m, kin)
    J = [jacobian_columns(m, kin, side) for side in (RIGHT, LEFT)]
    if alpha is None:
        c2 = J[RIGHT][2]
        W1 = (O[0], O[1], O[2] - c2[0] * O[0] - c2[1] * O[1])
        gen = jacobian_transpose_times(J[RIGHT], W1)
        tau = [O[i] - gen[i] for i in range(3, NDOF)]
        zero = Jet.const(0.0 * O[0].c[0], O[0].order)
        W = [W1, (zero, zero, zero)]
    else:
        tau, W = _shared_support(J, O, alpha)
    K, B = robot.stiffness, robot.motor_inertia
    compliance = [0.0 if robot.rigid else 1.0 / K[i] for i in range(6)]     # K^-1, zero when rigid
    theta = [q[i].c[0] + tau[i].c[0] * compliance[i] for i in range(6)]
    dtheta = [q[i].deriv(1) + tau[i].deriv(1) * compliance[i] for i in range(6)]
    tau_m = [B[i] * (q[i].deriv(2) + tau[i].deriv(2) * compliance[i]) + tau[i].c[0] for i in range(6)]
    heel = foot_point(m, kin, LEFT, robot.sole_extent[0])
    toe = foot_point(m, kin, LEFT, robot.sole_extent[1])
    return {"y": y, "tau": tau, "W": W, "theta": theta, "dtheta": dtheta, "tau_m": tau_m,
            "swing_heel_z": heel[1].c[0], "swing_toe_z": toe[1].c[0], "kin": kin,
            "sole_l": sole_pose(m, kin, LEFT)}
