"""A cheap correction of a learned primitive: Gauss-Newton SQP steps of the walking OCP from the
prediction (paper sec. IV; the OCP of eq. (5)-(7), :class:`optimization.ocp.WalkingOCP`).

A generator's prediction x(k, ssp) is a cyclic, impact-invariant step by construction
(:mod:`learning.dataset`); what it can miss is the optimality of eq. (5) and the inequality
constraints, at the feasibility frontier the contact rows of eq. (6) where a foot unloads. The
correction takes a few steps of sequential quadratic programming on the OCP itself, in NumPy,
with no IPOPT solver to build (60 - 110 s and 4 GB per duration on this machine):

    min_dx  sum_t w_t |tau_m(t) + J_tau(t) dx|^2 + rho |dx / sigma|^2
    s.t.    r(t) + J_r(t) dx <= min(0, max(r(t), -margin))   for every row with r(t) > -near

tau_m: the motor torques of the cost eq. (5) (Gauss-Newton: the Hessian of their squares'
integral is J_tau^T W J_tau, w_t the trapezoid weights); r: each constraint row's excess over its
true bound in the row's own unit (:func:`learning.evaluation.row_excess`, linear in the contact
wrench for eq. (6)) over its scale at the current step (:func:`~learning.evaluation.row_scales`,
the held-out metric's "relative to its limit"), so r > 0 is a violation. The rows are taken on
``grid_refinement`` times the OCP's solve grid and at every time of the fine check grid where
some row is within ``near`` of its bound (between the solve grid's points, where a lightly
loaded foot's CoP row moves fast). Violated rows are driven to their bound as soft constraints
(the linearization may not reach it), the others kept within the solve's own margin
(1 - ``solve_backoff``) or no worse. J by forward differences, every perturbed step evaluated
in one vectorized call; ``rho`` keeps the step short in units of ``sigma`` (each parameter's
spread over the library). A step is taken in full or halved (``halvings`` times at most) until
the OCP's fine-grid check (the held-out metric itself) shows a smaller worst violation, or a
lower cost without a worst violation above the margin; else the correction stops. The quadratic
programs are solved by daqp (dense, active set).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import daqp
import numpy as np

from crunner_gym.primitives.jet import Jet
from crunner_gym.primitives.parameterization import walking_step
from learning.dataset import PrimitiveDataset
from learning.evaluation import relative_excess, row_excess, row_scales, score
from optimization.ocp import CENTERED, WalkingOCP, constraint_bounds, constraint_values, time_mean_weights

SOFT = 8            # daqp's sense flag of a soft constraint
FD_STEP = 1e-6        # forward-difference step on each free parameter (m, rad, alpha: all of order 0.01 - 1)


@dataclass(frozen=True)
class Correction:
    """The settings of :func:`correct` (module docstring): SQP iterations, the rows kept in each
    quadratic program (excess above ``-near``), the proximal weight ``rho`` (relative to the
    cost's Gauss-Newton curvature), the solve grid's refinement and the step halvings of the
    backtracking. ``rho`` is the share of the curvature's mean added along every parameter: a
    direction whose own curvature lies below it moves by only a fraction of its Gauss-Newton
    step per iteration, so a large ``rho`` slows the correction where the optimum lies along
    weakly curved directions; the backtracking, not ``rho``, keeps the steps safe."""

    iterations: int = 6
    near: float = 0.3
    rho: float = 1e-6
    grid_refinement: int = 2
    halvings: int = 3


@dataclass
class Corrected:
    """One corrected primitive: its free parameters, the SQP iterations taken and the wall time [s]."""

    x: np.ndarray
    iterations: int
    time_s: float


def _evaluate_many(ocp: WalkingOCP, X: np.ndarray, k: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Motor torques (n, 6, len(t)) [N m], every constraint row's excess over its bound in its
    own unit (:func:`~learning.evaluation.row_excess`) and the rows' scales
    (:func:`~learning.evaluation.row_scales`), both (n, rows, len(t)), of the steps of length
    ``k`` [m] with free parameters ``X`` (n, p), in one evaluation of
    :func:`~crunner_gym.primitives.parameterization.walking_step` over the n steps' times side by side."""
    n, N = len(X), len(t)
    coeffs = [ocp.par.coefficients(ocp.par.full(x, k), t) for x in X]
    bc, sc, ac = (np.concatenate([c[i] for c in coeffs], axis=-1) for i in range(3))
    out = walking_step(ocp.robot, [Jet(list(bc[ch])) for ch in range(3)], [Jet(list(sc[ch])) for ch in range(3)],
                       Jet(list(ac)))
    vals = constraint_values(out, ocp.true_bounds.contact.A, ocp.robot.model)
    vals = {g: np.array(vals[g], dtype=float).reshape(len(vals[g]), -1) for g in ocp.groups}
    for g in CENTERED:          # about each step's own time mean
        if g in vals:
            v = vals[g].reshape(-1, n, N)
            vals[g] = (v - (v @ time_mean_weights(t))[..., None]).reshape(-1, n * N)
    bounds = {g: tuple(np.tile(b, n) for b in lo_hi)
              for g, lo_hi in constraint_bounds(ocp.true_bounds, ocp.cfg, t).items() if g in ocp.groups}
    stack = lambda rows: np.concatenate([rows[g] for g in ocp.groups]).reshape(-1, n, N).transpose(1, 0, 2)  # noqa: E731
    return (np.array(out["tau_m"], float).reshape(6, n, N).transpose(1, 0, 2), stack(row_excess(ocp, vals, bounds)),
            stack(row_scales(ocp, out, vals, bounds)))


def correct(ocp: WalkingOCP, k: float, x0: np.ndarray, sigma: np.ndarray,
            settings: Correction = Correction()) -> Corrected:
    """The prediction ``x0`` (free parameters) of a step of length ``k`` [m] corrected by the
    module docstring's SQP iterations on ``ocp`` (the OCP of its duration); ``sigma`` (p,) the
    parameters' spread. An iteration whose quadratic program is infeasible ends the correction."""
    t0 = time.perf_counter()
    grid = np.linspace(0.0, ocp.cfg.duration_s, (len(ocp.t_solve) - 1) * settings.grid_refinement + 1)
    margin = 1.0 - ocp.cfg.margins.solve_backoff
    x, p = np.asarray(x0, float).copy(), len(x0)
    D = 1.0 / np.square(np.where(sigma > 1e-12, sigma, 1.0))
    done, merit = 0, _merit(ocp, x, k)
    for _ in range(settings.iterations):
        t = np.union1d(grid, ocp.t_check[merit[2] > -settings.near])     # and where a row nears its bound
        w = np.sqrt(0.5 * np.diff(t, prepend=t[0]) + 0.5 * np.diff(t, append=t[-1]))   # trapezoid weights, rooted
        tau, excess, scale = _evaluate_many(ocp, x + np.vstack([np.zeros(p), FD_STEP * np.eye(p)]), k, t)
        e = (tau[0] * w).ravel()                                      # sqrt(w_t) tau_m(t): its square is the cost
        J_e = ((tau[1:] - tau[0]) * w).reshape(p, -1).T / FD_STEP
        with np.errstate(invalid="ignore"):      # the rows in their own units (linear in the wrench), at today's scale
            r = (excess / scale[0]).reshape(p + 1, -1)
        rows = np.flatnonzero(np.isfinite(r[0]) & (r[0] > -settings.near))
        J_r = (r[1:, rows] - r[0, rows]).T / FD_STEP
        norm = np.linalg.norm(J_r, axis=1)
        movable = norm > 1e-9      # rows pinned by the parameterization (a foot at lift-off) stay
        rows, J_r, norm = rows[movable], J_r[movable], norm[movable]
        r0, A = r[0, rows], np.ascontiguousarray(J_r / norm[:, None])
        H = J_e.T @ J_e
        G = np.ascontiguousarray(2.0 * (H + settings.rho * np.trace(H) / np.sum(D) * np.diag(D)))
        # violated rows to their bound as soft constraints (a row the linearization cannot bring
        # there would make the program infeasible), every other row kept within the margin or no worse
        target = np.where(r0 > 0.0, 0.0, np.clip(r0, -margin, 0.0))
        sense = np.where(r0 > 0.0, SOFT, 0).astype(np.intc)
        # in units of the curvature's mean (trace(H) / p): daqp weighs a soft row's slack against the
        # objective at a fixed rate, so at the cost's own scale (N^2 m^2 s) it would trade a violated
        # row for a little cost instead of driving it to its bound
        unit = p / np.trace(H)
        dx, _, flag, _ = daqp.solve(unit * G, unit * 2.0 * J_e.T @ e, A, (target - r0) / norm,
                                    np.full(len(r0), -1e30), sense)
        if flag < 1:          # the linearized constraints admit no step
            break
        for _ in range(settings.halvings + 1):      # backtracking on the fine grid's own check
            trial = _merit(ocp, x + dx, k)
            if trial[0] <= max(merit[0], margin) and (trial[0] < merit[0] or trial[1] < merit[1]):
                break
            dx = 0.5 * dx
        else:
            break
        x, merit, done = x + dx, trial, done + 1
    return Corrected(x, done, time.perf_counter() - t0)


def _merit(ocp: WalkingOCP, x: np.ndarray, k: float) -> tuple[float, float, np.ndarray]:
    """(worst violation relative to its limit, cost of eq. (5), the worst row's relative excess
    at each time) of the step on the OCP's fine grid."""
    controls = ocp.par.full(x, k)
    out, vals, bounds = ocp.constrained(controls, ocp.t_check)
    excess = np.vstack(list(relative_excess(ocp, out, vals, bounds).values()))
    with np.errstate(invalid="ignore"):
        worst = np.max(np.where(np.isnan(excess), np.inf, excess), axis=0)
    return max(0.0, float(np.max(worst))), ocp.check(controls)[1]["cost"], worst


def evaluate_corrected(generator, data: PrimitiveDataset, heldout: dict, settings=None) -> dict:
    """:func:`~learning.evaluation.score` of the generator's predictions corrected by
    :func:`correct` (``settings``: a :class:`Correction`,
    default its defaults), with the time per new primitive (prediction and correction) [ms]:
    median and worst, and the SQP iterations taken per target."""
    settings = settings or Correction()
    sigma = data.x.std(axis=0)
    ocps, X, times, iterations = {}, [], [], []
    for k, s in zip(heldout["step_length_m"], heldout["ssp_s"]):
        if float(s) not in ocps:           # one OCP per duration (built once)
            ocps[float(s)] = data.ocp(float(s))
        ocp = ocps[float(s)]
        t0 = time.perf_counter()
        fixed = correct(ocp, float(k), generator.predict(float(k), data.ssp_or_none(float(s))), sigma, settings)
        times.append(time.perf_counter() - t0)
        X.append(fixed.x)
        iterations.append(fixed.iterations)
    return {**score(np.array(X), data, heldout), "time_per_primitive_ms": 1e3 * float(np.median(times)),
            "time_per_primitive_ms_max": 1e3 * float(np.max(times)), "iterations": iterations,
            "correction": dataclasses.asdict(settings)}
