"""The walking OCP of the cyclic primitives (paper sec. III-IV, eq. (5)-(13)).

For a step length k [m], minimise Gamma = int_0^T tau_m' tau_m dt (eq. (5)) over
the free spline parameters of :class:`crunner_gym.primitives.parameterization.StepParameterization`
subject to, on the solve grid:

* eq. (6) on every foot in contact (right foot all step, left foot in double
  support), through :class:`crunner_gym.control.contact.ContactModel` with the
  planning margins (60 % of the CoP range);
* eq. (7): |theta-dot| <= 60 % of the motor speed limit, |tau_m| <= tau_m,max;
  the link torque |tau| <= tau_max; the joint limits (knee >= knee_min_rad, off
  the stretched-leg singularity);
* the swing foot (heel and toe) above the floor in single support, and at
  least ``clearance_m`` above it during the swing (the ``clearance_window`` fractions of
  the single support). The window is a fraction of the swing's time, not of its direction:
  for a backward step (k < 0, the swing foot travelling from |k| ahead of the stance foot to
  |k| behind it) it is the same lift, heel and toe both, over the same part of the swing;
  at k = 0 it is a step in place that still lifts the foot;
* optionally (``shaping``, :class:`crunner_gym.primitives.ocp_config.Shaping`; all off by
  default, the paper's OCP): a band on the trunk pitch, on the CoM height about its step
  mean, an upper bound on the total normal force (:data:`SHAPING_GROUPS`), and a positive
  link-work term added to the cost.

Eq. (8), (12), (13), the impact-invariant touch-down and cyclicity hold by
construction of the parameterisation. Every bound is tightened by
``solve_backoff`` in the solve; after it, :meth:`WalkingOCP.check` re-evaluates
every constraint with the true bounds on a grid ``check_refinement`` times finer
(NumPy, the same formulas). A violation there (between solve-grid points) makes
:meth:`WalkingOCP.solve` re-solve from the solution with the margin 1 - backoff
multiplied by ``backoff_growth``, up to ``backoff_retries`` times, then raise
:class:`InfeasibleStepError` when any constraint is still violated by more than
``check_tol``.
IPOPT through casadi ``nlpsol`` (``expand=True``, exact Hessian); the step
length and the backoff are NLP parameters, so one solver (built once, about a
minute and 4 GB) serves the whole library. ``actuation: rigid`` solves the same
OCP for the equivalent rigid robot (:mod:`crunner_gym.primitives.parameterization`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import casadi as ca
import numpy as np

from crunner_gym.control.contact import ContactModel
from crunner_gym.primitives.dynamics import com
from crunner_gym.robot.params import GRAVITY_M_S2, RobotParams, load_robot
from crunner_gym.primitives.jet import Jet
from crunner_gym.primitives.ocp_config import OcpConfig, load_ocp_config, parameterization
from crunner_gym.primitives.parameterization import SeaBiped, StepParameterization, walking_step


# ---- errors and results -------------------------------------------------------------------
class InfeasibleStepError(RuntimeError):
    """No step satisfying every constraint was found; ``violations`` maps each violated
    constraint to its largest violation (in the constraint's unit)."""

    def __init__(self, step_length_m: float, violations: dict[str, float], detail: str = "",
                 solver_status: str = ""):
        self.step_length_m, self.violations = step_length_m, dict(violations)
        self.solver_status = solver_status      # IPOPT's return status, where IPOPT ran
        listed = ", ".join(f"{k} by {v:.3g}" for k, v in sorted(violations.items(), key=lambda kv: -kv[1]))
        super().__init__(f"step length {step_length_m:.3f} m infeasible: {listed or 'no constraint listed'}"
                         + (f" ({detail})" if detail else ""))


@dataclass
class StepSolution:
    """A solved primitive: free parameters, full control vector, figures."""

    step_length_m: float
    x: np.ndarray                 # free parameters
    controls: np.ndarray          # full control vector (StepParameterization.full)
    cost: float                   # Gamma of eq. (5) on the fine grid [N^2 m^2 s]
    iterations: int
    solve_time_s: float
    status: str
    max_violation: float          # largest fine-grid violation over all constraints (their units)
    margins: dict                 # per constraint: smallest fine-grid slack (negative = violated)
    peaks: dict                   # peak |tau|, |tau_m|, |theta-dot| as fractions of their limits
    backoff: float                # fraction of every bound used in the (last) solve


# ---- constraints --------------------------------------------------------------------------
@dataclass(frozen=True)
class Bounds:
    """The physical bounds of the OCP, scaled by ``backoff`` (1.0 = the true bounds)."""

    q_lower: np.ndarray
    q_upper: np.ndarray
    tau_max: float
    tau_m_max: float
    dtheta_max: float
    contact: ContactModel
    clearance_m: float
    # the optional shaping bounds (+-inf = off): |pitch - pitch_center| <= pitch_max,
    # |z_CoM - mean z_CoM| <= com_z_half_range, f_z_total_min <= f_z,r + f_z,l <= f_z_total_max
    pitch_center_rad: float = 0.0
    pitch_max_rad: float = np.inf
    com_z_half_range_m: float = np.inf
    f_z_total_max_N: float = np.inf
    f_z_total_min_N: float = -np.inf

    @classmethod
    def build(cls, p: RobotParams, cfg: OcpConfig, backoff: float = 1.0) -> "Bounds":
        a, mg = p.actuators, cfg.margins
        lim = p.joint_limits_rad.as_tuple()
        lower = np.array([r.lower for r in lim] * 2)
        lower[[1, 4]] = np.maximum(lower[[1, 4]], cfg.knee_min_rad)
        upper = np.array([r.upper for r in lim] * 2)
        shrink = (1.0 - backoff) * 0.5 * (upper - lower)           # each joint bound moves inward
        sh = cfg.shaping
        off = lambda v, scale: backoff * scale * v if v > 0.0 else np.inf  # noqa: E731  (0 = no bound)
        weight = p.total_mass_kg * GRAVITY_M_S2
        return cls(lower + shrink, upper - shrink, backoff * mg.link_torque_fraction * a.link_torque_max_Nm,
                   backoff * a.motor_torque_max_Nm,
                   backoff * mg.motor_speed_fraction * a.motor_speed_max_rad_s,
                   ContactModel.from_foot(p.foot, cop_fraction=backoff * mg.cop_fraction,
                                          friction_fraction=backoff * mg.friction_fraction),
                   cfg.swing.clearance_m / backoff, sh.pitch_center_rad, off(sh.pitch_max_rad, 1.0),
                   off(sh.com_z_range_m, 0.5), off(sh.normal_force_max_bw, weight),
                   sh.normal_force_min_bw * weight / backoff if sh.normal_force_min_bw > 0.0 else -np.inf)


GROUPS = ("q_rad", "tau_Nm", "tau_m_Nm", "dtheta_rad_s", "contact_r_N", "contact_l_N", "swing_z_m")
# the optional shaping constraints, each present only when its bound is on (cfg.shaping):
# trunk pitch, CoM height minus its time mean over the step, total normal force
SHAPING_GROUPS = ("pitch_rad", "com_z_m", "f_z_total_N")
CENTERED = ("com_z_m",)      # groups constrained about their time mean over the step
GROUP_ROWS = {"q_rad": 6, "tau_Nm": 6, "tau_m_Nm": 6, "dtheta_rad_s": 6, "contact_r_N": 5, "contact_l_N": 5,
              "swing_z_m": 2, "pitch_rad": 1, "com_z_m": 1, "f_z_total_N": 1}   # rows per grid point


def shaping_groups(cfg: OcpConfig) -> tuple[str, ...]:
    """The shaping groups whose bound is on in ``cfg`` (SHAPING_GROUPS order)."""
    sh = cfg.shaping
    on = {"pitch_rad": sh.pitch_max_rad > 0.0, "com_z_m": sh.com_z_range_m > 0.0,
          "f_z_total_N": sh.normal_force_max_bw > 0.0 or sh.normal_force_min_bw > 0.0}
    return tuple(g for g in SHAPING_GROUPS if on[g])


def time_mean_weights(t: np.ndarray) -> np.ndarray:
    """Trapezoid weights w with sum_i w_i v(t_i) the time mean of v over [t_0, t_-1]."""
    t = np.asarray(t, dtype=float)
    w, dt = np.zeros_like(t), np.diff(t)
    w[:-1] += 0.5 * dt
    w[1:] += 0.5 * dt
    return w / (t[-1] - t[0])


def constraint_values(out: dict, A, model=None) -> dict:
    """The constrained quantities of a step evaluation (lists of rows), keyed by GROUPS;
    ``A``: the contact rows of eq. (6) (``ContactModel.A``, NumPy or casadi). With the planar
    ``model`` (:class:`~crunner_gym.primitives.dynamics.PlanarModel`) also the SHAPING_GROUPS,
    com_z_m as the plain CoM height (the constraint subtracts its time mean)."""
    W = [[w.c[0] for w in Wf] for Wf in out["W"]]
    rows = lambda Wf: [sum(A[r, j] * Wf[j] for j in range(3)) for r in range(A.shape[0])]  # noqa: E731
    vals = {"q_rad": [v.c[0] for v in out["y"][3:]], "tau_Nm": [v.c[0] for v in out["tau"]],
            "tau_m_Nm": list(out["tau_m"]), "dtheta_rad_s": list(out["dtheta"]),
            "contact_r_N": rows(W[0]), "contact_l_N": rows(W[1]),
            "swing_z_m": [out["swing_heel_z"], out["swing_toe_z"]]}
    if model is not None:
        vals.update({"pitch_rad": [out["y"][2].c[0]], "com_z_m": [com(model, out["kin"])[1].c[0]],
                     "f_z_total_N": [W[0][1] + W[1][1]]})
    return vals


def positive_link_power(out: dict, smoothing_W: float | None = None):
    """sum_j max(q-dot_j tau_j, 0) [W] of a step evaluation; with ``smoothing_W`` the smooth
    sum_j (sqrt(P_j^2 + s^2) - s) / 2 of the cost term (equal in the time integral over a
    cyclic step, where the link powers sum to zero)."""
    P = [q.deriv(1) * tau.c[0] for q, tau in zip(out["y"][3:], out["tau"])]
    if smoothing_W is None:
        return sum(np.maximum(p, 0.0) for p in P)
    s = float(smoothing_W)
    return sum(0.5 * (np.sqrt(p * p + s * s) - s) for p in P)


def constraint_bounds(b: Bounds, cfg: OcpConfig, t: np.ndarray) -> dict:
    """(lower, upper) per group, arrays (rows, len(t)); +-inf where a row does not apply."""
    n = len(t)
    full = lambda lo, hi, r: (np.broadcast_to(np.asarray(lo, float).reshape(-1, 1), (r, n)).copy(),  # noqa: E731
                              np.broadcast_to(np.asarray(hi, float).reshape(-1, 1), (r, n)).copy())
    ssp = t < cfg.timing.ssp_s - 1e-12
    out = {"q_rad": full(b.q_lower, b.q_upper, 6), "tau_Nm": full(-b.tau_max, b.tau_max, 6),
           "tau_m_Nm": full(-b.tau_m_max, b.tau_m_max, 6),
           "dtheta_rad_s": full(-b.dtheta_max, b.dtheta_max, 6),
           "contact_r_N": full(-np.inf, b.contact.b, 5), "contact_l_N": full(-np.inf, b.contact.b, 5)}
    out["contact_l_N"][1][:, ssp] = np.inf               # the left foot is in the air in single support
    lo, hi = cfg.swing.clearance_window
    z_lo = np.where(ssp, 0.0, -np.inf)
    # the window's edges with a tolerance: on a time-scaled grid (with_ssp) a grid point at an
    # edge falls 1e-17 s to either side, and the solve grid then lacked an edge the fine grid had
    eps = 1e-9 * cfg.duration_s
    window = (t >= lo * cfg.timing.ssp_s - eps) & (t <= hi * cfg.timing.ssp_s + eps)
    z_lo[window] = b.clearance_m
    out["swing_z_m"] = (np.vstack([z_lo, z_lo]), np.full((2, n), np.inf))
    if b.pitch_max_rad < np.inf:
        out["pitch_rad"] = full(b.pitch_center_rad - b.pitch_max_rad, b.pitch_center_rad + b.pitch_max_rad, 1)
    if b.com_z_half_range_m < np.inf:
        out["com_z_m"] = full(-b.com_z_half_range_m, b.com_z_half_range_m, 1)
    if b.f_z_total_max_N < np.inf or b.f_z_total_min_N > -np.inf:
        out["f_z_total_N"] = full(b.f_z_total_min_N, b.f_z_total_max_N, 1)
    return out


# ---- the OCP ------------------------------------------------------------------------------
class WalkingOCP:
    """The walking OCP for one robot and configuration; :meth:`solve` for any step length."""

    def __init__(self, robot: RobotParams | None = None, cfg: OcpConfig | None = None):
        self.params = robot if robot is not None else load_robot()
        self.cfg = cfg if cfg is not None else load_ocp_config()
        self.robot = SeaBiped.from_params(self.params, rigid=self.cfg.actuation == "rigid")
        self.par = parameterization(self.cfg)
        T, dt = self.cfg.duration_s, self.cfg.grid.solve_dt_s
        n = T / dt
        if abs(n - round(n)) > 1e-9:
            raise ValueError(f"solve_dt_s {dt} must divide the step duration {T} s")
        self.t_solve = np.linspace(0.0, T, int(round(n)) + 1)
        self.t_check = np.linspace(0.0, T, int(round(n)) * self.cfg.grid.check_refinement + 1)
        self.true_bounds = Bounds.build(self.params, self.cfg, 1.0)
        self.groups = GROUPS + shaping_groups(self.cfg)     # every constraint group of this OCP
        self._solver = None

    # -- evaluation with NumPy --------------------------------------------------------------
    def evaluate(self, controls: np.ndarray, t: np.ndarray) -> dict:
        """The step (see :func:`crunner_gym.primitives.parameterization.walking_step`) at times ``t`` [s], NumPy."""
        return walking_step(self.robot, *self.par.jets(controls, t))

    def constrained(self, controls: np.ndarray, t: np.ndarray) -> tuple[dict, dict, dict]:
        """(step evaluation, constrained values, their true (lower, upper) bounds) at ``t`` [s],
        keyed by GROUPS and the active shaping groups (:func:`constraint_values`,
        :func:`constraint_bounds`; com_z_m about its time mean on ``t``)."""
        out = self.evaluate(controls, t)
        vals = constraint_values(out, self.true_bounds.contact.A, self.robot.model)
        vals = {g: vals[g] for g in self.groups}
        t = np.atleast_1d(np.asarray(t, dtype=float))
        for g in CENTERED:
            if g in vals and len(t) > 1:
                v = np.array(vals[g], dtype=float).reshape(len(vals[g]), -1)
                vals[g] = list(v - (v @ time_mean_weights(t))[:, None])
        return out, vals, constraint_bounds(self.true_bounds, self.cfg, t)

    def check(self, controls: np.ndarray, t: np.ndarray | None = None) -> tuple[dict, dict]:
        """Smallest slack per constraint group with the true bounds (negative = violated) and
        Gamma, on the fine grid by default."""
        t = self.t_check if t is None else t
        out, vals, bounds = self.constrained(controls, t)
        margins = {}
        for g in self.groups:
            v = np.array(vals[g], dtype=float).reshape(len(vals[g]), -1)
            lo, hi = bounds[g]
            slack = np.minimum(v - lo, hi - v)
            margins[g] = float(np.min(slack)) if np.isfinite(slack).any() else float("inf")
            if np.isnan(v).any():
                margins[g] = float("-inf")
        tau_m = np.array(out["tau_m"], dtype=float)
        cost = float(np.trapezoid(np.sum(tau_m ** 2, axis=0), t))
        a = self.params.actuators
        peaks = {"tau": float(np.max(np.abs(np.array(vals["tau_Nm"])))) / a.link_torque_max_Nm,
                 "tau_m": float(np.max(np.abs(tau_m))) / a.motor_torque_max_Nm,
                 "dtheta": float(np.max(np.abs(np.array(out["dtheta"])))) / a.motor_speed_max_rad_s}
        link_work = float(np.trapezoid(positive_link_power(out), t))
        return margins, {"cost": cost, "peaks": peaks, "link_work_J": link_work}

    # -- initial guess --------------------------------------------------------------------
    def initial_guess(self, k: float) -> np.ndarray:
        """Free parameters fitted (least squares) to a simple step: hip moving at k / T at
        constant height and pitch, swing foot on a smooth arc, alpha falling linearly."""
        g, T, ssp = self.cfg.guess, self.cfg.duration_s, self.cfg.timing.ssp_s
        t = np.linspace(0.0, T, 161)
        u = np.clip(t / ssp, 0.0, 1.0)
        smooth = u ** 4 * (35 - 84 * u + 70 * u ** 2 - 20 * u ** 3)      # zero derivatives 1..3 at 0, 1
        target = [g.hip_ahead_m + k * (t / T - 0.5), np.full_like(t, g.hip_height_m), np.full_like(t, g.pitch_rad),
                  -k + 2 * k * smooth, g.lift_m * 64 * (u * (1 - u)) ** 3, 0 * t,
                  np.clip((T - t) / (T - ssp), 0.0, 1.0)]
        return self._fit_free(t, target, k)

    def _fit_free(self, t: np.ndarray, target: list, k: float) -> np.ndarray:
        """Free parameters (least squares) whose step of length ``k`` follows ``target`` at ``t``:
        base x, z, pitch, swing x, z, pitch, alpha (alpha = 1 before the double support)."""
        E, Ea = self.par.basis_stack(t)
        n, N = self.par.spline.n_ctrl, len(t)
        A = np.zeros((7 * N, self.par.n_full))
        for ch in range(6):
            A[ch * N:(ch + 1) * N, ch * n:(ch + 1) * n] = E[:, 0, :]
        A[6 * N:, 6 * n:] = Ea[:, 0, :]
        rhs = np.concatenate(target) - A @ (k * self.par.shift + self.par.const)
        x, *_ = np.linalg.lstsq(A @ self.par.S, rhs, rcond=None)
        return x

    def time_reversed(self, controls: np.ndarray, step_length_m: float) -> np.ndarray:
        """Free parameters of the time reversal of the step ``controls`` of length k: the step of
        length -k through the same states backwards. The OCP is invariant under it (the planar
        SEA dynamics have no damping, so the same accelerations and forces recur with the
        velocities reversed; every bound, the contact rows of eq. (6), the pitch band and the
        clearance window [lo, hi] with lo + hi = 1 are symmetric in time), so the reversal of the
        optimum at k is an optimum at -k of the same cost. With t_f the forward step's time:
        single support t in [0, ssp]: base and swing foot at t_f = ssp - t; double support:
        base at t_f = T + ssp - t, x shifted by -k (the previous step's double support, whose
        stance foot is now the one at -k), swing foot at its start pose, alpha = 1 - alpha(t_f).
        Every piece is a spline on the same knots (ssp and T are multiples of the knot interval,
        the step is C^(d-1) across its cycle), so the fit is exact to rounding."""
        k, ssp, T = float(step_length_m), self.cfg.timing.ssp_s, self.cfg.duration_s
        lo, hi = self.cfg.swing.clearance_window
        if abs(lo + hi - 1.0) > 1e-12:
            raise ValueError(f"the clearance window {self.cfg.swing.clearance_window} is not symmetric in time: "
                             f"the OCP has no time-reversal symmetry")
        t = np.linspace(0.0, T, 8 * self.par.spline.n_ctrl + 1)
        single = t <= ssp
        base, _, _ = self.par.coefficients(controls, np.where(single, ssp - t, T + ssp - t))
        _, swing, _ = self.par.coefficients(controls, np.maximum(ssp - t, 0.0))
        _, _, alpha = self.par.coefficients(controls, np.where(single, ssp, T + ssp - t))
        b = base[:, 0, :].copy()
        b[0, ~single] -= k
        target = [*b, *swing[:, 0, :], np.where(single, 1.0, 1.0 - alpha[0])]
        return self._fit_free(t, target, -k)

    # -- the NLP ----------------------------------------------------------------------------
    def _build(self):

        par, t = self.par, self.t_solve
        N = len(t)
        cb, cs, caj = ca.SX.sym("cb", 5, 3), ca.SX.sym("cs", 5, 3), ca.SX.sym("ca", 3)

        # the contact rows A(b) W of the solve are affine in the backoff b (mu and the CoP range
        # scale with b), so b is an NLP parameter: A(b) = A(1) + (1 - b) (A(1/2) - A(1)) / (1/2)
        b_sym = ca.SX.sym("b")
        A1 = Bounds.build(self.params, self.cfg, 1.0).contact.A
        A_half = Bounds.build(self.params, self.cfg, 0.5).contact.A
        A = ca.DM(A1) + 2.0 * (1.0 - b_sym) * ca.DM(A_half - A1)

        groups, sh = self.groups, self.cfg.shaping

        def point(alpha: Jet | None, name: str):
            out = walking_step(self.robot, [Jet([cb[r, ch] for r in range(5)]) for ch in range(3)],
                               [Jet([cs[r, ch] for r in range(5)]) for ch in range(3)], alpha)
            vals = constraint_values(out, A, self.robot.model if len(groups) > len(GROUPS) else None)
            rows = ca.vertcat(*[v for g in groups for v in vals[g]])
            integrand = sum(v * v for v in out["tau_m"])                  # eq. (5)
            if sh.link_work_weight > 0.0:                                  # optional energy term
                integrand = integrand + sh.link_work_weight * positive_link_power(out, sh.link_work_smoothing_W)
            return ca.Function(name, [cb, cs, caj, b_sym], [rows, integrand])

        f_ssp = point(None, "ssp_point")        # single support: the closed form (alpha = 1)
        f_dsp = point(Jet([caj[r] for r in range(3)]), "dsp_point")

        x, k, b = ca.SX.sym("x", par.n_free), ca.SX.sym("k"), ca.SX.sym("backoff")
        full = ca.mtimes(ca.DM(par.S), x) + k * ca.DM(par.shift) + ca.DM(par.const)
        n = par.spline.n_ctrl
        base, swing, alpha = (ca.reshape(full[:3 * n], n, 3), ca.reshape(full[3 * n:6 * n], n, 3), full[6 * n:])
        E, Ea = par.basis_stack(t)
        CB = ca.horzcat(*[ca.mtimes(ca.DM(E[i]), base) for i in range(N)])        # 5 x 3N
        CS = ca.horzcat(*[ca.mtimes(ca.DM(E[i]), swing) for i in range(N)])
        CA = ca.horzcat(*[ca.mtimes(ca.DM(Ea[i]), alpha) for i in range(N)])      # 3 x N
        n_ssp = int(np.sum(t < self.cfg.timing.ssp_s - 1e-12))                   # t is sorted
        R1, C1 = f_ssp.map(n_ssp)(CB[:, :3 * n_ssp], CS[:, :3 * n_ssp], CA[:, :n_ssp], ca.repmat(b, 1, n_ssp))
        R2, C2 = f_dsp.map(N - n_ssp)(CB[:, 3 * n_ssp:], CS[:, 3 * n_ssp:], CA[:, n_ssp:],
                                      ca.repmat(b, 1, N - n_ssp))
        R, C2 = ca.horzcat(R1, R2), ca.horzcat(C1, C2)
        R = self._center_rows(R, t)
        lo, hi = self.solve_bounds(1.0)
        idx = np.flatnonzero((np.isfinite(lo) | np.isfinite(hi)).T.ravel())       # column-major, as vec(R)
        g = ca.vec(R)[idx.tolist()]
        w = np.full(N, t[1] - t[0])
        w[[0, -1]] *= 0.5
        f = self.cfg.cost_scale * ca.dot(ca.DM(w), C2.T)
        ip = self.cfg.ipopt
        opts = {"expand": True, "print_time": False,
                "ipopt": {"max_iter": ip.max_iter, "tol": ip.tol, "print_level": ip.print_level,
                          "max_wall_time": ip.max_wall_time_s, "sb": "yes", "mu_strategy": "adaptive",
                          "hessian_approximation": ip.hessian_approximation}}
        solver = ca.nlpsol("walking_ocp", "ipopt", {"x": x, "p": ca.vertcat(k, b), "f": f, "g": g}, opts)
        self._solver = (solver, idx)

    def _center_rows(self, R, t: np.ndarray):
        """``R`` (every constraint row x len(t), casadi) with the rows of the CENTERED groups
        replaced by themselves minus their time mean over the step."""
        centered = [g for g in CENTERED if g in self.groups]
        if not centered:
            return R
        starts = np.cumsum([0] + [GROUP_ROWS[g] for g in self.groups])
        first = {g: int(starts[i]) for i, g in enumerate(self.groups)}
        w = ca.DM(time_mean_weights(t))
        rows = [R[i, :] for i in range(R.shape[0])]
        for g in centered:
            for i in range(first[g], first[g] + GROUP_ROWS[g]):
                rows[i] = rows[i] - ca.mtimes(rows[i], w)
        return ca.vertcat(*rows)

    def solve_bounds(self, backoff: float) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of every constraint row on the solve grid, bounds scaled by ``backoff``."""
        bounds = constraint_bounds(Bounds.build(self.params, self.cfg, backoff), self.cfg, self.t_solve)
        return (np.vstack([bounds[g][0] for g in self.groups]), np.vstack([bounds[g][1] for g in self.groups]))

    def solve(self, step_length_m: float, x0: np.ndarray | None = None) -> StepSolution:
        """Solve for step length ``step_length_m`` [m] (warm start ``x0``, else the simple guess).

        k < 0 is a backward step (the swing foot moves from |k| ahead of the stance foot to
        |k| behind it; the clearance window applies to it alike, see the module docstring).
        Raises :class:`InfeasibleStepError` when the step cannot be reached or any constraint
        is violated on the fine grid by more than ``check_tol``; ValueError for a non-finite k."""
        k = float(step_length_m)
        if not np.isfinite(k):
            raise ValueError(f"step length must be a finite number [m], got {step_length_m!r}")
        reach = self._reach_violation(k)
        if reach > 0.0:
            raise InfeasibleStepError(k, {"leg_reach_m": reach}, "feet too far apart at the nominal hip height")
        if self._solver is None:
            self._build()
        solver, idx = self._solver
        x = self.initial_guess(k) if x0 is None else np.asarray(x0, dtype=float)
        if x.shape != (self.par.n_free,):
            raise ValueError(f"warm start has shape {x.shape}, expected ({self.par.n_free},)")
        mg, tol = self.cfg.margins, self.cfg.grid.check_tol
        backoff, iterations, elapsed = mg.solve_backoff, 0, 0.0
        for attempt in range(mg.backoff_retries + 1):
            lo, hi = self.solve_bounds(backoff)
            t0 = time.perf_counter()
            res = solver(x0=x, p=[k, backoff], lbg=lo.T.ravel()[idx], ubg=hi.T.ravel()[idx])
            elapsed += time.perf_counter() - t0
            stats = solver.stats()
            iterations += int(stats["iter_count"])
            x = np.array(res["x"], dtype=float).ravel()
            controls = self.par.full(x, k)
            margins, figs = self.check(controls)
            violations = {g: -m for g, m in margins.items() if not m >= -tol}
            if not stats["success"] or not violations:
                break
            backoff = 1.0 - mg.backoff_growth * (1.0 - backoff)   # violated between grid points: tighten, re-solve
        if violations or not stats["success"]:
            raise InfeasibleStepError(k, violations, f"IPOPT: {stats['return_status']}", stats["return_status"])
        return StepSolution(k, x, controls, figs["cost"], iterations, elapsed, stats["return_status"],
                            max(0.0, -min(margins.values())), margins, figs["peaks"], backoff)

    def _reach_violation(self, k: float) -> float:
        """How far [m] an ankle is beyond the leg's reach (knee at knee_min_rad) in the nominal
        start posture: hip at the guess height, between the feet k apart (+ hip_ahead_m)."""
        l1, l2 = self.robot.model.segment_lengths(0)
        reach = np.sqrt(l1 ** 2 + l2 ** 2 + 2 * l1 * l2 * np.cos(self.cfg.knee_min_rad))
        g = self.cfg.guess
        dz = g.hip_height_m + self.robot.model.soles[0][1][1]          # hip above the ankle axes
        dx = max(abs(g.hip_ahead_m - 0.5 * k), abs(g.hip_ahead_m + 0.5 * k))
        return max(0.0, float(np.hypot(dx, dz)) - reach)
