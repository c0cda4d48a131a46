"""The learning data and the held-out evaluation over step length x step duration (issue
[recovery] item 2).

Data: the timing folder (``optimization/data/timing``, :func:`optimization.library.generate_timing`),
one library per single-support duration; input (k [m], ssp [s]), output the entry's 72 free
parameters x, the same parameterization at every duration (the knots at the same phases, so the
cyclic projection S is one matrix: :class:`crunner_gym.primitives.generators.Generator` over (k, ssp)).
Branches: :func:`crunner_gym.primitives.library.find_breaks` per file, joined across the
durations into curves k_j(ssp) where every file has as many (:func:`break_curves`); otherwise the
fit is over one branch and :attr:`TimingDataset.breaks_note` says why.

Held-out set: pairs between the grid points in both directions: the midpoint durations (0.45,
0.55, ...) times step-length midpoints (-0.175, -0.075, ...) inside the range both neighbouring
durations have, re-optimized with the OCP of that duration (the default time-scaled,
:func:`optimization.library.timing_mapping`), warm-started from the ``linear`` baseline's
prediction (a backward pair whose forward mirror is a pair too: that optimum reversed in time,
exact by the OCP's symmetry); cached in ``learning/data/heldout_timing.npz`` with the
folder's fingerprint.
Metrics as in :mod:`learning.evaluation` (worst cost increase over the re-optimized optimum,
worst violation relative to each limit, the pitch band included).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crunner_gym.errors import InputError
from crunner_gym.io import read_npz, write_npz
from crunner_gym.primitives.generators import break_curves
from crunner_gym.primitives.library import PrimitiveLibrary
from crunner_gym.sweep import Job, Runner, SweepOptions, job_id
from learning.evaluation import DATA_DIR, violation_fractions
from optimization.library import SOLVER_MEMORY_BYTES, SolverCache, _solve_timed, make_ocp, timing_mapping

TIMING_DIR = Path(__file__).resolve().parents[1] / "optimization" / "data" / "timing"
MODELS_DIR = DATA_DIR / "timing"                        # learning/data/timing/{linear,gp,nn}
HELDOUT_TIMING_PATH = DATA_DIR / "heldout_timing.npz"
HELDOUT_TIMING_FORMAT = "crunner-heldout-timing-1"
HELDOUT_TIMING_ARRAYS = ("step_length_m", "ssp_s", "x", "cost", "max_violation", "backoff", "solve_time_s")


class StaleTimingHeldOutError(InputError):
    """The 2-D held-out cache is missing, unreadable or belongs to another timing folder."""


@dataclass(frozen=True)
class TimingDataset:
    """The entries of a timing folder: k [m], ssp [s], x, cost per entry (sorted by ssp, then
    k), the durations, the break curves (n_breaks, n_durations) [m], the libraries (by ssp)."""

    step_length_m: np.ndarray
    ssp_s: np.ndarray
    x: np.ndarray
    cost: np.ndarray
    durations_s: np.ndarray
    breaks_m: np.ndarray
    breaks_note: str
    libraries: dict
    fingerprint: str

    @classmethod
    def from_folder(cls, folder: str | Path = TIMING_DIR) -> "TimingDataset":
        files = sorted(Path(folder).glob("ssp_*.npz"))
        if len(files) < 2:
            raise InputError(f"{folder}: a timing folder needs two ssp_*.npz files or more, found {len(files)}")
        libs = {}
        for f in files:
            lib = PrimitiveLibrary(f)
            libs[round(lib.ocp_config.timing.ssp_s, 6)] = lib
        durations = np.array(sorted(libs))
        per = [libs[d] for d in durations]
        try:
            breaks, note = break_curves(durations, [lib.breaks_m for lib in per]), ""
        except ValueError as exc:
            breaks, note = np.zeros((0, len(durations))), f"one branch: {exc}"
        h = hashlib.sha256("".join(lib.fingerprint for lib in per).encode())
        return cls(np.concatenate([lib.step_lengths for lib in per]),
                   np.concatenate([np.full(len(lib.step_lengths), d) for d, lib in zip(durations, per)]),
                   np.concatenate([lib.data["x"] for lib in per]).astype(float),
                   np.concatenate([lib.data["cost"] for lib in per]).astype(float),
                   durations, breaks, note, libs, h.hexdigest()[:16])

    def ocp_mapping(self, ssp_s: float) -> dict:
        """The OCP YAML mapping of a step of duration ``ssp_s`` [s] (any, not only the files')."""
        return timing_mapping(self.libraries[float(self.durations_s[0])].meta["ocp"], ssp_s)

    def robot_mapping(self) -> dict:
        return self.libraries[float(self.durations_s[0])].meta["robot"]

    def ocp(self, ssp_s: float):
        """The (unsolved) OCP of duration ``ssp_s``: its parameterization and fine-grid check."""
        return make_ocp(self.robot_mapping(), self.ocp_mapping(ssp_s))


def timing_components(data: TimingDataset) -> int:
    """The PCA components of the 2-D generators: all of them (the PCA only decorrelates). The
    1-D rule (:func:`~crunner_gym.primitives.generators.choose_n_components`, 1 - 1e-9 of the
    variance) kept 59 of the 64 the 65 entries span, and the truncation alone moved the grid
    entries by 3.3e-4 of a parameter's spread."""
    return int(data.x.shape[1])


def heldout_pairs(data: TimingDataset, spacing_m: float = 0.05, per_duration: int = 6) -> np.ndarray:
    """(k [m], ssp [s]) pairs between the grid points: at each midpoint duration, the step-length
    midpoints ((i + 1/2) spacing) inside the range both neighbouring files cover, thinned evenly
    to at most ``per_duration``; (n, 2)."""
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


def solve_heldout_timing(data: TimingDataset, warm_start, pairs: np.ndarray, progress: bool = True,
                         sweep: SweepOptions | None = None, results: str | Path | None = None) -> dict:
    """Re-optimize every pair (k, ssp) with the OCP of that duration, warm-started from
    ``warm_start.predict(k, ssp)`` (a fitted timing generator); a sweep with one job per pair, the
    jobs of one duration in a row (a worker builds each duration's solver once,
    :class:`optimization.library.SolverCache`). A backward pair (-k, ssp) whose forward mirror
    (k, ssp) is a pair too is the time reversal of that optimum
    (:meth:`optimization.ocp.WalkingOCP.time_reversed`, exact like the library's backward
    entries; ``solve_time_s`` 0). Arrays of the feasible ones (:data:`HELDOUT_TIMING_ARRAYS`),
    the infeasible job ids and "failed"."""
    options = sweep or SweepOptions(workers=2)
    if options.progress != progress:
        options = dataclasses.replace(options, progress=progress)
    pairs = [(round(float(k), 9), round(float(s), 9)) for k, s in pairs]
    mirrored = {(k, s) for k, s in pairs if k < 0 and (-k, s) in pairs}
    jobs = [Job(job_id(ssp=s, k=k), _solve_timed, {"ssp_s": s, "k": k, "x0": np.asarray(warm_start.predict(k, s))})
            for k, s in sorted(set(pairs) - mirrored, key=lambda p: (p[1], p[0]))]
    base = data.libraries[float(data.durations_s[0])].meta["ocp"]
    with Runner(options, state=functools.partial(SolverCache, data.robot_mapping(), base), results=results,
                context={"timing_fingerprint": data.fingerprint}, desc="held-out (k, ssp) optima", unit="solve",
                ray_options={"memory": SOLVER_MEMORY_BYTES}) as runner:
        outcome = runner.run(jobs)
    solved = {(job.params["k"], job.params["ssp_s"]): outcome.results[job.id]["solution"] for job in jobs
              if job.id in outcome.results and outcome.results[job.id]["status"] == "ok"}
    for k, s in sorted(mirrored):             # the time reversal of the optimum at -k (exact, as in the library)
        if (-k, s) in solved:
            ocp, fwd = data.ocp(s), solved[(-k, s)]
            x = ocp.time_reversed(np.asarray(fwd["controls"], float), -k)
            margins, figs = ocp.check(ocp.par.full(x, k))
            solved[(k, s)] = {**fwd, "step_length_m": k, "x": x, "cost": figs["cost"], "solve_time_s": 0.0,
                              "max_violation": max(0.0, -min(margins.values()))}
    rows = [(s, solved[(k, s)]) for k, s in sorted(solved, key=lambda p: (p[1], p[0]))]
    if not rows:
        raise RuntimeError(f"no held-out pair of {pairs.tolist()} could be re-optimized")
    return {"step_length_m": np.array([s["step_length_m"] for _, s in rows]),
            "ssp_s": np.array([d for d, _ in rows]),
            "x": np.array([s["x"] for _, s in rows]).reshape(len(rows), -1),
            "cost": np.array([s["cost"] for _, s in rows]),
            "max_violation": np.array([s["max_violation"] for _, s in rows]),
            "backoff": np.array([s["backoff"] for _, s in rows]),
            "solve_time_s": np.array([s["solve_time_s"] for _, s in rows]),
            "infeasible": [job.id for job in jobs if job.id in outcome.results
                           and outcome.results[job.id]["status"] != "ok"],
            "failed": outcome.failed}


def save_heldout_timing(arrays: dict, data: TimingDataset, path: str | Path = HELDOUT_TIMING_PATH) -> Path:
    meta = {"format": HELDOUT_TIMING_FORMAT, "timing_fingerprint": data.fingerprint,
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "units": {"step_length_m": "m", "ssp_s": "s", "cost": "N^2 m^2 s", "solve_time_s": "s"}}
    return write_npz(path, {k: arrays[k] for k in HELDOUT_TIMING_ARRAYS}, meta)


def load_heldout_timing(data: TimingDataset, path: str | Path = HELDOUT_TIMING_PATH) -> dict:
    path = Path(path)
    meta, arrays = read_npz(path, StaleTimingHeldOutError, "2-D held-out cache (rerun with --recompute-heldout)")
    missing = [a for a in HELDOUT_TIMING_ARRAYS if a not in arrays]
    if missing or (meta or {}).get("format") != HELDOUT_TIMING_FORMAT:
        raise StaleTimingHeldOutError(f"{path}: not a 2-D held-out cache ({HELDOUT_TIMING_FORMAT}; lacks {missing})")
    if meta.get("timing_fingerprint") != data.fingerprint:
        raise StaleTimingHeldOutError(f"{path} was computed for timing folder {meta.get('timing_fingerprint')}, not "
                                      f"this one ({data.fingerprint}); rerun with --recompute-heldout")
    return arrays


def evaluate_timing(generator, data: TimingDataset, heldout: dict, model_folder: str | Path,
                    repeats: int = 50) -> dict:
    """Per model on the 2-D held-out optima, with the OCP of each pair's duration on its fine
    grid: ``param_rmse``, ``cost_increase_pct`` (worst), ``max_violation_pct`` (worst, every
    constraint group of the OCP: the pitch band too), ``cost_increase_pct_mean``, ``predict_ms``
    (median of one ``predict(k, ssp)``), ``size_bytes``, and the per-pair figures."""
    ks, ss = heldout["step_length_m"], heldout["ssp_s"]
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        generator.predict(float(ks[0]), float(ss[0]))
        times.append(time.perf_counter() - t0)
    X_pred = generator.predict(ks, ss).reshape(len(ks), -1)
    ocps, cost_pct, viol = {}, [], []
    for k, s, x_pred, c_opt in zip(ks, ss, X_pred, heldout["cost"]):
        ocp = ocps.setdefault(float(s), data.ocp(float(s)))
        controls = ocp.par.full(x_pred, float(k))
        _, figs = ocp.check(controls)
        cost_pct.append(100.0 * (figs["cost"] / c_opt - 1.0))
        viol.append(violation_fractions(ocp, controls))
    groups = list(viol[0])
    worst = {g: 100.0 * max(v[g] for v in viol) for g in groups}
    return {"param_rmse": float(np.sqrt(np.mean((X_pred - heldout["x"]) ** 2))),
            "cost_increase_pct": float(max(cost_pct)), "max_violation_pct": float(max(worst.values())),
            "cost_increase_pct_mean": float(np.mean(cost_pct)), "predict_ms": 1e3 * float(np.median(times)),
            "size_bytes": generator.size_bytes(model_folder),
            "per_pair": {"step_length_m": ks, "ssp_s": ss, "cost_increase_pct": cost_pct,
                         "max_violation_pct": [100.0 * max(v.values()) for v in viol]},
            "violation_pct_by_group": worst}


def leave_duration_out(make_generator, data: TimingDataset, ssp_s: float, folder: str | Path) -> dict:
    """Model selection with no new solve: the entries of the duration ``ssp_s`` (an interior one)
    predicted by ``make_generator()`` fitted on the other durations (its neighbours then 2 grid
    steps apart: a harder test than the held-out midpoints), re-checked with that duration's OCP
    (:func:`evaluate_timing`, the entries' own optima as the reference), within the range the
    neighbouring durations cover. The model is saved to ``folder`` (for its size)."""
    s = float(ssp_s)
    if not data.durations_s[0] < s < data.durations_s[-1] or s not in data.durations_s:
        raise InputError(f"leave-one-duration-out needs an interior duration of {data.durations_s.tolist()}, got {s}")
    keep = data.ssp_s != s
    gen = make_generator().fit(data.step_length_m[keep], data.x[keep],
                               np.delete(data.breaks_m, int(np.flatnonzero(data.durations_s == s)[0]), axis=1),
                               ssp_s=data.ssp_s[keep])
    out = data.ssp_s == s
    lo, hi = gen.k_range(s)
    rows = out & (data.step_length_m >= lo - 1e-9) & (data.step_length_m <= hi + 1e-9)
    heldout = {"step_length_m": data.step_length_m[rows], "ssp_s": data.ssp_s[rows], "x": data.x[rows],
               "cost": data.cost[rows]}
    return evaluate_timing(gen, data, heldout, gen.save(folder), repeats=5)
