"""Held-out evaluation of the learned primitive generators, per library (paper sec. IV, ref. [4]).

Held-out set, the points between the library's entries that no generator sees in training
(:func:`heldout_targets`): over one duration the midpoints between neighbouring step lengths
(and, for a library of fewer than 21 entries, quarter points in its widest intervals, so that
there are at least 20: :func:`heldout_step_lengths`), each warm-started from either library
neighbour; over durations the pairs between the grid points in both directions
(:func:`heldout_pairs`: the midpoint durations times step-length midpoints), warm-started from
the ``linear`` baseline's prediction. Each is re-optimized with the walking OCP of its duration
(:class:`optimization.ocp.WalkingOCP`, the library's own time-scaled,
:meth:`learning.dataset.PrimitiveDataset.ocp`); the feasible solution of lower cost is the
reference optimum, and a backward target (-k, ssp) whose forward mirror is a target too is the
time reversal of that optimum (exact by the OCP's symmetry, ``solve_time_s`` 0). The optima are
cached with the fingerprint of the library they belong to: ``learning/data/heldout.npz`` (the
1-D library) and ``learning/data/heldout_timing.npz`` (the 2-D one). Where the OCP had to
re-solve with a wider margin (its ``backoff`` retries; the cache keeps the backoff of each
optimum), the reference is conservative and a prediction that satisfies the true bounds can
cost less than it: a negative cost increase.

Metrics, per model, over the held-out targets (:func:`evaluate`; the OCP's fine check grid,
``check_refinement`` times the solve grid):

* ``param_rmse``: RMS of x_pred - x_opt over all free parameters (mixed units:
  spline control points in m and rad, alpha dimensionless);
* ``joint_rmse_rad``: RMS of q_pred(t) - q_opt(t) over the six joints;
* ``cost_increase_pct``: worst 100 (Gamma_pred / Gamma_opt - 1), Gamma of
  eq. (5) as :meth:`WalkingOCP.check` evaluates it;
* ``max_violation_pct``: worst violation of any constraint relative to its
  limit (:func:`violation_fractions`; every group of the OCP, the pitch band too);
* ``predict_ms``: median wall time of one ``predict``; ``size_bytes``: the
  saved model folder.

Model selection on the library alone (no held-out set): :func:`leave_one_out` (each interior
entry of one duration predicted from the others) and :func:`leave_duration_out` (an interior
duration's entries predicted from the other durations).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from pathlib import Path

import numpy as np

from crunner_gym.errors import InputError
from crunner_gym.io import read_npz, write_npz
from crunner_gym.paths import HELDOUT, HELDOUT_2D
from crunner_gym.primitives.primitive import Primitive
from crunner_gym.sweep import Job, Runner, SweepOptions, job_id
from learning.dataset import PrimitiveDataset
from optimization.library import SOLVER_MEMORY_BYTES, SolverCache, _solve_timed
from optimization.ocp import GROUPS, WalkingOCP


@dataclasses.dataclass(frozen=True)
class CacheFormat:
    """A held-out cache file: its format name, the metadata key of the library's fingerprint,
    its arrays and the shipped file."""

    name: str
    fingerprint_key: str
    arrays: tuple
    shipped: Path


# over one duration (the 1-D library) and over durations (the 2-D library)
CACHES = {False: CacheFormat("crunner-heldout-primitives-1", "library_fingerprint",
                             ("step_length_m", "x", "cost", "max_violation", "backoff", "solve_time_s", "warm_start"),
                             HELDOUT),
          True: CacheFormat("crunner-heldout-timing-1", "timing_fingerprint",
                            ("step_length_m", "ssp_s", "x", "cost", "max_violation", "backoff", "solve_time_s"),
                            HELDOUT_2D)}
UNLOADED_FRACTION = 0.01   # contact rows: the normal force is floored at 1 % of the weight


class StaleHeldOutError(InputError):
    """The held-out cache is missing, unreadable, of another kind or belongs to another library."""


def violation_fractions(ocp: WalkingOCP, controls: np.ndarray, t: np.ndarray | None = None) -> dict:
    """Largest violation of each constraint group relative to its limit (0: satisfied), on the
    fine grid by default, with the OCP's own constraint rows and true bounds
    (:func:`relative_excess` of :meth:`optimization.ocp.WalkingOCP.constrained`)."""
    t = ocp.t_check if t is None else t
    out, vals, bounds = ocp.constrained(controls, t)
    excess = relative_excess(ocp, out, vals, bounds)
    return {g: float("inf") if np.isnan(e).any() else max(0.0, float(np.max(e))) for g, e in excess.items()}


def relative_excess(ocp: WalkingOCP, out: dict, vals: dict, bounds: dict) -> dict:
    """Per constraint group of ``ocp``, every row's excess over its bound relative to its limit,
    (rows, len(t)) (negative: the slack; -inf where a row does not apply), from a step
    evaluation ``out``, its constrained values ``vals`` and their ``bounds`` at the same times
    (:meth:`optimization.ocp.WalkingOCP.constrained`): :func:`row_excess` over :func:`row_scales`."""
    excess, scales = row_excess(ocp, vals, bounds), row_scales(ocp, out, vals, bounds)
    with np.errstate(invalid="ignore"):
        return {g: excess[g] / scales[g] for g in ocp.groups}


def row_excess(ocp: WalkingOCP, vals: dict, bounds: dict) -> dict:
    """Per constraint group, every row's excess over its bound in the row's own unit,
    max(lower - v, v - upper), (rows, len(t))."""
    out = {}
    for g in ocp.groups:
        v = np.array(vals[g], dtype=float).reshape(len(vals[g]), -1)
        lo, hi = bounds[g]
        with np.errstate(invalid="ignore"):
            out[g] = np.maximum(lo - v, v - hi)
    return out


def row_scales(ocp: WalkingOCP, out: dict, vals: dict, bounds: dict) -> dict:
    """Per constraint group, what "its limit" means for every row, (rows, len(t)): box bounds
    (joint range, |tau|, |tau_m|, |theta-dot|, eq. (7), and the shaping bands of
    :data:`optimization.ocp.SHAPING_GROUPS` where the OCP has them: the pitch band's half
    width) half their range, i.e. the limit itself for symmetric bounds, a one-sided bound (the
    total normal force) the bound itself; the swing-foot height the clearance (20 mm); the
    contact rows of eq. (6) at the foot's own normal force f_z: friction mu f_z (so
    |f_x| / (mu f_z) - 1), CoP half the admissible CoP range times f_z (the CoP excursion over
    that half range), the normal-force row m g. f_z is floored at :data:`UNLOADED_FRACTION` of
    the weight, where a foot lifts off or touches down and the CoP is undefined."""
    b = ocp.true_bounds
    weight_N = ocp.robot.model.total_mass * ocp.robot.model.gravity
    c = b.contact
    half_cop_m = 0.5 * (c.cop_max_m - c.cop_min_m)
    scales = {}
    for g in ocp.groups:
        v = np.array(vals[g], dtype=float).reshape(len(vals[g]), -1)
        lo, hi = bounds[g]
        if g.startswith("contact"):
            f_z = np.array(out["W"][GROUPS.index(g) - GROUPS.index("contact_r_N")][1].c[0], float)
            load = np.maximum(f_z, UNLOADED_FRACTION * weight_N)
            scales[g] = np.vstack([np.full_like(load, weight_N), c.mu * load, c.mu * load,
                                   half_cop_m * load, half_cop_m * load])
        elif g == "swing_z_m":
            scales[g] = np.full_like(v, b.clearance_m)
        else:        # a box: half its range; a one-sided bound (the total normal force): the bound
            scales[g] = np.broadcast_to(np.where(np.isfinite(hi - lo), 0.5 * (hi - lo),
                                                 np.abs(np.where(np.isfinite(hi), hi, lo))), v.shape)
    return scales


MIN_HELDOUT = 20    # the acceptance: at least 20 re-optimized held-out steps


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


def heldout_pairs(data: PrimitiveDataset, spacing_m: float = 0.05, per_duration: int = 6) -> np.ndarray:
    """(k [m], ssp [s]) pairs between the grid points of a library over durations: at each
    midpoint duration, the step-length midpoints ((i + 1/2) spacing) inside the range both
    neighbouring files cover, thinned evenly to at most ``per_duration``; (n, 2)."""
    out = []
    d = data.durations_s
    for d0, d1 in zip(d[:-1], d[1:]):
        lo = max(data.step_length_m[data.ssp_s == d0].min(), data.step_length_m[data.ssp_s == d1].min())
        hi = min(data.step_length_m[data.ssp_s == d0].max(), data.step_length_m[data.ssp_s == d1].max())
        ks = (np.arange(np.ceil(lo / spacing_m - 0.5), np.floor(hi / spacing_m - 0.5) + 1) + 0.5) * spacing_m
        if len(ks) > per_duration:
            ks = ks[np.unique(np.round(np.linspace(0, len(ks) - 1, per_duration)).astype(int))]
        out += [(round(float(k), 9), round(0.5 * (d0 + d1), 9)) for k in ks]
    return np.array(out, float).reshape(-1, 2)


def heldout_targets(data: PrimitiveDataset, warm_start=None) -> list[tuple[float, float, np.ndarray, float]]:
    """The held-out targets with their warm starts, (k [m], ssp [s], x0, warm-start k [m] or
    NaN), sorted by duration, then k: over one duration each midpoint of
    :func:`heldout_step_lengths` from both library neighbours; over durations each pair of
    :func:`heldout_pairs` from ``warm_start.predict(k, ssp)`` (a fitted generator over (k, ssp))."""
    if not data.over_durations:
        ks, X, ssp = data.step_length_m, data.x, float(data.durations_s[0])
        targets = heldout_step_lengths(ks)
        below = np.searchsorted(ks, targets) - 1          # the library neighbours of each target
        return [(float(k), ssp, np.asarray(X[j], float), float(ks[j])) for i, k in zip(below, targets)
                for j in (i, i + 1)]
    if warm_start is None:
        raise ValueError("held-out pairs over durations need a warm_start generator over (k, ssp)")
    pairs = sorted({(round(float(k), 9), round(float(s), 9)) for k, s in heldout_pairs(data)},
                   key=lambda p: (p[1], p[0]))
    return [(k, s, np.asarray(warm_start.predict(k, s), float), float("nan")) for k, s in pairs]


def solve_heldout(data: PrimitiveDataset, warm_start=None, progress: bool = True, sweep: SweepOptions | None = None,
                  results: str | Path | None = None) -> dict:
    """Re-optimize every held-out target (:func:`heldout_targets`) with the OCP of its duration;
    per target the feasible optimum of lower cost (the first warm start's on a tie); a backward
    target (-k, ssp) whose forward mirror is a target too is that optimum reversed in time
    (:meth:`optimization.ocp.WalkingOCP.time_reversed`, exact like the library's backward
    entries; ``solve_time_s`` 0). Arrays of the feasible ones (step_length_m, ssp_s, x, cost,
    max_violation, backoff of the last solve, solve_time_s (IPOPT, all attempts), warm_start),
    the infeasible job ids and "failed": the jobs that raised twice.

    The solves are a sweep (:mod:`crunner_gym.sweep`), one job per target and warm start, the
    jobs of one duration in a row (a worker builds each duration's solver once,
    :class:`optimization.library.SolverCache`), on ``sweep``'s backend (default: 2 processes);
    ``results``: the sweep's results file (``sweep.resume`` takes finished solves from it)."""
    options = sweep or SweepOptions(workers=2)
    if options.progress != progress:
        options = dataclasses.replace(options, progress=progress)
    targets = heldout_targets(data, warm_start)
    keys = {(k, s) for k, s, _, _ in targets}
    mirrored = {(k, s) for k, s in keys if k < 0 and (-k, s) in keys}
    jobs = [Job(job_id(ssp=s, k=k, warm_start=n), _solve_timed, {"ssp_s": s, "k": k, "x0": x0, "warm_start_m": w})
            for n, (k, s, x0, w) in enumerate(targets) if (k, s) not in mirrored]
    with Runner(options, state=functools.partial(SolverCache, data.robot_mapping(), data.grid.libraries[0].meta["ocp"]),
                results=results, context={"fingerprint": data.fingerprint}, desc="held-out optima", unit="solve",
                ray_options={"memory": SOLVER_MEMORY_BYTES}) as runner:
        outcome = runner.run(jobs)
    solved: dict = {}
    for job in jobs:             # the targets' order: the first warm start wins a tie
        r = outcome.results.get(job.id)
        key = (job.params["k"], job.params["ssp_s"])
        if r is not None and r["status"] == "ok" and (key not in solved or r["solution"]["cost"] < solved[key][0]["cost"]):
            solved[key] = (r["solution"], job.params["warm_start_m"])
    for k, s in sorted(mirrored):             # the time reversal of the optimum at -k (exact, as in the library)
        if (-k, s) in solved:
            ocp, (fwd, w) = data.ocp(s), solved[(-k, s)]
            x = ocp.time_reversed(np.asarray(fwd["controls"], float), -k)
            margins, figs = ocp.check(ocp.par.full(x, k))
            solved[(k, s)] = ({**fwd, "step_length_m": k, "x": x, "cost": figs["cost"], "solve_time_s": 0.0,
                               "max_violation": max(0.0, -min(margins.values()))}, -w)
    rows = [solved[key] for key in sorted(solved, key=lambda p: (p[1], p[0]))]
    if not rows:
        raise RuntimeError(f"no held-out target of {sorted(keys)} could be re-optimized")
    return {"step_length_m": np.array([r["step_length_m"] for r, _ in rows]),
            "ssp_s": np.array([s for (_, s) in sorted(solved, key=lambda p: (p[1], p[0]))]),
            "x": np.array([r["x"] for r, _ in rows]).reshape(len(rows), -1),
            "cost": np.array([r["cost"] for r, _ in rows]),
            "max_violation": np.array([r["max_violation"] for r, _ in rows]),
            "backoff": np.array([r["backoff"] for r, _ in rows]),
            "solve_time_s": np.array([r["solve_time_s"] for r, _ in rows]),
            "warm_start": np.array([w for _, w in rows]),
            "infeasible": [job.id for job in jobs if job.id in outcome.results
                           and outcome.results[job.id]["status"] != "ok"],
            "failed": outcome.failed}


def save_heldout(arrays: dict, data: PrimitiveDataset, path: str | Path | None = None) -> Path:
    """Write held-out optima of ``data``'s library in its cache format (:data:`CACHES`; default
    the shipped file)."""
    fmt = CACHES[data.over_durations]
    meta = {"format": fmt.name, fmt.fingerprint_key: data.fingerprint,
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "units": {"step_length_m": "m", "ssp_s": "s", "cost": "N^2 m^2 s", "solve_time_s": "s",
                      "warm_start": "m"}}
    return write_npz(path or fmt.shipped, {k: arrays[k] for k in fmt.arrays}, meta)


def load_heldout(data: PrimitiveDataset, path: str | Path | None = None) -> dict:
    """The cached held-out optima of ``data``'s library (default the shipped file);
    :class:`StaleHeldOutError` if they are missing, of the other kind of library or not this
    library's. Over one duration ``ssp_s`` is the library's."""
    fmt = CACHES[data.over_durations]
    path = Path(path or fmt.shipped)
    meta, arrays = read_npz(path, StaleHeldOutError, "held-out cache (rerun with --recompute-heldout)")
    meta = meta or {}
    missing = [a for a in fmt.arrays if a not in arrays]
    if missing or meta.get("format") != fmt.name:
        raise StaleHeldOutError(f"{path}: not a held-out cache of this kind of library ({fmt.name}; lacks "
                                f"{missing}); rerun with --recompute-heldout")
    if meta.get(fmt.fingerprint_key) != data.fingerprint:
        raise StaleHeldOutError(f"{path} was computed for library {meta.get(fmt.fingerprint_key)}, not this one "
                                f"({data.fingerprint}); rerun with --recompute-heldout")
    return {"ssp_s": np.full(len(arrays["cost"]), float(data.durations_s[0])), **arrays}


def evaluate(generator, data: PrimitiveDataset, heldout: dict, model_folder: str | Path, repeats: int = 50) -> dict:
    """The metrics of the module docstring for one fitted generator (saved in ``model_folder``)
    on the held-out optima (:func:`score`)."""
    ks, ss = heldout["step_length_m"], heldout["ssp_s"]
    mid = len(ks) // 2
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        generator.predict(float(ks[mid]), data.ssp_or_none(float(ss[mid])))
        times.append(time.perf_counter() - t0)
    scores = score(generator.predict(ks, data.ssp_or_none(ss)).reshape(len(ks), -1), data, heldout)
    return {**scores, "predict_ms": 1e3 * float(np.median(times)), "size_bytes": generator.size_bytes(model_folder)}


def score(X_pred: np.ndarray, data: PrimitiveDataset, heldout: dict) -> dict:
    """The metrics of the module docstring of the predicted free parameters ``X_pred`` (one row
    per held-out target) against the held-out optima, with the OCP of each target's duration
    on its fine grid; also the mean and median cost increase, the worst violation per
    constraint group and the per-target figures (``per_step`` over one duration, ``per_pair``
    over durations)."""
    ks, ss = heldout["step_length_m"], heldout["ssp_s"]
    robot = data.grid.nominal.robot
    ocps, dq, cost_pct, viol = {}, [], [], []
    for k, s, x_pred, x_opt, c_opt in zip(ks, ss, X_pred, heldout["x"], heldout["cost"]):
        if float(s) not in ocps:           # one OCP per duration (built once)
            ocps[float(s)] = data.ocp(float(s))
        ocp = ocps[float(s)]
        pred, opt = (Primitive(float(k), ocp.par.full(x, float(k)), ocp.par, robot, {}) for x in (x_pred, x_opt))
        dq.append(pred.evaluate(ocp.t_check)["q"] - opt.evaluate(ocp.t_check)["q"])
        _, figs = ocp.check(pred.controls)
        cost_pct.append(100.0 * (figs["cost"] / c_opt - 1.0))
        viol.append(violation_fractions(ocp, pred.controls))
    worst = {g: 100.0 * max(v[g] for v in viol) for g in viol[0]}
    per = {"step_length_m": ks, **({"ssp_s": ss} if data.over_durations else {}), "cost_increase_pct": cost_pct,
           "max_violation_pct": [100.0 * max(v.values()) for v in viol]}
    return {"param_rmse": float(np.sqrt(np.mean((X_pred - heldout["x"]) ** 2))),
            "joint_rmse_rad": float(np.sqrt(np.mean(np.square(dq)))),
            "cost_increase_pct": float(max(cost_pct)),
            "max_violation_pct": float(max(worst.values())),
            "cost_increase_pct_mean": float(np.mean(cost_pct)),
            "cost_increase_pct_median": float(np.median(cost_pct)),
            ("per_pair" if data.over_durations else "per_step"): per,
            "violation_pct_by_group": worst}


def leave_one_out(make_generator, data: PrimitiveDataset) -> dict:
    """Model selection on a library of one duration alone: every entry but the two ends
    predicted by ``make_generator()`` fitted on the others (with the library's breaks,
    :func:`optimization.library.find_breaks`; an entry whose removal would leave a piece with
    one point is skipped), re-checked on the fine grid: cost increase over the entry's own
    optimum [%] and the worst violation relative to its limit [%] (:func:`violation_fractions`)."""
    if data.over_durations:
        raise InputError("leave-one-out is over one duration's entries; over durations use leave_duration_out")
    k, X, cost = data.step_length_m, data.x, data.cost
    ocp = data.ocp(float(data.durations_s[0]))
    rows = []
    for i in range(1, len(k) - 1):
        keep = np.arange(len(k)) != i
        gen = make_generator()
        try:
            gen.fit(**data.fit_kwargs(keep))
        except ValueError:          # a piece of one entry
            continue
        controls = ocp.par.full(gen.predict(k[i]), float(k[i]))
        _, figs = ocp.check(controls)
        rows.append((k[i], 100.0 * (figs["cost"] / cost[i] - 1.0),
                     100.0 * max(violation_fractions(ocp, controls).values())))
    if not rows:
        raise ValueError(f"leave-one-out: no interior entry of the {len(k)} can be left out "
                         f"(every piece between the breaks {data.breaks_m[:, 0].tolist()} m needs two more)")
    ks, dc, viol = (np.array(c) for c in zip(*rows))
    return {"cost_increase_pct": float(dc.max()), "max_violation_pct": float(viol.max()),
            "cost_increase_pct_median": float(np.median(dc)),
            "per_step": {"step_length_m": ks, "cost_increase_pct": dc, "max_violation_pct": viol}}


def leave_duration_out(make_generator, data: PrimitiveDataset, ssp_s: float, folder: str | Path) -> dict:
    """Model selection with no new solve: the entries of the duration ``ssp_s`` (an interior one)
    predicted by ``make_generator()`` fitted on the other durations (its neighbours then 2 grid
    steps apart: a harder test than the held-out midpoints), re-checked with that duration's OCP
    (:func:`evaluate`, the entries' own optima as the reference), within the range the
    neighbouring durations cover. The model is saved to ``folder`` (for its size)."""
    s = float(ssp_s)
    if not data.durations_s[0] < s < data.durations_s[-1] or s not in data.durations_s:
        raise InputError(f"leave-one-duration-out needs an interior duration of {data.durations_s.tolist()}, got {s}")
    keep = data.ssp_s != s
    fit = {**data.fit_kwargs(keep),
           "breaks_m": np.delete(data.breaks_m, int(np.flatnonzero(data.durations_s == s)[0]), axis=1)}
    gen = make_generator().fit(**fit)
    out = data.ssp_s == s
    lo, hi = gen.k_range(s)
    rows = out & (data.step_length_m >= lo - 1e-9) & (data.step_length_m <= hi + 1e-9)
    heldout = {"step_length_m": data.step_length_m[rows], "ssp_s": data.ssp_s[rows], "x": data.x[rows],
               "cost": data.cost[rows]}
    return evaluate(gen, data, heldout, gen.save(folder), repeats=5)
