"""MPC step planner of the paper's sec. V, eq. (15)-(16), run at each touchdown.

Model. A point mass m (the robot's total mass) at the CoM, its height z kept
constant over the plan (the current CoM height), its horizontal motion x(t) a
clamped B-spline whose first two control points are fixed by the current CoM
position and velocity; the rest (``n_free_params``, paper: 20) are free.

Contacts. The plan starts at a touchdown: a double-support phase (DSP) on the
old stance foot p_0 and the foot p_1 that just landed, then single support
(SSP) on p_1 while p_0 swings to p_2, DSP on (p_1, p_2), and so on; the timing
is fixed (paper: SSP 0.6 s, DSP 0.2 s), or given per planner as a
:class:`StepTiming`: the DSP in progress d_0, the SSP / DSP of the next step and those of the
later steps (the same, or their own: T' = ssp' + dsp'), so p_1 loads over [0, d_0], p_2 touches
down at d_0 + ssp and p_j (j >= 3) at d_0 + ssp + dsp + ssp' + (j - 3) T'. Every foothold that touches down within
the horizon beyond p_1 is a decision variable, relative to p_1; each step
|p_j - p_j-1| is at most ``step_length_max_m``. The step task of the next step
is k = p_2 - p_1.

Wrenches, eq. (16). The contacts must supply the point mass's wrench
m (g + x'') about the CoM; at a foot point p (on the floor, z = 0) that is
W(p) = [m x'', m g, m z x'' - m g (x - p)] (moment about +y, the convention of
:mod:`crunner_gym.control.contact`). In DSP the redundancy is resolved as in
eq. (9) by a blending weight: the load moves linearly from the trailing to the
leading foot over the DSP (alpha_j(t), summing to one), and foot j carries
W_j = alpha_j W(p_alpha), p_alpha = sum_j alpha_j p_j, its moment taken about
its own point (the wrenches then sum to the required one exactly). Each W_j
must satisfy eq. (6) through :class:`~crunner_gym.control.contact.ContactModel`
with the planning margins (paper: 60 % of the CoP range) at every grid time
(paper: every 0.1 s) and at the spline's interior knots, where x'' kinks (on
the grid alone a plan left the CoP window by up to 6 cm between grid points;
with the knots, by about 1 mm on a 10x finer grid). All feet in contact then
share one CoP offset from their foot point, x - p_alpha - z x''/g: a window
sliding from foot to foot.

Cost, eq. (15), read with squared errors (the printed linear terms would be
unbounded) and its last term as the integral of the squared CoM acceleration:
a0 (x_hat - x(t_p))^2 + a1 (v_hat - x'(t_p))^2 + a2 int x''^2 dt (the integral
exact, by Gauss quadrature: sampled on the grid, the spline could wiggle
unpenalized between samples), with x_hat = x(0) + v_hat t_p, v_hat the target
walking speed; plus a small ``step_regularization`` (k_j - v_hat T_step)^2 per
future step, so that the footholds, which the cost touches only through the
constraints, are unique.

With z constant and the blending fixed, W is affine in the decision variables
and the problem is a strictly convex QP, solved exactly by DAQP (a dense
active-set solver), warm-started from a previous plan's solution. No
approximation of eq. (15)-(16) is made by this choice.

Use::

    planner = FootstepMpc(load_planner_config(), robot.total_mass_kg, robot.foot)
    plan = planner.plan(com_x_m, com_vx_mps, com_z_m, stance_x_m, touchdown_x_m,
                        target_speed_mps, warm_start=previous_plan)
    plan.success, plan.step_length_m, plan.footholds_m, plan.com_x(t)
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import daqp
import numpy as np

from crunner_gym.config import CONFIG_DIR, load, nonnegative, positive
from crunner_gym.control.contact import ContactMargins
from crunner_gym.robot.params import GRAVITY_M_S2, Foot
from crunner_gym.primitives.splines import UniformBSpline

DEFAULT_PLANNER_YAML = CONFIG_DIR / "planner.yaml"
_INF = 1e30                 # DAQP's "no bound"
_DAQP_OPTIMAL = 1
_FEASIBILITY_TOL = 1e-6     # [N, N m] constraint check after the solve


@dataclass(frozen=True)
class PlannerWeights:
    """Weights of eq. (15) (squared errors) and of the foothold regularization."""

    a0: float = nonnegative()                   # [1/m^2] terminal position
    a1: float = nonnegative()                   # [s^2/m^2] terminal velocity
    a2: float = positive()                      # [s^3/m^2] integral of x''^2
    step_regularization: float = positive()     # [1/m^2]


@dataclass(frozen=True)
class TimingConfig:
    """The timing-adapting planner (``mpc-timing``, :class:`crunner_gym.planning.planners.TimingMpcPlanner`)."""

    candidates_ssp_s: tuple[float, ...]         # single supports tried for the next step (within the library's)
    timing_weight: float = nonnegative()        # [1] cost per ((T - T_nominal) / T_nominal)^2, relative to eq. (15)'s
    landing_max_m: float = positive()           # eq. (17) bound, inside the feasible k range of the step
    recovery_cop_fraction: float = positive()   # (0, 1]: the CoP share of the QP again when none is feasible
    first_dsp_hull: bool                        # the CoP of the DSP in progress anywhere between both feet

    def __post_init__(self) -> None:
        if not self.candidates_ssp_s or not all(c > 0.0 for c in self.candidates_ssp_s):
            raise ValueError(f"candidates_ssp_s must be positive durations, got {self.candidates_ssp_s}")
        if self.recovery_cop_fraction > 1.0:
            raise ValueError(f"recovery_cop_fraction must be in (0, 1], got {self.recovery_cop_fraction}")


@dataclass(frozen=True)
class PlannerConfig:
    horizon_s: float = positive()           # t_p
    grid_dt_s: float = positive()           # cost and constraint grid
    n_free_params: int = positive()         # free B-spline control points of x(t)
    spline_degree: int = positive()
    ssp_s: float = positive()
    dsp_s: float = positive()
    step_length_max_m: float = positive()
    contact: ContactMargins             # eq. (6) at the planning level (paper: 60 % of the CoP range)
    weights: PlannerWeights
    timing: TimingConfig

    def __post_init__(self) -> None:
        n = self.horizon_s / self.grid_dt_s
        if abs(n - round(n)) > 1e-9:
            raise ValueError(f"horizon_s ({self.horizon_s}) must be a multiple of grid_dt_s ({self.grid_dt_s})")
        if not 2 <= self.spline_degree <= 5:
            raise ValueError(f"spline_degree must be in 2..5, got {self.spline_degree}")
        if self.n_free_params + 2 <= self.spline_degree:
            raise ValueError(f"n_free_params must be >= spline_degree - 1, got {self.n_free_params}")
        if self.ssp_s + self.dsp_s >= self.horizon_s:
            raise ValueError("the horizon must cover more than one step (ssp_s + dsp_s < horizon_s)")

    @property
    def step_time_s(self) -> float:
        return self.ssp_s + self.dsp_s


def load_planner_config(path: str | Path = DEFAULT_PLANNER_YAML) -> PlannerConfig:
    """Load and validate ``configs/planner.yaml`` (or ``path``)."""
    return load(PlannerConfig, path, "planner")


@dataclass(frozen=True)
class StepTiming:
    """The contact timing of one plan [s]: the double support in progress at the touchdown
    ``first_dsp_s``, then the next step of single support ``ssp_s`` and double support ``dsp_s``,
    then the later steps of ``later_ssp_s`` / ``later_dsp_s`` (not given: the same as the next;
    filled in at construction)."""

    first_dsp_s: float
    ssp_s: float
    dsp_s: float
    later_ssp_s: float | None = None
    later_dsp_s: float | None = None

    def __post_init__(self) -> None:
        if (self.later_ssp_s is None) != (self.later_dsp_s is None):
            raise ValueError(f"later_ssp_s and later_dsp_s go together, got {self}")
        if self.later_ssp_s is None:
            object.__setattr__(self, "later_ssp_s", self.ssp_s)
            object.__setattr__(self, "later_dsp_s", self.dsp_s)
        values = (self.first_dsp_s, self.ssp_s, self.dsp_s, self.later_ssp_s, self.later_dsp_s)
        if not all(np.isfinite(v) and v > 0.0 for v in values):
            raise ValueError(f"step timing must be positive durations, got {self}")

    @property
    def step_time_s(self) -> float:
        """The next step's duration (its single and double support) [s]."""
        return self.ssp_s + self.dsp_s

    @property
    def later_step_time_s(self) -> float:
        """A later step's duration [s]."""
        return self.later_ssp_s + self.later_dsp_s

    def touchdowns_s(self, horizon_s: float) -> np.ndarray:
        """The touchdown times [s] from this touchdown of the contacts j = 2, 3, ... up to the
        first at or beyond ``horizon_s`` (included): t_2 = first_dsp + ssp, t_3 = t_2 + dsp +
        later_ssp, then later steps apart."""
        out = [self.first_dsp_s + self.ssp_s]
        step = self.dsp_s + self.later_ssp_s
        while out[-1] < horizon_s - 1e-9:
            out.append(out[-1] + step)
            step = self.later_step_time_s
        return np.array(out)

    @classmethod
    def of(cls, config: PlannerConfig) -> "StepTiming":
        """The configuration's fixed timing."""
        return cls(config.dsp_s, config.ssp_s, config.dsp_s)


@dataclass(frozen=True)
class StepPlan:
    """Result of :meth:`FootstepMpc.plan`. Positions are absolute x [m] on the floor."""

    success: bool                 # False: the fallback (nominal step, no CoM trajectory)
    step_length_m: float          # the next step task k = p_2 - p_1
    footholds_m: np.ndarray       # [p_0 (old stance), p_1 (touchdown), p_2, ...]
    com_height_m: float           # z, constant over the plan
    com_ctrl_m: np.ndarray | None  # control points of x(t); None for the fallback
    spline: UniformBSpline
    solve_time_s: float           # wall time of the whole plan() call
    status: str
    decision: np.ndarray | None   # QP solution (relative to p_1), for warm starts
    cost: float = float("inf")    # eq. (15) (with the regularization) at the solution; inf for the fallback

    def com_x(self, t, nu: int = 0) -> np.ndarray:
        """d^nu x / dt^nu of the planned CoM at times ``t`` [s] from the touchdown."""
        if self.com_ctrl_m is None:
            raise ValueError("a fallback plan has no CoM trajectory")
        return self.spline.basis(t, nu) @ self.com_ctrl_m


class FootstepMpc:
    """The QP form of eq. (15)-(16) for a fixed timing (the configuration's, or ``timing``);
    :meth:`plan` at each touchdown.

    ``first_dsp_hull``: during the double support in progress (both footholds known) the CoP
    may lie anywhere between the rear foot's heel and the front foot's toe (the support
    polygon, each bound shrunk by the planning margins) instead of the window sliding with the
    fixed load ramp; a state far from the ramp's (a pushed CoM over the landed foot, or behind
    the old one) then stays feasible, as it is for the robot, whose balancer shares the load
    freely."""

    def __init__(self, config: PlannerConfig, mass_kg: float, foot: Foot, timing: StepTiming | None = None,
                 first_dsp_hull: bool = False):
        if not (np.isfinite(mass_kg) and mass_kg > 0.0):
            raise ValueError(f"mass_kg must be finite and > 0, got {mass_kg}")
        self.config, self.mass_kg = config, float(mass_kg)
        self.timing = tm = StepTiming.of(config) if timing is None else timing
        self.first_dsp_hull = bool(first_dsp_hull)
        if tm.first_dsp_s + tm.ssp_s >= config.horizon_s:
            raise ValueError("the horizon must cover more than the first step (first_dsp_s + ssp_s < horizon_s)")
        c = config
        self.contact = c.contact.model(foot)
        self.spline = UniformBSpline(0.0, c.horizon_s, c.n_free_params + 2 - c.spline_degree, c.spline_degree)
        n_grid = int(round(c.horizon_s / c.grid_dt_s))
        self.t_grid = np.linspace(0.0, c.horizon_s, n_grid + 1)
        # contact 1 touched down at 0, contacts j >= 2 touch down at tm.touchdowns_s: those landing
        # within the horizon are planned; the next one's time closes the last interval
        later = tm.touchdowns_s(c.horizon_s)
        self.n_contacts = 2 + len(later) - 1
        self.n_future = self.n_contacts - 2
        self._touchdown_s = np.concatenate([[-tm.later_step_time_s, 0.0], later[:-1]])
        self._interval_s = np.diff(np.concatenate([self._touchdown_s, later[-1:]]))   # contact 0 unloads from 0
        self._loading_s = np.array([tm.dsp_s, tm.first_dsp_s, tm.dsp_s] + [tm.later_dsp_s] * (self.n_contacts - 3))[
            :self.n_contacts]                                  # the ramp onto each contact: its DSP
        # the nominal length of each future step (the step regularization's target): speed times its duration
        self._step_times_s = np.array([tm.step_time_s] + [tm.later_step_time_s] * (self.n_future - 1))[:self.n_future]
        self.n_vars = c.n_free_params + self.n_future
        start = self.spline.basis(0.0, 0)[0], self.spline.basis(0.0, 1)[0]
        if np.any(start[0][1:] != 0.0) or np.any(start[1][2:] != 0.0):
            raise RuntimeError("clamped spline expected: x(0), x'(0) depend on the first two control points only")
        self._start = np.array([start[0][:2], start[1][:2]])       # [x(0), x'(0)] = _start @ ctrl[:2]
        # decision variables v: the free control points, then the future footholds (relative to p_1);
        # control points = S v + s(x(0), x'(0)), footholds = P v + p(p_0)
        n_free = c.n_free_params
        self._S = np.zeros((self.spline.n_ctrl, self.n_vars))
        self._S[2:, :n_free] = np.eye(n_free)
        self._P = np.zeros((self.n_contacts, self.n_vars))
        self._P[2:, n_free:] = np.eye(self.n_future)
        self._steps = (self._P[1:] - self._P[:-1])[1:]              # future steps p_j - p_j-1 (j >= 2)

        # cost, eq. (15): sum_i w_i (G_i v - r_i)^2, G and w fixed, r from the state
        B_end = [self.spline.basis(c.horizon_s, nu)[0] for nu in range(2)]
        # the acceleration integral exactly: Gauss-Legendre on each knot interval (x'' has degree d - 2)
        nodes, w_nodes = np.polynomial.legendre.leggauss(c.spline_degree)
        knots = np.unique(self.spline.knots)
        half = 0.5 * np.diff(knots)
        t_quad = ((knots[:-1] + half)[:, None] + half[:, None] * nodes[None, :]).ravel()
        B_quad = self.spline.basis(t_quad, 2)
        w = c.weights
        self._B_cost = np.vstack([B_end[0], B_end[1], B_quad])      # x(t_p), x'(t_p), x'' at the nodes
        G = np.vstack([self._B_cost @ self._S, self._steps])
        weights = np.concatenate([[w.a0, w.a1], w.a2 * (half[:, None] * w_nodes[None, :]).ravel(),
                                  np.full(self.n_future, w.step_regularization)])
        self._GW = 2.0 * G.T * weights
        self._H = self._GW @ G
        self._G, self._weights = G, weights

        # eq. (6) on the grid and at the interior knots, where x'' has its kinks: between these
        # points the CoP moves with the CoM's smooth curvature only (checked on a 10x grid)
        self.t_constraints = np.unique(np.concatenate([self.t_grid, knots]))
        self._B_con = [self.spline.basis(self.t_constraints, nu) for nu in (0, 2)]   # x, x''
        self._alpha = self.load_weights(self.t_constraints)
        # W(p_alpha) = L(z) [x, x'', p_alpha] + w_g, L(z) = L0 + z L1 (eq. (16), see _wrench_coefficients);
        # the rows A W of eq. (6) as R(z) v + r: R = R0 + z R1
        X = np.stack([self._B_con[0] @ self._S, self._B_con[1] @ self._S, self._alpha @ self._P])
        L0, _ = self._wrench_coefficients(0.0)
        L1 = self._wrench_coefficients(1.0)[0] - L0
        A6 = self.contact.A
        self._R0, self._R1 = (np.einsum("ri,ij,jkn->krn", A6, L, X) for L in (L0, L1))
        # the normal-force rows are constant, f_z = alpha_j m g >= 0 = f_min (the planning contact
        # model has no minimum load): dropped
        self._varies = ~np.all((self._R0 == 0.0) & (self._R1 == 0.0), axis=2)
        # each foot j in contact carries alpha_j W: A W <= b / alpha_j; the feet's rows differ
        # only there (b = 0 but for f_min), so the tightest one stands for all
        active = self._alpha > 1e-12
        ratio = np.divide(self.contact.b[None, :, None], self._alpha[:, None, :],
                          out=np.full(active.shape[:1] + (5,) + active.shape[1:], np.inf), where=active[:, None, :])
        self._b_tight = ratio.min(axis=2)                           # (n_times, 5)
        self._in_first_dsp = self.t_constraints < tm.first_dsp_s
        # how a foothold p moves each row of eq. (6): A L[:, 2] (rows 3, 4: the CoP's upper, lower bound)
        self._p_rows = self.contact.A @ self._wrench_coefficients(0.0)[0][:, 2]

    # ---- model ----------------------------------------------------------------------------
    def load_weights(self, t) -> np.ndarray:
        """alpha_j(t) of each contact j (shape (len(t), n_contacts)), eq. (9)-like blending:
        the load ramps linearly onto a foot over the DSP after its touchdown and off it over
        the next DSP; the weights sum to one."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        touchdown, interval, loading = self._touchdown_s, self._interval_s, self._loading_s
        ramp = lambda s: np.clip(s, 0.0, 1.0)  # noqa: E731
        on = ramp((t[:, None] - touchdown[None, :]) / loading[None, :])
        off = ramp((t[:, None] - touchdown[None, :] - interval[None, :]) / np.roll(loading, -1)[None, :])
        return on - off

    def _wrench_coefficients(self, z: float) -> tuple[np.ndarray, np.ndarray]:
        """W(p_alpha) = L [x, x'', p_alpha] + w (eq. (16) for the point mass at height z):
        f_x = m x'', f_z = m g, tau_y = m z x'' - m g (x - p_alpha)."""
        m, g = self.mass_kg, GRAVITY_M_S2
        L = np.array([[0.0, m, 0.0], [0.0, 0.0, 0.0], [-m * g, m * z, m * g]])
        return L, np.array([0.0, m * g, 0.0])

    # ---- the QP ---------------------------------------------------------------------------
    def qp_matrices(self, x0, v0, z, p0, speed, next_step_bounds_m=None, later_step_bounds_m=None):
        """H, f, A, b of min 1/2 v'Hv + f'v s.t. A v <= b (coordinates relative to p_1), and the
        offsets s (control points), p (footholds)."""
        c = self.config
        s = np.zeros(self.spline.n_ctrl)
        s[:2] = np.linalg.solve(self._start, [x0, v0])
        p = np.zeros(self.n_contacts)
        p[0] = p0
        fixed_steps = (p[1:] - p[:-1])[1:]
        k_nominal = speed * self._step_times_s
        r = np.concatenate([[x0 + speed * c.horizon_s, speed], np.zeros(len(self._B_cost) - 2)]) - self._B_cost @ s
        f = -self._GW @ np.concatenate([r, k_nominal - fixed_steps])
        L, w_g = self._wrench_coefficients(z)
        W0 = np.stack([self._B_con[0] @ s, self._B_con[1] @ s, self._alpha @ p], axis=1) @ L.T + w_g
        bound = self._b_tight - W0 @ self.contact.A.T
        if self.first_dsp_hull:        # the support polygon: the upper CoP bound from the front foot, the lower from the rear
            first = self._in_first_dsp
            p_alpha = self._alpha[first] @ p
            for row, p_sel in ((3, max(p0, 0.0)), (4, min(p0, 0.0))):
                bound[first, row] -= (p_sel - p_alpha) * self._p_rows[row]
        A = (self._R0 + z * self._R1)[self._varies]
        A = np.vstack([A, self._steps, -self._steps])               # maximum step length
        upper, lower = c.step_length_max_m - fixed_steps, c.step_length_max_m + fixed_steps
        for rows, bounds in ((slice(0, 1), next_step_bounds_m), (slice(1, None), later_step_bounds_m)):
            if bounds is not None:                  # the next step p_2 - p_1 / the later ones within [lo, hi]
                lo, hi = bounds
                upper[rows] = np.minimum(upper[rows], hi - fixed_steps[rows])
                lower[rows] = np.minimum(lower[rows], fixed_steps[rows] - lo)
        b = np.concatenate([bound[self._varies], upper, lower])
        return self._H, f, A, b, s, p, r, fixed_steps, k_nominal

    def plan(self, com_x_m: float, com_vx_mps: float, com_z_m: float, stance_x_m: float,
             touchdown_x_m: float, target_speed_mps: float, warm_start: StepPlan | None = None,
             next_step_bounds_m: tuple[float, float] | None = None,
             later_step_bounds_m: tuple[float, float] | None = None) -> StepPlan:
        """Plan from a touchdown: CoM state (x [m], x' [m/s], height z [m]), the old stance
        foot p_0 and the landed foot p_1 (sole points below the ankles, x [m]), the target
        walking speed [m/s]; ``next_step_bounds_m``: the next step k within [lo, hi] [m] (the
        primitives' feasible range at this timing; default only the maximum step length),
        ``later_step_bounds_m`` the same for every later step.
        Returns a :class:`StepPlan`; on failure the fallback (the nominal step v_hat T_step,
        clipped to the maximum) with ``success = False``."""
        t_start = time.perf_counter()
        values = dict(com_x_m=com_x_m, com_vx_mps=com_vx_mps, com_z_m=com_z_m, stance_x_m=stance_x_m,
                      touchdown_x_m=touchdown_x_m, target_speed_mps=target_speed_mps)
        for name, v in values.items():
            if not np.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v}")
        if com_z_m <= 0.0:
            raise ValueError(f"com_z_m must be > 0 (CoM above the floor), got {com_z_m}")
        origin = float(touchdown_x_m)
        H, f, A, bu, s, p, r, fixed_steps, k_nominal = self.qp_matrices(com_x_m - origin, com_vx_mps, com_z_m,
                                                                 stance_x_m - origin, target_speed_mps,
                                                                 next_step_bounds_m, later_step_bounds_m)
        kwargs = {}
        if warm_start is not None and warm_start.decision is not None:
            kwargs["primal_start"] = np.asarray(warm_start.decision, dtype=float)
        v, _, flag, _ = daqp.solve(H, f, A, bu, np.full_like(bu, -_INF), np.zeros(len(bu), dtype=np.int32), **kwargs)
        if flag != _DAQP_OPTIMAL:
            status = f"QP not solved (DAQP exit flag {flag}: infeasible from this state)"
        elif np.max(A @ v - bu) > _FEASIBILITY_TOL:
            status = f"QP solution violates its constraints by {np.max(A @ v - bu):.3g}"
        else:
            footholds = self._P @ v + p + origin
            residual = self._G @ v - np.concatenate([r, k_nominal - fixed_steps])
            return StepPlan(True, float(footholds[2] - footholds[1]), footholds, float(com_z_m),
                            self._S @ v + s + origin, self.spline, time.perf_counter() - t_start, "optimal", v,
                            float(self._weights @ residual ** 2))
        c = self.config
        k = float(np.clip(target_speed_mps * self.timing.step_time_s, -c.step_length_max_m, c.step_length_max_m))
        footholds = np.concatenate([[stance_x_m], touchdown_x_m + k * np.arange(self.n_contacts - 1)])
        return StepPlan(False, k, footholds, float(com_z_m), None, self.spline,
                        time.perf_counter() - t_start, status, None)

    # ---- evaluation -------------------------------------------------------------------------
    def contact_wrenches(self, plan: StepPlan, t) -> np.ndarray:
        """W_j(t) = alpha_j(t) W(p_alpha(t)) of every contact (shape (len(t), n_contacts, 3)),
        eq. (16) with the blending, for a successful plan; zero for a foot not in contact."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        alpha = self.load_weights(t)
        L, w0 = self._wrench_coefficients(plan.com_height_m)
        W = np.stack([plan.com_x(t), plan.com_x(t, 2), alpha @ plan.footholds_m], axis=1) @ L.T + w0
        return alpha[:, :, None] * W[:, None, :]
