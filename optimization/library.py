"""Generation of the primitive library over step length (paper sec. IV, VIII).

The file format is :mod:`crunner_gym.primitives.library`'s.

:func:`generate` solves the grid by continuation: in contiguous chunks, one per
worker process, each warm-starting every step from its neighbour below; or, with
``bidirectional=True``, in two whole sweeps at once (one ascending, one
descending) keeping the cheaper solution at every step length, so an entry is
not stuck on a locally optimal branch that only continuation from one side
reaches (the metadata's ``sweep`` names the winner per entry); optionally it
then refines the intervals where the optima jump to another branch
(:func:`find_breaks`). It writes the file atomically (temp file in the same
folder, then ``os.replace``) and only when at least one step solved.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from pathlib import Path

import numpy as np

from crunner_gym.config import from_mapping, load_yaml
from crunner_gym.primitives.library import DEFAULT_LIBRARY, FORMAT, FORMAT_VERSION, find_breaks, write_library
from crunner_gym.primitives.ocp_config import DEFAULT_OCP_YAML, OcpConfig
from crunner_gym.robot.params import DEFAULT_ROBOT_YAML, RobotParams
from crunner_gym.sweep import Job, Runner, SweepOptions, job_id
from optimization.ocp import GROUPS, InfeasibleStepError, WalkingOCP

SOLVER_MEMORY_BYTES = 4.5e9    # what one worker's CasADi/IPOPT build takes (Ray schedules by it)


def _metadata(ocp, robot_map: dict, ocp_map: dict) -> dict:
    return {"format": FORMAT, "version": FORMAT_VERSION, "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "robot": robot_map, "ocp": ocp_map,
            "n_free": ocp.par.n_free, "n_full": ocp.par.n_full, "groups": list(GROUPS),
            "peaks": ["tau", "tau_m", "dtheta"],
            "units": {"step_length_m": "m", "cost": "N^2 m^2 s", "solve_time_s": "s"},
            "duration_s": ocp.cfg.duration_s, "ssp_s": ocp.cfg.timing.ssp_s}


def _solve_step(ocp, params: dict) -> dict:
    """Worker (a sweep job, the OCP its worker state): one step of a continuation chain,
    warm-started from ``x0`` (the OCP's simple guess when None)."""
    x0 = None if params["x0"] is None else np.asarray(params["x0"], float)
    try:
        return {"status": "ok", "solution": dataclasses.asdict(ocp.solve(params["k"], x0))}
    except InfeasibleStepError as exc:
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


def generate(step_lengths, path: str | Path = DEFAULT_LIBRARY, workers: int = 1, progress: bool = True,
             robot_yaml: str | Path = DEFAULT_ROBOT_YAML, ocp_yaml: str | Path | None = None,
             ocp_overrides: dict | None = None, bidirectional: bool = False, refine_breaks: int = 0,
             ray: str | None = None, resume: bool = False) -> dict:
    """Solve the OCP for every step length [m] and write the library of the feasible ones.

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
    if not ks or ks[0] < 0.0:
        raise ValueError(f"step lengths must be a non-empty list of values >= 0 m, got {step_lengths}")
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
    meta = _metadata(ocp, robot_map, ocp_map)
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
    written = write_library(path, meta, arrays)
    if not failed:
        sweep_file.unlink(missing_ok=True)
    return {"written": str(written), "solved": sorted(results), "infeasible": infeasible,
            "sweep": meta["sweep"], "failed": failed}
