"""The sweep runner (:mod:`crunner_gym.sweep`): the same results in this process, on a local
process pool and on a local 2-CPU Ray; a failing job retried once, then reported; an interrupted
or killed sweep resumed without redoing finished jobs; worker state built once per worker; the
OCP continuation chains and the push-recovery grid on it."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from crunner_gym.errors import InputError
from crunner_gym.sweep import ATTEMPTS, Job, Runner, SweepOptions, job_id, run_jobs

TESTS = Path(__file__).resolve().parent


# --- cheap jobs (top-level: pickled by name; the workers import this module) -----------------

def _log(params: dict) -> int:
    """Append the job's id to its log file; how many times it had run before."""
    path = params.get("log")
    if path is None:
        return 0
    before = Path(path).read_text().split().count(params["name"]) if Path(path).exists() else 0
    with open(path, "a") as f:
        f.write(params["name"] + "\n")
    return before


def seeded(params: dict) -> dict:
    """A seeded numpy computation (and the failures the tests ask for)."""
    before = _log(params)
    if params.get("sleep_s"):
        time.sleep(params["sleep_s"])
    if params.get("interrupt"):
        raise KeyboardInterrupt
    if params.get("die") == "once" and before == 0:
        os._exit(3)                        # the worker process dies (as when killed for memory)
    if params.get("fail") == "always" or (params.get("fail") == "once" and before == 0):
        raise ValueError(f"job {params['name']} fails on purpose")
    rng = np.random.default_rng(params["seed"])
    return {"mean": rng.normal(size=1000).mean(), "draws": rng.integers(0, 100, 3), "name": params["name"]}


def with_state(state: dict, params: dict) -> dict:
    return {"pid": state["pid"], "seed": params["seed"]}


def build_state(log: str) -> dict:
    with open(log, "a") as f:
        f.write(f"{os.getpid()}\n")
    return {"pid": os.getpid()}


def _jobs(n: int, log=None, extra: dict | None = None) -> list[Job]:
    jobs = []
    for s in range(n):
        name = job_id(seed=s)
        params = {"seed": s, "name": name, "log": None if log is None else str(log)}
        params.update((extra or {}).get(s, {}))
        jobs.append(Job(name, seeded, params))
    return jobs


def _runs(log: Path) -> list[str]:
    return log.read_text().split() if log.exists() else []


@pytest.fixture(scope="module")
def ray_local():
    """A local Ray with 2 CPUs, as CI has; its workers import this module."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join([str(TESTS), *sys.path[1:]])}})
    yield ray
    ray.shutdown()


# --- the runner -----------------------------------------------------------------------------

def test_job_ids_are_stable_and_readable():
    assert job_id(controller="mpc", impulse_Ns=-0.0, phase=0.4, trial=np.int64(1)) == \
        "controller=mpc,impulse_Ns=0.0,phase=0.4,trial=1"
    assert job_id(chain="up", ks=[0.0, 0.025], x0=None, ok=True) == "chain=up,ks=[0.0;0.025],x0=null,ok=true"
    with pytest.raises(ValueError, match="two jobs"):
        run_jobs(_jobs(2) + _jobs(1), SweepOptions(workers=1, progress=False))
    with pytest.raises(InputError, match="--workers"):
        SweepOptions(workers=0)


def test_process_pool_gives_the_results_of_this_process(tmp_path):
    inline = run_jobs(_jobs(6), SweepOptions(workers=1, progress=False), results=tmp_path / "a.json")
    pool = run_jobs(_jobs(6), SweepOptions(workers=2, progress=False), results=tmp_path / "b.json")
    assert list(inline.results) == [j.id for j in _jobs(6)]          # the jobs' order
    assert json.dumps(pool.results) == json.dumps(inline.results)    # to the last digit
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    assert isinstance(inline.results["seed=0"]["draws"], list)       # the results file's form


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_job_is_retried_once_then_reported(tmp_path, workers, capsys):
    log = tmp_path / "runs.log"
    jobs = _jobs(4, log, {1: {"fail": "once"}, 2: {"fail": "always"}})
    out = run_jobs(jobs, SweepOptions(workers=workers, progress=False), results=tmp_path / "r.json")
    runs = _runs(log)
    assert runs.count("seed=1") == 2 and runs.count("seed=2") == ATTEMPTS and runs.count("seed=0") == 1
    assert list(out.results) == ["seed=0", "seed=1", "seed=3"]
    [failed] = out.failed
    assert failed["id"] == "seed=2" and failed["attempts"] == 2 and failed["params"]["seed"] == 2
    assert failed["error"] == "ValueError: job seed=2 fails on purpose"
    saved = json.loads((tmp_path / "r.json").read_text())
    assert saved["failed"] == [failed] and sorted(saved["results"]) == ["seed=0", "seed=1", "seed=3"]
    assert "seed=2 failed" in capsys.readouterr().err              # said when it happens
    # a resumed run takes the three finished results and tries the failed job again
    again = run_jobs(jobs, SweepOptions(workers=1, resume=True, progress=False), results=tmp_path / "r.json")
    assert (again.reused, again.ran) == (3, 2) and len(again.failed) == 1


def test_worker_state_is_built_once_per_worker(tmp_path):
    import functools

    log = tmp_path / "builds.log"
    jobs = [Job(job_id(seed=s), with_state, {"seed": s}) for s in range(8)]
    with Runner(SweepOptions(workers=2, progress=False), state=functools.partial(build_state, str(log))) as r:
        first = r.run(jobs)
        second = r.run([Job(job_id(seed=s), with_state, {"seed": s}) for s in range(8, 12)])  # the same workers
    builds = [int(p) for p in log.read_text().split()]
    assert 1 <= len(builds) <= 2 and len(set(builds)) == len(builds)
    assert {res["pid"] for res in (*first.results.values(), *second.results.values())} <= set(builds)


@pytest.mark.parametrize("workers", [1, 2])
def test_an_interrupted_sweep_resumes_without_redoing_finished_jobs(tmp_path, workers):
    """Job 3 stops the sweep (as Ctrl-C would; on the pool, in a worker); the resumed sweep runs
    only what had not finished."""
    log, results = tmp_path / "runs.log", tmp_path / "r.json"
    with pytest.raises(KeyboardInterrupt):
        run_jobs(_jobs(6, log, {3: {"interrupt": True}}), SweepOptions(workers=workers, progress=False),
                 results=results)
    finished = sorted(json.loads(results.read_text())["results"])
    assert "seed=3" not in finished and (workers > 1 or finished == ["seed=0", "seed=1", "seed=2"])
    out = run_jobs(_jobs(6, log), SweepOptions(workers=2, resume=True, progress=False), results=results)
    assert (out.reused, out.ran) == (len(finished), 6 - len(finished))
    runs = _runs(log)
    assert all(runs.count(i) == 1 for i in finished) and runs.count("seed=3") == 2
    fresh = run_jobs(_jobs(6), SweepOptions(workers=1, progress=False))
    assert json.dumps(out.results) == json.dumps(fresh.results)


def test_a_worker_that_dies_breaks_nothing_but_its_jobs_attempt(tmp_path):
    """A worker process killed mid-job (out of memory, a crash): the pool is replaced, the jobs
    it held run again, the rest go on; every result equals the in-process one."""
    log = tmp_path / "log.txt"

    def jobs(die: bool) -> list[Job]:
        return [Job(job_id(name=f"j{i}"), seeded, {"name": f"j{i}", "seed": i, "log": str(log), "sleep_s": 0.05 * (i % 3),
                                                   **({"die": "once"} if die and i == 2 else {})})
                for i in range(10)]

    here = run_jobs(jobs(False), SweepOptions(workers=1, progress=False), results=tmp_path / "here.json")
    log.unlink()
    pool = run_jobs(jobs(True), SweepOptions(workers=2, progress=False), results=tmp_path / "pool.json")
    assert pool.failed == [] and here.failed == []
    assert json.dumps(pool.results, sort_keys=True, default=str) == json.dumps(here.results, sort_keys=True,
                                                                               default=str)
    assert log.read_text().split().count("j2") == 2


def test_a_killed_sweep_resumes_without_redoing_finished_jobs(tmp_path):
    """SIGKILL mid-sweep (no handler runs): the results file holds what had finished."""
    log, results = tmp_path / "runs.log", tmp_path / "r.json"
    code = (f"import sys; sys.path.insert(0, {str(TESTS)!r})\n"
            "from test_sweep import _jobs, run_jobs, SweepOptions\n"
            f"run_jobs(_jobs(8, {str(log)!r}, {{s: {{'sleep_s': 0.4}} for s in range(8)}}),\n"
            f"         SweepOptions(workers=1, progress=False), results={str(results)!r})\n")
    proc = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if len(json.loads(results.read_text())["results"]) >= 3:
                break
        except (OSError, json.JSONDecodeError, KeyError):
            pass
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = sorted(json.loads(results.read_text())["results"])      # never a torn file
    assert 3 <= len(finished) < 8
    out = run_jobs(_jobs(8, log), SweepOptions(workers=1, resume=True, progress=False), results=results)
    runs = _runs(log)
    assert out.reused == len(finished) and all(runs.count(i) == 1 for i in finished)
    assert json.dumps(out.results) == json.dumps(run_jobs(_jobs(8), SweepOptions(workers=1, progress=False)).results)


def test_resume_refuses_the_results_of_other_settings(tmp_path):
    run_jobs(_jobs(2), SweepOptions(workers=1, progress=False), results=tmp_path / "r.json", context={"speed": 0.1})
    with pytest.raises(InputError, match="differing: speed"):
        Runner(SweepOptions(resume=True), results=tmp_path / "r.json", context={"speed": 0.2})
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(InputError, match="not a readable results file"):
        Runner(SweepOptions(resume=True), results=tmp_path / "bad.json")


# --- Ray ------------------------------------------------------------------------------------

@pytest.mark.slow
def test_ray_gives_the_results_of_the_process_pool(ray_local, tmp_path):
    import functools

    pool = run_jobs(_jobs(6), SweepOptions(workers=2, progress=False), results=tmp_path / "pool.json")
    ray = run_jobs(_jobs(6), SweepOptions(ray="auto", progress=False), results=tmp_path / "ray.json")
    assert json.dumps(ray.results) == json.dumps(pool.results)
    assert (tmp_path / "pool.json").read_bytes() == (tmp_path / "ray.json").read_bytes()
    # retried once, then reported, on Ray too
    log = tmp_path / "runs.log"
    out = run_jobs(_jobs(3, log, {0: {"fail": "once"}, 1: {"fail": "always"}}),
                   SweepOptions(ray="auto", progress=False))
    assert [f["id"] for f in out.failed] == ["seed=1"] and list(out.results) == ["seed=0", "seed=2"]
    assert _runs(log).count("seed=0") == 2 and _runs(log).count("seed=1") == 2
    # one state per actor
    builds = tmp_path / "builds.log"
    with Runner(SweepOptions(ray="auto", progress=False), state=functools.partial(build_state, str(builds))) as r:
        res = r.run([Job(job_id(seed=s), with_state, {"seed": s}) for s in range(8)])
    pids = [int(p) for p in builds.read_text().split()]
    assert 1 <= len(pids) <= 2 and {v["pid"] for v in res.results.values()} <= set(pids)


# --- the benchmark on it --------------------------------------------------------------------

@pytest.mark.slow
def test_push_recovery_grid_is_the_same_on_the_pool_and_on_ray_and_resumes(ray_local, tmp_path):
    from crunner_gym.benchmark import PushProtocol, push_recovery

    protocol = PushProtocol(impulse_max_Ns=0, phases=[0.4], trials=1)
    outs = {}
    for name, where in (("pool", SweepOptions(workers=2, progress=False)),
                        ("ray", SweepOptions(ray="auto", progress=False))):
        outs[name] = push_recovery(["none", "mpc"], protocol, sweep=where, results=tmp_path / name / "trials.json")
    figures = {name: {k: v for k, v in res.to_json().items() if k not in ("results", "jobs_reused", "jobs_run")}
               for name, res in outs.items()}
    assert json.dumps(figures["pool"]) == json.dumps(figures["ray"])
    assert (tmp_path / "pool" / "trials.json").read_bytes() == (tmp_path / "ray" / "trials.json").read_bytes()
    assert set(json.loads((tmp_path / "pool" / "trials.json").read_text())["results"]) == {
        "controller=none,impulse_Ns=0.0,phase=0.4,trial=0", "controller=mpc,impulse_Ns=0.0,phase=0.4,trial=0"}
    assert outs["pool"].all_trials_ran and outs["pool"].outcome.ran == 2 and outs["pool"].outcome.reused == 0
    # resumed: nothing left to run (no simulation), the same figures
    resumed = push_recovery(["none", "mpc"], protocol, sweep=SweepOptions(workers=2, progress=False, resume=True),
                            results=tmp_path / "pool" / "trials.json")
    assert resumed.outcome.ran == 0 and resumed.outcome.reused == 2
    assert json.dumps({k: v for k, v in resumed.to_json().items() if k not in ("results", "jobs_reused", "jobs_run")}) \
        == json.dumps(figures["pool"])


class _StandInOCP:
    """The OCP with its solve replaced: x = x0 + k (a visible warm start), the solve log in a file."""

    def __init__(self, real, log):
        self.par, self.cfg, self.log = real.par, real.cfg, log

    def solve(self, k, x0=None):
        from optimization.ocp import GROUPS, InfeasibleStepError, StepSolution

        with open(self.log, "a") as f:
            f.write(f"{k}\n")
        if os.environ.get("STAND_IN_INTERRUPT_AT") == f"{k}":
            raise KeyboardInterrupt
        if k > 0.3:
            raise InfeasibleStepError(k, {"leg_reach_m": 0.1}, "stand-in")
        x = (np.zeros(self.par.n_free) if x0 is None else np.asarray(x0)) + k
        return StepSolution(k, x, np.zeros(self.par.n_full), 1.0 + k, 3, 0.0, "Solve_Succeeded", 0.0,
                            {g: 0.1 for g in GROUPS}, {"tau": 0.5, "tau_m": 0.5, "dtheta": 0.5}, 0.98)


def test_generate_chains_warm_start_step_by_step_and_resume(tmp_path, monkeypatch):
    """The library's continuation on the runner, with a stand-in solve: each step starts from the
    one before; interrupted in the middle, --resume solves only the steps left, the same library."""
    import optimization.library as library
    from crunner_gym.primitives.library import read_library

    real = library.make_ocp
    log = tmp_path / "solves.log"
    monkeypatch.setattr(library, "make_ocp", lambda r, o: _StandInOCP(real(r, o), str(log)))
    grid = [0.0, 0.1, 0.2, 0.3, 0.4]
    monkeypatch.setenv("STAND_IN_INTERRUPT_AT", "0.2")
    with pytest.raises(KeyboardInterrupt):
        library.generate(grid, tmp_path / "lib.npz", workers=1, progress=False)
    assert json.loads((tmp_path / "lib.sweep.json").read_text())["results"].keys() == {
        "chain=up,start=0.0,k=0.0", "chain=up,start=0.0,k=0.1"}
    monkeypatch.delenv("STAND_IN_INTERRUPT_AT")
    out = library.generate(grid, tmp_path / "lib.npz", workers=1, progress=False, resume=True)
    assert [float(k) for k in log.read_text().split()] == [0.0, 0.1, 0.2, 0.2, 0.3, 0.4]
    assert out["solved"] == [0.0, 0.1, 0.2, 0.3] and 0.4 in out["infeasible"] and out["failed"] == []
    _, data = read_library(tmp_path / "lib.npz")
    np.testing.assert_allclose(data["x"][:, 0], np.cumsum(grid[:4]))   # warm start from the step before
    assert not (tmp_path / "lib.sweep.json").exists()                  # done: the sweep file goes
    log.unlink()
    library.generate(grid, tmp_path / "again.npz", workers=1, progress=False)
    np.testing.assert_array_equal(read_library(tmp_path / "again.npz")[1]["x"], data["x"])


@pytest.mark.slow
def test_train_seeds_one_run_per_seed_each_in_its_folder_and_resumes(tmp_path, capsys):
    """Two PPO runs of one rollout (512 env steps) as two jobs; resumed, neither runs again."""
    from crunner_gym.cli import main
    from learning.rollouts import EVAL_SEED0, episode, summarize

    argv = ["train", "--json", "--no-progress", "--algo", "ppo", "--env", "CRunnerPush-v5", "--seeds", "3", "4",
            "--steps", "1", "--n-envs", "1", "--eval-freq", "2500",
            "--checkpoint-steps", "512", "--eval-episodes", "1", "--workers", "2", "--out", str(tmp_path)]
    assert main(argv) == 0
    res = json.loads(capsys.readouterr().out)
    assert [r["seed"] for r in res["runs"]] == [3, 4] and res["failed"] == [] and res["success"] is True
    for s in (3, 4):
        meta = json.loads((tmp_path / f"seed_{s}" / "train.json").read_text())
        assert meta["seed"] == s and meta["steps"] == 512 and (tmp_path / f"seed_{s}" / "policy.zip").is_file()
        assert meta["command"] == (f"crunner train --algo ppo --env CRunnerPush-v5 --seed {s} "
                                   f"--out {tmp_path / f'seed_{s}'} --steps 1 --n-envs 1 --checkpoint-steps 512 "
                                   f"--eval-freq 2500 --eval-episodes 1")
        assert meta["final_eval"]["steps"] == 512
    assert res["best_seed"] in (3, 4) and (tmp_path / "curves.png").is_file()
    # the zero action on the same held-out seed, a job beside the runs (the curves' dashed level)
    assert res["zero_eval"] == summarize([episode("CRunnerPush-v5", None, EVAL_SEED0)])
    assert res["jobs_run"] == 3 and res["jobs_reused"] == 0          # two runs and the zero action
    assert main([*argv, "--resume"]) == 0
    resumed = json.loads(capsys.readouterr().out)
    assert resumed["jobs_run"] == 0 and resumed["jobs_reused"] == 3 and resumed["runs"] == res["runs"]
    assert main(["train", "--seed", "1", "--seeds", "2", "--out", str(tmp_path)]) == 2
    assert "--seed and --seeds" in capsys.readouterr().err
