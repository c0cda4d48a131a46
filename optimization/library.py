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
import multiprocessing as mp
import queue as queue_module
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from crunner_gym.config import from_mapping, load_yaml
from crunner_gym.primitives.library import DEFAULT_LIBRARY, FORMAT, FORMAT_VERSION, find_breaks, write_library
from crunner_gym.primitives.ocp_config import DEFAULT_OCP_YAML, OcpConfig
from crunner_gym.robot.params import DEFAULT_ROBOT_YAML, RobotParams
from optimization.ocp import GROUPS, InfeasibleStepError, WalkingOCP

def _metadata(ocp, robot_map: dict, ocp_map: dict) -> dict:
    return {"format": FORMAT, "version": FORMAT_VERSION, "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "robot": robot_map, "ocp": ocp_map,
            "n_free": ocp.par.n_free, "n_full": ocp.par.n_full, "groups": list(GROUPS),
            "peaks": ["tau", "tau_m", "dtheta"],
            "units": {"step_length_m": "m", "cost": "N^2 m^2 s", "solve_time_s": "s"},
            "duration_s": ocp.cfg.duration_s, "ssp_s": ocp.cfg.timing.ssp_s}


def _solve_chain(args) -> None:
    """Worker: solve step lengths in the chain's order, each warm-started from the previous
    (the first from ``x0``, or the OCP's simple guess when None)."""
    chain, x0, label, robot_map, ocp_map, queue = args
    ocp = make_ocp(robot_map, ocp_map)
    for k in chain:
        try:
            sol = ocp.solve(k, x0)
            x0 = sol.x
            queue.put(("ok", k, label, dataclasses.asdict(sol)))
        except InfeasibleStepError as exc:
            queue.put(("infeasible", k, label, str(exc)))


def run_chains(chains, robot_map: dict, ocp_map: dict, results: dict, failures: dict, bar) -> None:
    """Solve ``chains`` [(label, step lengths, warm start or None)], one process each; keep the
    cheaper solution per step length in ``results`` ({k: (label, solution dict)}). The solve
    step of :func:`generate` (tests replace it with a stand-in solver)."""
    ctx = mp.get_context("spawn")
    queue = ctx.Manager().Queue()
    with ctx.Pool(len(chains)) as pool:
        pending = pool.map_async(_solve_chain, [(ks, x0, label, robot_map, ocp_map, queue)
                                                for label, ks, x0 in chains])
        for _ in range(sum(len(ks) for _, ks, _ in chains)):
            while True:
                try:
                    status, k, label, payload = queue.get(timeout=1.0)
                    break
                except queue_module.Empty:
                    if pending.ready():
                        pending.get()          # re-raises a worker's unexpected error
            if status == "ok" and (k not in results or payload["cost"] < results[k][1]["cost"]):
                results[k] = (label, payload)
            elif status != "ok":
                failures.setdefault(k, []).append(f"{label}: {payload}")
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"k={k:.4f} {label} {status}")
        pending.get()


def make_ocp(robot_map: dict, ocp_map: dict) -> WalkingOCP:
    """The OCP of a robot and an OCP configuration given as YAML mappings (validated)."""
    return WalkingOCP(from_mapping(RobotParams, robot_map, "robot"), from_mapping(OcpConfig, ocp_map, "ocp"))


def generate(step_lengths, path: str | Path = DEFAULT_LIBRARY, workers: int = 1, progress: bool = True,
             robot_yaml: str | Path = DEFAULT_ROBOT_YAML, ocp_yaml: str | Path | None = None,
             ocp_overrides: dict | None = None, bidirectional: bool = False, refine_breaks: int = 0) -> dict:
    """Solve the OCP for every step length [m] and write the library of the feasible ones.

    ``bidirectional``: an ascending and a descending sweep over the whole grid in two
    processes (``workers`` is then ignored), the cheaper solution per step length kept.
    ``refine_breaks``: that many rounds of adding the midpoint of every interval where the
    optima jump to another branch (:func:`find_breaks`), solved from both neighbours, so the
    jump narrows (it does not go away: it is a change of branch, not a lack of samples).

    ``ocp_overrides``: top-level keys replacing those of the OCP YAML (e.g. ``{"actuation":
    "rigid"}``); the metadata stores the mapping actually used.
    Returns {"written": path or None, "solved": [...], "infeasible": {k: message},
    "sweep": {k: the sweep or refinement whose solution was kept}}."""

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
    results, failures = {}, {}
    bar = None
    if progress:
        bar = tqdm(total=sum(len(c) for _, c, _ in chains), desc="primitives", unit="solve")
    run_chains(chains, robot_map, ocp_map, results, failures, bar)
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
        if bar is not None:
            bar.total += len(chains)
        run_chains(chains, robot_map, ocp_map, results, failures, bar)
    if bar is not None:
        bar.close()
    infeasible = {k: "; ".join(msgs) for k, msgs in failures.items() if k not in results}
    if not results:
        return {"written": None, "solved": [], "infeasible": infeasible, "sweep": {}}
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
    return {"written": str(written), "solved": sorted(results), "infeasible": infeasible,
            "sweep": meta["sweep"]}
