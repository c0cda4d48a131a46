"""Held-out evaluation of the learned primitive generators (paper sec. IV, ref. [4]).

Held-out set: the midpoints between neighbouring library step lengths (and, for a
library of fewer than 21 entries, quarter points in its widest intervals, so that
there are at least 20: :func:`heldout_step_lengths`), which no generator sees in training. Each is re-optimized with the walking OCP
(:class:`optimization.ocp.WalkingOCP`), warm-started from either library
neighbour; the feasible solution of lower cost is the reference optimum. The
optima are cached in ``learning/data/heldout.npz`` together with the
fingerprint of the library they belong to (:mod:`learning.dataset`). Where the
OCP had to re-solve with a wider margin (its ``backoff`` retries; the cache
keeps the backoff of each optimum), the reference is conservative and a
prediction that satisfies the true bounds can cost less than it: a negative
cost increase.

Metrics, per model, over the held-out step lengths (the OCP's fine check grid,
``check_refinement`` times the solve grid):

* ``param_rmse``: RMS of x_pred - x_opt over all free parameters (mixed units:
  spline control points in m and rad, alpha dimensionless);
* ``joint_rmse_rad``: RMS of q_pred(t) - q_opt(t) over the six joints;
* ``cost_increase_pct``: worst 100 (Gamma_pred / Gamma_opt - 1), Gamma of
  eq. (5) as :meth:`WalkingOCP.check` evaluates it;
* ``max_violation_pct``: worst violation of any constraint relative to its
  limit (:func:`violation_fractions`);
* ``predict_ms``: median wall time of one ``predict(k)``; ``size_bytes``: the
  saved model folder.

:func:`leave_one_out` is the model selection on the library alone (no held-out
set): each interior entry predicted from the others.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from pathlib import Path

import numpy as np

from crunner_gym.errors import InputError
from crunner_gym.io import read_npz, write_npz
from crunner_gym.sweep import Job, Runner, SweepOptions, job_id
from learning.dataset import PrimitiveDataset
from optimization.library import SOLVER_MEMORY_BYTES, make_ocp
from optimization.ocp import GROUPS, InfeasibleStepError, WalkingOCP

DATA_DIR = Path(__file__).resolve().parent / "data"
HELDOUT_PATH = DATA_DIR / "heldout.npz"
HELDOUT_FORMAT = "crunner-heldout-primitives-1"
HELDOUT_ARRAYS = ("step_length_m", "x", "cost", "max_violation", "backoff", "solve_time_s", "warm_start")
UNLOADED_FRACTION = 0.01   # contact rows: the normal force is floored at 1 % of the weight


class StaleHeldOutError(InputError):
    """The held-out cache is missing, unreadable or belongs to another library."""


def violation_fractions(ocp: WalkingOCP, controls: np.ndarray, t: np.ndarray | None = None) -> dict:
    """Largest violation of each constraint group relative to its limit (0: satisfied), on the
    fine grid by default, with the OCP's own constraint rows and true bounds
    (:func:`optimization.ocp.constraint_values`, :func:`~optimization.ocp.constraint_bounds`).

    Scale of each row (what "its limit" means): box bounds (joint range, |tau|, |tau_m|,
    |theta-dot|, eq. (7), and the shaping bands of :data:`optimization.ocp.SHAPING_GROUPS` where
    the OCP has them: the pitch band's half width) half their range, i.e. the limit itself for
    symmetric bounds, a one-sided bound (the total normal force) the bound itself; the
    swing-foot height the clearance (20 mm); the contact rows of eq. (6) at the foot's own
    normal force f_z: friction mu f_z (so |f_x| / (mu f_z) - 1), CoP half the admissible CoP
    range times f_z (the CoP excursion over that half range), the normal-force row m g. f_z
    is floored at :data:`UNLOADED_FRACTION` of the weight, where a foot lifts off or touches
    down and the CoP is undefined."""
    t = ocp.t_check if t is None else t
    b = ocp.true_bounds
    out, vals, bounds = ocp.constrained(controls, t)
    weight_N = ocp.robot.model.total_mass * ocp.robot.model.gravity
    c = b.contact
    half_cop_m = 0.5 * (c.cop_max_m - c.cop_min_m)
    fractions = {}
    for g in ocp.groups:
        v = np.array(vals[g], dtype=float).reshape(len(vals[g]), -1)
        lo, hi = bounds[g]
        if g.startswith("contact"):
            f_z = np.array(out["W"][GROUPS.index(g) - GROUPS.index("contact_r_N")][1].c[0], float)
            load = np.maximum(f_z, UNLOADED_FRACTION * weight_N)
            scale = np.vstack([np.full_like(load, weight_N), c.mu * load, c.mu * load,
                               half_cop_m * load, half_cop_m * load])
        elif g == "swing_z_m":
            scale = np.full_like(v, b.clearance_m)
        else:        # a box: half its range; a one-sided bound (the total normal force): the bound
            scale = np.where(np.isfinite(hi - lo), 0.5 * (hi - lo), np.abs(np.where(np.isfinite(hi), hi, lo)))
        excess = np.maximum(lo - v, v - hi) / scale
        fractions[g] = float("inf") if np.isnan(v).any() else max(0.0, float(np.max(excess)))
    return fractions


MIN_HELDOUT = 20    # the [learning] acceptance: at least 20 re-optimized held-out steps


def heldout_step_lengths(library_step_lengths_m: np.ndarray) -> np.ndarray:
    """The held-out step lengths [m], sorted: the midpoints between neighbouring library step
    lengths; a library of fewer than MIN_HELDOUT + 1 entries has, in its widest intervals, the
    quarter points instead of the midpoint, until there are MIN_HELDOUT (or every interval has
    them). Widest by the float64 widths, a stable sort: on the shipped library's 0.025 m grid the
    widths differ in their last bits, which picks 0.175 - 0.2, 0.25 - 0.275 and 0.3 - 0.325 m."""
    k = np.sort(np.asarray(library_step_lengths_m, float))
    lo, hi = k[:-1], k[1:]
    split = np.zeros(len(lo), bool)
    split[np.argsort(-(hi - lo), kind="stable")[:max(0, MIN_HELDOUT - len(lo))]] = True
    points = [np.array([0.75 * a + 0.25 * b, 0.25 * a + 0.75 * b]) if s else np.array([0.5 * (a + b)])
              for a, b, s in zip(lo, hi, split)]
    return np.concatenate(points) if points else np.zeros(0)


def _solve_heldout_job(ocp: WalkingOCP, params: dict) -> dict:
    """Worker (a sweep job, the OCP its worker state): one held-out target from one warm start."""
    t0 = time.perf_counter()
    try:
        sol = ocp.solve(params["target_m"], np.asarray(params["x0"], float))
    except InfeasibleStepError as exc:
        return {"feasible": False, "message": str(exc)}
    return {"feasible": True, "step_length_m": sol.step_length_m, "x": sol.x, "cost": sol.cost,
            "max_violation": sol.max_violation, "backoff": sol.backoff, "solve_time_s": time.perf_counter() - t0}


def solve_heldout(library, progress: bool = True, sweep: SweepOptions | None = None,
                  results: str | Path | None = None) -> dict:
    """Re-optimize every held-out step length, warm-started from each library neighbour; the
    feasible optimum of lower cost (the lower neighbour's on a tie). Arrays: step_length_m, x,
    cost, max_violation, backoff (fraction of the bounds of the last solve,
    :class:`~optimization.ocp.StepSolution`), solve_time_s, warm_start (library k [m] of the
    winning start); unsolved points skipped, and "failed": the jobs that raised twice.

    The solves are a sweep (:mod:`crunner_gym.sweep`), one job per target and warm start, on
    ``sweep``'s backend (default: one process per CPU), each worker building the OCP once;
    ``results``: the sweep's results file (``sweep.resume`` takes finished solves from it)."""
    ks, X = library.step_lengths, library.data["x"]
    targets = heldout_step_lengths(ks)
    options = sweep or SweepOptions()
    if options.progress != progress:
        options = dataclasses.replace(options, progress=progress)
    below = np.searchsorted(ks, targets) - 1          # the library neighbours of each target
    jobs = [Job(job_id(target_m=float(k), warm_start_m=float(ks[j])), _solve_heldout_job,
                {"target_m": float(k), "warm_start_m": float(ks[j]), "x0": np.asarray(X[j], float)})
            for i, k in zip(below, targets) for j in (i, i + 1)]
    with Runner(options, state=functools.partial(make_ocp, library.meta["robot"], library.meta["ocp"]),
                results=results, context={"library_fingerprint": library.fingerprint},
                desc="held-out optima", unit="solve", ray_options={"memory": SOLVER_MEMORY_BYTES}) as runner:
        outcome = runner.run(jobs)
    rows = []
    for t, i in enumerate(below):
        best = None
        for side in (0, 1):         # the jobs of target t: warm starts ks[i], ks[i + 1]
            r = outcome.results.get(jobs[2 * t + side].id)
            if r is not None and r["feasible"] and (best is None or r["cost"] < best[0]["cost"]):
                best = (r, float(ks[i + side]))
        if best is not None:
            rows.append(best)
    if not rows:
        raise RuntimeError(f"no held-out step length in {targets} m could be re-optimized")
    return {"step_length_m": np.array([r["step_length_m"] for r, _ in rows]),
            "x": np.array([r["x"] for r, _ in rows]).reshape(len(rows), -1),
            "cost": np.array([r["cost"] for r, _ in rows]),
            "max_violation": np.array([r["max_violation"] for r, _ in rows]),
            "backoff": np.array([r["backoff"] for r, _ in rows]),
            "solve_time_s": np.array([r["solve_time_s"] for r, _ in rows]),
            "warm_start": np.array([w for _, w in rows]),
            "failed": outcome.failed}


def save_heldout(arrays: dict, library, path: str | Path = HELDOUT_PATH) -> Path:
    meta = {"format": HELDOUT_FORMAT, "library_fingerprint": library.fingerprint,
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "units": {"step_length_m": "m", "cost": "N^2 m^2 s", "solve_time_s": "s", "warm_start": "m"}}
    return write_npz(path, {k: arrays[k] for k in HELDOUT_ARRAYS}, meta)


def load_heldout(library, path: str | Path = HELDOUT_PATH) -> dict:
    """The cached held-out optima; :class:`StaleHeldOutError` if they are not this library's."""
    path = Path(path)
    meta, data = read_npz(path, StaleHeldOutError, "held-out cache (rerun with --recompute-heldout)")
    meta = meta or {}
    missing = [a for a in HELDOUT_ARRAYS if a not in data]
    if missing:
        raise StaleHeldOutError(f"{path} lacks {missing}; rerun with --recompute-heldout")
    fp = library.fingerprint
    if meta.get("format") != HELDOUT_FORMAT or meta.get("library_fingerprint") != fp:
        raise StaleHeldOutError(f"{path} was computed for library {meta.get('library_fingerprint')}, "
                                f"not {library.path} ({fp}); rerun with --recompute-heldout")
    return data


def leave_one_out(make_generator, library, ocp: WalkingOCP) -> dict:
    """Model selection on the library alone: every entry but the two ends predicted by
    ``make_generator()`` fitted on the others (with the library's breaks,
    :func:`optimization.library.find_breaks`; an entry whose removal would leave a piece with
    one point is skipped), re-checked on the fine grid: cost increase over the entry's own
    optimum [%] and the worst violation relative to its limit [%] (:func:`violation_fractions`)."""
    data = PrimitiveDataset.from_library(library)
    k, X, cost = data.step_length_m, data.x, library.data["cost"]
    rows = []
    for i in range(1, len(k) - 1):
        keep = np.arange(len(k)) != i
        gen = make_generator()
        try:
            gen.fit(k[keep], X[keep], data.breaks_m)
        except ValueError:          # a piece of one entry
            continue
        prim = library.primitive_from_parameters(k[i], gen.predict(k[i]))
        _, figs = ocp.check(prim.controls)
        rows.append((k[i], 100.0 * (figs["cost"] / cost[i] - 1.0),
                     100.0 * max(violation_fractions(ocp, prim.controls).values())))
    if not rows:
        raise ValueError(f"leave-one-out: no interior entry of the {len(k)} can be left out "
                         f"(every piece between the breaks {data.breaks_m.tolist()} m needs two more)")
    ks, dc, viol = (np.array(c) for c in zip(*rows))
    return {"cost_increase_pct": float(dc.max()), "max_violation_pct": float(viol.max()),
            "cost_increase_pct_median": float(np.median(dc)),
            "per_step": {"step_length_m": ks, "cost_increase_pct": dc, "max_violation_pct": viol}}


def evaluate(generator, library, heldout: dict, ocp: WalkingOCP, model_folder: str | Path,
             repeats: int = 50) -> dict:
    """The metrics of the module docstring for one fitted generator (saved in ``model_folder``)
    on the held-out optima; also the mean cost increase and the per-step and per-group figures."""
    t = ocp.t_check
    ks, X_opt, cost_opt = heldout["step_length_m"], heldout["x"], heldout["cost"]
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        generator.predict(float(ks[len(ks) // 2]))
        times.append(time.perf_counter() - t0)
    X_pred = generator.predict(ks).reshape(len(ks), -1)
    dq, cost_pct, viol = [], [], []
    for k, x_pred, x_opt, c_opt in zip(ks, X_pred, X_opt, cost_opt):
        pred, opt = library.primitive_from_parameters(k, x_pred), library.primitive_from_parameters(k, x_opt)
        dq.append(pred.evaluate(t)["q"] - opt.evaluate(t)["q"])
        _, figs = ocp.check(pred.controls)
        cost_pct.append(100.0 * (figs["cost"] / c_opt - 1.0))
        viol.append(violation_fractions(ocp, pred.controls))
    worst = {g: 100.0 * max(v[g] for v in viol) for g in viol[0]}
    return {"param_rmse": float(np.sqrt(np.mean((X_pred - X_opt) ** 2))),
            "joint_rmse_rad": float(np.sqrt(np.mean(np.square(dq)))),
            "cost_increase_pct": float(max(cost_pct)),
            "max_violation_pct": float(max(worst.values())),
            "predict_ms": 1e3 * float(np.median(times)),
            "size_bytes": generator.size_bytes(model_folder),
            "cost_increase_pct_mean": float(np.mean(cost_pct)),
            "per_step": {"step_length_m": ks, "cost_increase_pct": cost_pct,
                         "max_violation_pct": [100.0 * max(v.values()) for v in viol]},
            "violation_pct_by_group": worst}
