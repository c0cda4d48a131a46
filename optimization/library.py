"""Generation of the primitive library over step length, over one or more durations (paper sec. IV, VIII).

The file format is :mod:`crunner_gym.primitives.library`'s; a library over durations is a
folder of such files (:class:`crunner_gym.primitives.grid.LibraryGrid`).

:func:`generate` makes either. Over one duration it solves the grid by continuation: in contiguous chunks, one per
worker process, each warm-starting every step from its neighbour below; or, with
``bidirectional=True``, in two whole sweeps at once (one ascending, one
descending) keeping the cheaper solution at every step length, so an entry is
not stuck on a locally optimal branch that only continuation from one side
reaches (the metadata's ``sweep`` names the winner per entry); optionally it
then refines the intervals where the optima jump to another branch
(:func:`find_breaks`). It writes the file atomically (temp file in the same
folder, then ``os.replace``) and only when at least one step solved. Over durations it walks
each duration's step lengths outward from k = 0 (:class:`Walk`), the k = 0 roots a
continuation in the duration, and writes ``frontier.json`` beside the files.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import gc
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crunner_gym.config import from_mapping, load_yaml
from crunner_gym.errors import InputError
from crunner_gym.io import write_text_atomic
from crunner_gym.paths import PRIMITIVE_LIBRARY
from crunner_gym.primitives.library import (FORMAT, FORMAT_VERSION, find_breaks, read_library,
                                            write_library)
from crunner_gym.primitives.ocp_config import DEFAULT_OCP_YAML, OcpConfig, with_ssp
from crunner_gym.robot.params import DEFAULT_ROBOT_YAML, RobotParams
from crunner_gym.sweep import Job, Outcome, Runner, SweepOptions, job_id
from optimization.ocp import GROUPS, InfeasibleStepError, WalkingOCP

SOLVER_MEMORY_BYTES = 4.5e9    # what one worker's CasADi/IPOPT build takes (Ray schedules by it)


def _metadata(ocp, robot_map: dict, ocp_map: dict) -> dict:
    return {"format": FORMAT, "version": FORMAT_VERSION,
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "robot": robot_map, "ocp": ocp_map,
            "n_free": ocp.par.n_free, "n_full": ocp.par.n_full, "groups": list(GROUPS),
            "peaks": ["tau", "tau_m", "dtheta"],
            "units": {"step_length_m": "m", "cost": "N^2 m^2 s", "solve_time_s": "s"},
            "duration_s": ocp.cfg.duration_s, "ssp_s": ocp.cfg.timing.ssp_s}


# IPOPT stopped from outside (an interrupt, the wall-time cap): no verdict on the step, so the
# job fails (retried once, then reported) instead of recording the step as infeasible
SOLVER_STOPPED = ("NonIpopt_Exception_Thrown", "Maximum_WallTime_Exceeded", "User_Requested_Stop")


class SolverStoppedError(RuntimeError):
    """IPOPT was stopped before it reached a verdict (:data:`SOLVER_STOPPED`)."""


def _solve_step(ocp, params: dict) -> dict:
    """Worker (a sweep job, the OCP its worker state): one step of a continuation chain,
    warm-started from ``x0`` (the OCP's simple guess when None)."""
    x0 = None if params["x0"] is None else np.asarray(params["x0"], float)
    try:
        return {"status": "ok", "solution": dataclasses.asdict(ocp.solve(params["k"], x0))}
    except InfeasibleStepError as exc:
        if exc.solver_status in SOLVER_STOPPED:
            raise SolverStoppedError(str(exc)) from exc
        return {"status": "infeasible", "message": str(exc)}


def _step_job(label: str, ks: list, x0, i: int, where: dict) -> Job:
    """Step ``i`` of the chain ``label`` over ``ks``; its follow-up is the next step, warm-started
    from this one's solution (or, where it was infeasible, from the same start)."""
    k = float(ks[i])
    job = Job(job_id(chain=label, start=float(ks[0]), k=k), _solve_step, {"chain": label, "k": k, "x0": x0})
    where[job.id] = (label, k, ks[i + 1:])

    def then(result):
        if i + 1 == len(ks):
            return []
        return [_step_job(label, ks, result["solution"]["x"] if result["status"] == "ok" else x0, i + 1, where)]

    job.then = then
    return job


def run_chains(runner: Runner, chains, results: dict, failures: dict) -> list:
    """Solve ``chains`` [(label, step lengths, warm start or None)] on ``runner`` (its worker
    state the OCP), each chain's steps in order, the chains in parallel; keep the cheaper
    solution per step length in ``results`` ({k: (label, solution dict)}), the messages of the
    infeasible ones in ``failures`` ({k: [...]}). Returns the jobs that failed (twice: an error,
    not an infeasible step; the rest of their chain is not solved). The solve step of
    :func:`generate` (tests replace it with a stand-in solver)."""
    where: dict = {}
    jobs = [_step_job(label, [float(k) for k in ks], None if x0 is None else np.asarray(x0, float).tolist(), 0,
                      where) for label, ks, x0 in chains if len(ks)]
    outcome = runner.run(jobs, total=sum(len(ks) for _, ks, _ in chains))
    for job_key, res in outcome.results.items():    # the jobs' order: the same merge on any backend
        label, k, _ = where[job_key]
        if res["status"] == "ok":
            if k not in results or res["solution"]["cost"] < results[k][1]["cost"]:
                results[k] = (label, res["solution"])
        else:
            failures.setdefault(k, []).append(f"{label}: {res['message']}")
    for f in outcome.failed:
        label, k, rest = where[f["id"]]
        for kk in (k, *rest):
            failures.setdefault(kk, []).append(f"{label}: not solved ({'' if kk == k else 'chain stopped at '}"
                                               f"job {f['id']}: {f['error']})")
    return outcome.failed


def make_ocp(robot_map: dict, ocp_map: dict) -> WalkingOCP:
    """The OCP of a robot and an OCP configuration given as YAML mappings (validated)."""
    return WalkingOCP(from_mapping(RobotParams, robot_map, "robot"), from_mapping(OcpConfig, ocp_map, "ocp"))


def generate(step_lengths, path: str | Path = PRIMITIVE_LIBRARY, durations_s=None, workers: int | None = None,
             progress: bool = True, robot_yaml: str | Path = DEFAULT_ROBOT_YAML, ocp_yaml: str | Path | None = None,
             ocp_overrides: dict | None = None, bidirectional: bool = False, refine_breaks: int = 0,
             ray: str | None = None, resume: bool = False, write_only: bool = False) -> dict:
    """The primitive library: over one duration (``durations_s`` None: the OCP YAML's) the
    optima on the grid ``step_lengths`` [m] written to the file ``path``
    (:func:`_generate_grid`); over the single-support durations ``durations_s`` [s] one file
    per duration in the folder ``path``, each duration's step lengths walked outward from 0 by
    ``step_lengths``, a :class:`Walk` (:func:`_generate_walks`). ``workers`` defaults to 1 over
    one duration, 2 over durations; ``bidirectional`` and ``refine_breaks`` are the grid's,
    ``write_only`` the walks'. Returns what the one called returns."""
    over_durations = durations_s is not None
    if over_durations != isinstance(step_lengths, Walk) or (over_durations and (bidirectional or refine_breaks)) \
            or (write_only and not over_durations):
        raise InputError("the library over durations_s takes step_lengths as a Walk (and write_only), one over "
                         "one duration a grid of step lengths (and bidirectional, refine_breaks)")
    if over_durations:
        return _generate_walks(durations_s, path, step_lengths, 2 if workers is None else workers, progress,
                               robot_yaml, ocp_yaml, ocp_overrides, ray, resume, write_only)
    return _generate_grid(step_lengths, path, 1 if workers is None else workers, progress, robot_yaml, ocp_yaml,
                          ocp_overrides, bidirectional, refine_breaks, ray, resume)


def _generate_grid(step_lengths, path: str | Path, workers: int, progress: bool, robot_yaml: str | Path,
                   ocp_yaml: str | Path | None, ocp_overrides: dict | None, bidirectional: bool, refine_breaks: int,
                   ray: str | None, resume: bool) -> dict:
    """Solve the OCP for every step length [m] (k < 0: backward steps) and write the library of
    the feasible ones.

    ``bidirectional``: an ascending and a descending sweep over the whole grid in two
    processes (``workers`` is then ignored), the cheaper solution per step length kept.
    ``refine_breaks``: that many rounds of adding the midpoint of every interval where the
    optima jump to another branch (:func:`find_breaks`), solved from both neighbours, so the
    jump narrows (it does not go away: it is a change of branch, not a lack of samples).

    ``ocp_overrides``: top-level keys replacing those of the OCP YAML (e.g. ``{"actuation":
    "rigid"}``); the metadata stores the mapping actually used.

    The solves run as a sweep (:mod:`crunner_gym.sweep`), one job per step, each chain's steps
    in order: in ``workers`` local processes (2 with ``bidirectional``; 1: in this process), or
    with ``ray`` (``"auto"``, ``"local"`` or an address) on Ray actors, as many as the cluster
    has CPUs and chains run at once. Each worker builds the OCP's solver once (about 60 s,
    4 GB), for all the jobs it gets, the refinement rounds' too. Every result goes into
    ``<library stem>.sweep.json`` beside ``path`` as it arrives; ``resume`` takes the finished
    ones from there (same grid and configuration); the file is removed once the library is
    written with no job failed.

    Returns {"written": path or None, "solved": [...], "infeasible": {k: message},
    "sweep": {k: the sweep or refinement whose solution was kept}, "failed": [the jobs that
    raised twice, with their parameters]}."""

    robot_map = load_yaml(robot_yaml)
    ocp_map = {**load_yaml(ocp_yaml or DEFAULT_OCP_YAML), **(ocp_overrides or {})}
    ocp = make_ocp(robot_map, ocp_map)          # validates both before any work
    ks = sorted(float(k) for k in step_lengths)
    if not ks or not np.all(np.isfinite(ks)):
        raise InputError(f"step lengths must be a non-empty list of finite values [m] (k < 0: backward "
                         f"steps), got {step_lengths}")
    if bidirectional:
        chains = [("up", ks, None), ("down", ks[::-1], None)]
    else:
        workers = max(1, min(int(workers), len(ks)))
        chains = [("up", list(c), None) for c in np.array_split(ks, workers)]
    results, failures, failed = {}, {}, []
    path = Path(path)
    sweep_file = path.with_name(f"{path.stem}.sweep.json")
    options = SweepOptions(workers=None if ray is not None else len(chains), ray=ray, resume=resume,
                           progress=progress)
    context = {"robot": robot_map, "ocp": ocp_map, "grid": ks, "bidirectional": bool(bidirectional)}
    with Runner(options, state=functools.partial(make_ocp, robot_map, ocp_map), results=sweep_file,
                context=context, desc="primitives", unit="solve",
                ray_options={"memory": SOLVER_MEMORY_BYTES}) as runner:
        failed += run_chains(runner, chains, results, failures)
        for _ in range(refine_breaks):
            solved = sorted(results)
            breaks = find_breaks(solved, [results[k][1]["x"] for k in solved]) if len(solved) > 3 else []
            if not len(breaks):
                break
            chains = []
            for b in breaks:
                i = int(np.searchsorted(solved, b)) - 1
                k = round(float(b), 9)           # a clean midpoint: 0.3375, not 0.33749999999999997
                chains += [("refine-up", [k], results[solved[i]][1]["x"]),
                           ("refine-down", [k], results[solved[i + 1]][1]["x"])]
            failed += run_chains(runner, chains, results, failures)
    infeasible = {k: "; ".join(msgs) for k, msgs in failures.items() if k not in results}
    if not results:
        if not failed:
            sweep_file.unlink(missing_ok=True)
        return {"written": None, "solved": [], "infeasible": infeasible, "sweep": {}, "failed": failed}
    meta, written = _write_entries(path, ocp, robot_map, ocp_map, results, infeasible)
    if not failed:
        sweep_file.unlink(missing_ok=True)
    return {"written": str(written), "solved": sorted(results), "infeasible": infeasible,
            "sweep": meta["sweep"], "failed": failed}


def _write_entries(path: Path, ocp, robot_map: dict, ocp_map: dict, results: dict, infeasible: dict,
                   extra_meta: dict | None = None):
    """Write the library of ``results`` ({k: (sweep label, solution dict)}) with the
    ``infeasible`` messages ({k: text}) and ``extra_meta`` in its metadata; (metadata, path)."""
    meta = {**_metadata(ocp, robot_map, ocp_map), **(extra_meta or {})}
    sols = [results[k][1] for k in sorted(results)]
    groups = meta["groups"]
    arrays = {"step_length_m": [s["step_length_m"] for s in sols], "x": [s["x"] for s in sols],
              "controls": [s["controls"] for s in sols], "cost": [s["cost"] for s in sols],
              "max_violation": [s["max_violation"] for s in sols],
              "margins": [[s["margins"][g] for g in groups] for s in sols],
              "peaks": [[s["peaks"][p] for p in meta["peaks"]] for s in sols],
              "iterations": [s["iterations"] for s in sols], "solve_time_s": [s["solve_time_s"] for s in sols],
              "backoff": [s["backoff"] for s in sols]}
    meta["infeasible"] = {f"{k:.5f}": msg for k, msg in sorted(infeasible.items())}
    meta["sweep"] = {f"{k:.5f}": results[k][0] for k in sorted(results)}
    return meta, write_library(path, meta, arrays)


# ---- the library over step length x single-support duration --------------------------------
FRONTIER_FORMAT = "crunner-timing-frontier"
FRONTIER_VERSION = 1


def duration_file(folder: str | Path, ssp_s: float) -> Path:
    """The library of single-support duration ``ssp_s`` [s] in a timing folder: ``ssp_0.40.npz``."""
    return Path(folder) / f"ssp_{ssp_s:.2f}.npz"


def duration_mapping(ocp_map: dict, ssp_s: float) -> dict:
    """The OCP YAML mapping ``ocp_map`` for single-support duration ``ssp_s`` [s]: the timing,
    knot interval and solve grid of :func:`~crunner_gym.primitives.ocp_config.with_ssp` (the
    whole step time-scaled, double support included: dsp = ssp / 3 with the default 0.6 / 0.2),
    every other key as it is. What the library file of that duration stores."""
    cfg = with_ssp(from_mapping(OcpConfig, ocp_map, "ocp"), ssp_s)
    out = copy.deepcopy(ocp_map)
    out["timing"] = {"ssp_s": cfg.timing.ssp_s, "dsp_s": cfg.timing.dsp_s}
    out["spline"] = {**out["spline"], "knot_interval_s": cfg.spline.knot_interval_s}
    out["grid"] = {**out["grid"], "solve_dt_s": cfg.grid.solve_dt_s}
    return out


class SolverCache:
    """A timing-sweep worker's state: the OCP of one single-support duration at a time, rebuilt
    (about 60 s, 4 GB; the old one freed first) when a job of another duration comes."""

    def __init__(self, robot_map: dict, ocp_map: dict):
        self.robot_map, self.ocp_map = robot_map, ocp_map
        self.ssp_s, self._ocp = None, None

    def ocp(self, ssp_s: float) -> WalkingOCP:
        if self.ssp_s != ssp_s:
            self._ocp = None
            gc.collect()
            self._ocp = make_ocp(self.robot_map, duration_mapping(self.ocp_map, ssp_s))
            self.ssp_s = ssp_s
        return self._ocp


def _solve_timed(cache: SolverCache, params: dict) -> dict:
    """Worker of the timing sweep: :func:`_solve_step` on the OCP of ``params["ssp_s"]``."""
    return _solve_step(cache.ocp(params["ssp_s"]), params)


@dataclass(frozen=True)
class Walk:
    """How a timing sweep walks the step lengths of one duration: from k = 0 outward in both
    directions by ``spacing_m``, each step warm-started from the last feasible one, up to
    ``max_step_m`` and down to ``min_step_m``; at the first infeasible k of a direction it stops
    after ``refine`` bisections between that k and the last feasible one (the frontier to
    spacing / 2^refine). With ``reverse_backward`` only the forward direction is solved and each
    backward step -k (down to ``min_step_m``) is the time reversal of the forward optimum at k
    (:meth:`optimization.ocp.WalkingOCP.time_reversed`), checked on the fine grid: the forward
    frontier mirrored."""

    spacing_m: float = 0.05
    max_step_m: float = 0.7
    min_step_m: float = -0.7
    refine: int = 0
    # the backward steps as the time reversals of the forward optima (exact: the OCP is
    # invariant under it, WalkingOCP.time_reversed; a solved k = -0.05 ... -0.15 m matched it
    # to 5e-7), re-checked on the fine grid, instead of a backward continuation
    reverse_backward: bool = True

    def __post_init__(self):
        if not (self.spacing_m > 0 and self.min_step_m <= 0.0 <= self.max_step_m and self.refine >= 0):
            raise InputError(f"step-length walk needs spacing > 0, min_step <= 0 <= max_step and refine >= 0, got "
                             f"spacing {self.spacing_m}, min_step {self.min_step_m}, max_step {self.max_step_m}, "
                             f"refine {self.refine}")

    def limit(self, direction: int) -> float:
        return self.max_step_m if direction > 0 else self.min_step_m

    def jobs_per_duration(self) -> int:
        """An upper bound on the solves per duration (the progress bar's total)."""
        n = int(round(self.max_step_m / self.spacing_m)) + int(round(-self.min_step_m / self.spacing_m))
        return 1 + n + 2 * self.refine


def _walk_job(ssp_s: float, walk: Walk, direction: int, k: float, x0, good: tuple | None, bad: float | None,
              level: int, where: dict, next_roots: tuple = ()) -> Job:
    """The solve of step length ``k`` at ``ssp_s`` in ``direction`` (0: the duration's root,
    k = 0), warm start ``x0``; ``good`` (k, x) the last feasible step of the direction, ``bad`` its
    first infeasible k once found (then this is bisection ``level``). Its follow-ups: see
    :class:`Walk`; a root's also the root of the next duration of ``next_roots`` (continuation
    in the duration: warm-started from this root's x, or from this one's start if infeasible)."""
    k = round(float(k), 9)
    label = {0: "zero", 1: "up", -1: "down"}[direction]
    job = Job(job_id(ssp=ssp_s, chain=label, k=k), _solve_timed, {"ssp_s": ssp_s, "k": k, "x0": x0})
    where[job.id] = (ssp_s, label, k)

    def then(result):
        ok = result["status"] == "ok"
        x = result["solution"]["x"] if ok else None
        if direction == 0:
            walks = [_walk_job(ssp_s, walk, d, d * walk.spacing_m, x, (k, x), None, 0, where)
                     for d in ((1,) if walk.reverse_backward else (1, -1))
                     if ok and d * walk.limit(d) >= walk.spacing_m - 1e-9]
            roots = [_walk_job(next_roots[0], walk, 0, 0.0, x if ok else x0, None, None, 0, where,
                               next_roots[1:])] if next_roots else []
            return walks + roots
        g, b = ((k, x), bad) if ok else (good, k if bad is None else min(bad, k, key=abs))
        if b is None:                                   # still walking outward
            nxt = k + direction * walk.spacing_m
            if abs(nxt) > abs(walk.limit(direction)) + 1e-9:
                return []
            return [_walk_job(ssp_s, walk, direction, nxt, x, g, None, 0, where)]
        if level >= walk.refine:
            return []
        return [_walk_job(ssp_s, walk, direction, 0.5 * (g[0] + b), g[1], g, b, level + 1, where)]

    job.then = then
    return job


def root_jobs(durations_s: list, walk: Walk, base_ssp_s: float, where: dict) -> list[Job]:
    """The k = 0 roots: the duration nearest ``base_ssp_s`` (the OCP YAML's) from the OCP's simple
    guess, then outward in duration (shorter ones in decreasing, longer in increasing order), each
    warm-started from its neighbour's k = 0 optimum (x is a function of the phase, the same
    parameters at every duration): the simple guess of a much faster step does not converge."""
    d = sorted(durations_s)
    i = int(np.argmin([abs(v - base_ssp_s) for v in d]))
    shorter, longer = tuple(reversed(d[:i])), tuple(d[i + 1:])
    first = _walk_job(d[i], walk, 0, 0.0, None, None, None, 0, where)
    first_then = first.then

    def then(result):
        x = result["solution"]["x"] if result["status"] == "ok" else None
        out = first_then(result)
        return out + [_walk_job(c[0], walk, 0, 0.0, x, None, None, 0, where, c[1:]) for c in (shorter, longer) if c]

    first.then = then
    return [first]


def _generate_walks(durations_s, folder: str | Path, walk: Walk, workers: int, progress: bool,
                    robot_yaml: str | Path, ocp_yaml: str | Path | None, ocp_overrides: dict | None,
                    ray: str | None, resume: bool, write_only: bool) -> dict:
    """The library over step length x single-support duration: per duration in ``durations_s`` [s] an ordinary library file :func:`duration_file` of the OCP
    :func:`duration_mapping` (the whole step time-scaled by ssp / 0.6, so every primitive has
    the same parameters and knots per phase), its step lengths walked by :class:`Walk` (k < 0:
    backward steps), then ``frontier.json`` beside them (:func:`frontier`).

    The solves run as one sweep (:mod:`crunner_gym.sweep`) on ``workers`` processes, each
    holding the solver of one duration at a time (:class:`SolverCache`): a chain of a duration
    stays on the worker that built its solver, and a worker rebuilds only when it goes on to
    another duration. Progress and results go to ``timing.sweep.json`` in ``folder`` as they
    arrive; ``resume`` takes the finished solves from there (same settings); it is removed
    when every file is written with no job failed. ``write_only``: solve nothing, write the
    files of what the results file holds (a duration whose walk is unfinished is marked
    ``walk_complete: false`` in its metadata and the frontier; the results file stays).

    Returns {"written": [paths], "frontier": the frontier mapping, "failed": [jobs that raised
    twice], "solve_time_s": {ssp: [per solve]}, "infeasible": {ssp: {k: message}}}."""
    durations = sorted({round(float(d), 6) for d in durations_s})
    if not durations or not all(np.isfinite(d) and d > 0 for d in durations):
        raise InputError(f"durations must be a non-empty list of positive single-support times [s], "
                         f"got {list(durations_s)}")
    names = [duration_file(folder, d).name for d in durations]
    if len(set(names)) != len(names):
        raise InputError(f"durations {durations} do not differ at 0.01 s: their files would coincide")
    robot_map = load_yaml(robot_yaml)
    ocp_map = {**load_yaml(ocp_yaml or DEFAULT_OCP_YAML), **(ocp_overrides or {})}
    for d in durations:                          # validates every duration's OCP before any work
        from_mapping(OcpConfig, duration_mapping(ocp_map, d), "ocp")
    folder = Path(folder)
    where: dict = {}
    jobs = root_jobs(durations, walk, float(ocp_map["timing"]["ssp_s"]), where)
    context = {"robot": robot_map, "ocp": ocp_map, "durations_s": durations, "walk": dataclasses.asdict(walk)}
    options = SweepOptions(workers=None if ray is not None else max(1, int(workers)), ray=ray, resume=resume,
                           progress=progress)
    sweep_file = folder / "timing.sweep.json"
    if write_only:
        outcome, unfinished = _replay(jobs, sweep_file, context)
    else:
        with Runner(options, state=functools.partial(SolverCache, robot_map, ocp_map), results=sweep_file,
                    context=context, desc="timing primitives", unit="solve",
                    ray_options={"memory": SOLVER_MEMORY_BYTES}) as runner:
            outcome, unfinished = runner.run(jobs, total=len(durations) * walk.jobs_per_duration()), set()
    per = {d: ({}, {}) for d in durations}
    for job_key, res in outcome.results.items():
        d, label, k = where[job_key]
        solved, infeasible = per[d]
        if res["status"] == "ok":
            solved[k] = (label, res["solution"])
        else:
            infeasible[k] = f"{label}: {res['message']}"
    for f in outcome.failed:
        d, label, k = where[f["id"]]
        per[d][1][k] = f"{label}: not solved (job {f['id']}: {f['error']})"
    written, times, messages = [], {}, {}
    for d in durations:
        solved, infeasible = per[d]
        mapping = duration_mapping(ocp_map, d)
        ocp = WalkingOCP(from_mapping(RobotParams, robot_map, "robot"), from_mapping(OcpConfig, mapping, "ocp"))
        if walk.reverse_backward:
            add_reversed(ocp, walk, solved, infeasible)
        messages[f"{d:.2f}"] = {f"{k:.4f}": m for k, m in sorted(infeasible.items())}
        if solved:
            extra = {"walk_complete": d not in {where[i][0] for i in unfinished}}
            written.append(str(_write_entries(duration_file(folder, d), ocp, robot_map, mapping, solved, infeasible,
                                              extra)[1]))
            times[f"{d:.2f}"] = [solved[k][1]["solve_time_s"] for k in sorted(solved) if solved[k][0] != "reversed"]
    front = write_frontier(folder, {f"{d:.2f}": per[d][1].get(0.0, "not solved") for d in durations
                                    if not per[d][0]}) if written else None
    if not outcome.failed and not unfinished:
        sweep_file.unlink(missing_ok=True)
    return {"written": written, "frontier": front, "failed": outcome.failed, "solve_time_s": times,
            "infeasible": messages}


def _replay(jobs: list[Job], sweep_file: Path, context: dict) -> tuple[Outcome, set]:
    """The finished results of ``jobs`` and of the follow-ups they make, from the results file
    (an :class:`Outcome`), and the ids of the jobs not finished there."""
    if not sweep_file.exists():
        raise InputError(f"{sweep_file}: no results file to write the library from")
    # a resumed Runner loads (and checks the settings of) the results file; nothing runs
    done = Runner(SweepOptions(workers=1, resume=True, progress=False), results=sweep_file, context=context).finished
    results, unfinished, queue = {}, set(), list(jobs)
    while queue:
        job = queue.pop(0)
        if job.id not in done:
            unfinished.add(job.id)
            continue
        results[job.id] = done[job.id]
        queue[:0] = job.then(done[job.id]) if job.then is not None else []
    return Outcome(results=results, failed=[]), unfinished


def add_reversed(ocp: WalkingOCP, walk: Walk, solved: dict, infeasible: dict) -> None:
    """Add to ``solved`` ({k: (label, solution dict)}) the backward steps -k >= ``walk.min_step_m``
    as the time reversals of the forward optima at k (label ``reversed``, no IPOPT iterations),
    each checked on the fine grid; to ``infeasible`` the reversal of the first infeasible forward
    k, and any reversal that fails the check (not expected: the symmetry is exact)."""
    tol = ocp.cfg.grid.check_tol
    for k in sorted(kk for kk in solved if 0.0 < kk <= -walk.min_step_m + 1e-9):
        label, sol = solved[k]
        x = ocp.time_reversed(np.asarray(sol["controls"], float), k)
        controls = ocp.par.full(x, -k)
        margins, figs = ocp.check(controls)
        violation = max(0.0, -min(margins.values()))
        if violation > tol:
            infeasible[-k] = f"reversed: the time reversal of the optimum at {k} m violates by {violation:.3g}"
            continue
        solved[-k] = ("reversed", {"step_length_m": -k, "x": x.tolist(), "controls": controls.tolist(),
                                   "cost": figs["cost"], "iterations": 0, "solve_time_s": 0.0,
                                   "status": "time_reversed", "max_violation": violation, "margins": margins,
                                   "peaks": figs["peaks"], "backoff": sol["backoff"]})
    for k in sorted(kk for kk in infeasible if 0.0 < kk <= -walk.min_step_m + 1e-9):
        infeasible.setdefault(-k, f"reversed: the time reversal of an infeasible step ({infeasible[k]})")


def frontier(folder: str | Path) -> dict:
    """The feasibility frontier of a timing folder, from its ``ssp_*.npz`` files: per duration
    (key ``"0.40"``) ssp_s, dsp_s, duration_s, the solved step lengths, the longest feasible
    forward (``k_max_m``) and backward (``k_min_m``) step and the step lengths found infeasible
    (``infeasible_m``: the first beyond the frontier in each direction, and the bisections);
    ``walk_complete`` false where the walk was not finished (the frontier then a lower bound)."""
    out = {}
    for path in sorted(Path(folder).glob("ssp_*.npz")):
        meta, data = read_library(path)
        ks = sorted(float(k) for k in data["step_length_m"])
        ssp = float(meta["ocp"]["timing"]["ssp_s"])
        out[f"{ssp:.2f}"] = {"file": path.name, "ssp_s": ssp, "dsp_s": float(meta["ocp"]["timing"]["dsp_s"]),
                             "duration_s": float(meta["duration_s"]), "solved_m": ks,
                             "k_max_m": max(ks), "k_min_m": min(ks),
                             "walk_complete": bool(meta.get("walk_complete", True)),
                             "infeasible_m": sorted(float(k) for k in meta.get("infeasible", {}))}
    return {"format": FRONTIER_FORMAT, "version": FRONTIER_VERSION, "durations": out}


def write_frontier(folder: str | Path, no_feasible_step: dict | None = None) -> dict:
    """:func:`frontier` of ``folder`` written to ``frontier.json`` there (atomically), with
    ``no_feasible_step`` ({"0.40": why}): the durations without a file, where even k = 0 failed."""
    front = {**frontier(folder), "no_feasible_step": dict(no_feasible_step or {})}
    write_text_atomic(json.dumps(front, indent=1), Path(folder) / "frontier.json")
    return front
