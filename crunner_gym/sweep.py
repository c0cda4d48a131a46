"""Sweeps of independent jobs: one runner for the OCP library, the held-out solves, the push
trials, the evaluation episodes and the training seeds (the [cluster] issue).

A :class:`Job` is a stable id made from its parameters (:func:`job_id`), a picklable
top-level function and the parameters it is called with. A :class:`Runner` runs a list of
them on one of three backends, chosen by :class:`SweepOptions` (the ``--workers`` /
``--ray`` / ``--resume`` arguments of the commands, :func:`add_arguments`):

* in this process (``workers=1``): nothing starts, tracebacks are the job's own;
* a local pool of spawned processes (the default: one per CPU);
* Ray core actors (``ray="auto"``: the cluster this machine joined with ``ray start``,
  ``"HOST:PORT"`` / ``"ray://HOST:PORT"``: a cluster's head, ``"local"``: a Ray started
  here); ``ray`` is the optional extra ``[cluster]``, imported only then.

What it guarantees, on every backend alike:

* the same results: a job's result goes through the JSON encoding it is saved in (floats
  round-trip exactly), results are merged in the jobs' order (followed jobs right after the
  one that made them), never in the order they arrive; the seeds are the jobs' parameters;
  every pool process and Ray actor runs BLAS / OpenMP on one thread (:data:`THREAD_ENV`; a
  thread count changes the order of a sum: an IPOPT solve differed in its 11th digit). Jobs
  run in this process (``workers=1``) use this process's threads: the same digits when it was
  started with ``OMP_NUM_THREADS=1``;
* worker state: ``state`` (a picklable callable without arguments, e.g. building the
  CasADi/IPOPT solver) is called once per worker, at its first job, and every job on that
  worker gets the object: ``fn(state, params)`` instead of ``fn(params)``;
* no lost work: a job that raises is reported (its id and error) and retried once; a second
  failure lands in :attr:`Outcome.failed` with its parameters, and the other jobs go on. With
  a results file every result is written into it (atomically, the whole file) as it arrives,
  and ``resume=True`` takes the finished ones from it instead of running them again;
* a tqdm progress bar (stderr) with the ETA, in the jobs' weights (e.g. OCP solves).

A job may name follow-ups: ``then(result)`` runs here, in the driver, and returns more jobs
(the next step of a continuation chain warm-started from this result), so a sequential
chain is still resumable step by step.
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures as cf
import json
import multiprocessing as mp
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from crunner_gym.errors import InputError
from crunner_gym.io import write_text_atomic

RESULTS_FORMAT = "crunner-sweep-1"
ATTEMPTS = 2            # a failing job runs twice, then is reported


def default_workers() -> int:
    """The CPUs this process may use (2 if unknown)."""
    try:
        return len(os.sched_getaffinity(0)) or 2
    except AttributeError:               # not on Linux
        return os.cpu_count() or 2


def _scalar(v) -> str:
    if hasattr(v, "item") and not isinstance(v, (list, tuple)):
        v = v.item()                     # numpy scalars
    if isinstance(v, bool) or v is None:
        return json.dumps(v)
    if isinstance(v, float):
        return repr(v + 0.0)             # + 0.0: no "-0.0"
    if isinstance(v, (list, tuple)):
        return "[" + ";".join(_scalar(x) for x in v) + "]"
    return str(v)


def job_id(**params) -> str:
    """A stable id from parameters, in the given order: ``job_id(controller="mpc", phase=0.4)``
    is ``"controller=mpc,phase=0.4"`` (floats as Python writes them, lists in brackets)."""
    return ",".join(f"{k}={_scalar(v)}" for k, v in params.items())


@dataclass
class Job:
    """One unit of work: ``fn(params)``, or ``fn(state, params)`` with a runner's worker state.

    ``fn`` must be a top-level function (it is pickled by name); ``params`` what it needs (a
    failure is reported with them; arrays are abbreviated there). ``then(result)``, optional,
    runs in the driver and returns the follow-up jobs; ``weight``: its share of the progress bar.
    """

    id: str
    fn: Callable
    params: dict = field(default_factory=dict)
    then: Callable[[Any], list] | None = None
    weight: float = 1.0


@dataclass(frozen=True)
class SweepOptions:
    """Where and how a sweep runs: ``workers`` (processes, or Ray actors; None: one per CPU
    here, or on Ray one per CPU of the cluster, never more than there are jobs), ``ray`` (None:
    this machine; ``"auto"``, ``"local"`` or an address: Ray), ``resume`` (take finished jobs
    from the results file), ``progress`` (the tqdm bar)."""

    workers: int | None = None
    ray: str | None = None
    resume: bool = False
    progress: bool = True

    def __post_init__(self):
        if self.workers is not None and self.workers < 1:
            raise InputError(f"--workers must be >= 1, got {self.workers}")


@dataclass
class Outcome:
    """What a :meth:`Runner.run` gives back: ``results`` {id: result} in the jobs' order (the
    failed ones left out), ``failed`` [{id, params, error, attempts}], how many results were
    ``reused`` from the results file and how many jobs ``ran``, and the wall time."""

    results: dict
    failed: list
    reused: int = 0
    ran: int = 0
    wall_s: float = 0.0


def add_arguments(parser: argparse.ArgumentParser, workers: bool = True) -> None:
    """``--workers``, ``--ray`` and ``--resume`` (``workers=False``: the command has its own)."""
    if workers:
        parser.add_argument("--workers", type=int, default=None,
                            help="parallel processes (with --ray: Ray actors); default one per CPU "
                                 "(on Ray, of the cluster); 1 runs the jobs in this process")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run the jobs on Ray: 'auto' (the cluster this machine joined with `ray start`), "
                             "HOST:PORT or ray://HOST:PORT of a cluster's head, or 'local' (start Ray here); "
                             "needs the [cluster] extra")
    parser.add_argument("--resume", action="store_true",
                        help="take the finished jobs from the results file of an interrupted run "
                             "(same settings) instead of running them again")


def options_from_args(args: argparse.Namespace, progress: bool = True) -> SweepOptions:
    return SweepOptions(workers=getattr(args, "workers", None), ray=getattr(args, "ray", None),
                        resume=bool(getattr(args, "resume", False)), progress=progress)


def report(outcome: Outcome) -> dict:
    """The keys every sweeping command adds to its JSON: ``failed`` and ``success`` (False, so
    the CLI exits 1, when a job failed twice), ``jobs_reused`` (results taken from the results
    file of a resumed sweep) and ``jobs_run`` (job attempts made now, retries included)."""
    return {"failed": outcome.failed, "success": not outcome.failed, "jobs_reused": outcome.reused,
            "jobs_run": outcome.ran}


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "tolist"):           # numpy arrays and scalars
        return _jsonable(obj.tolist())
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _canonical(obj):
    """``obj`` as it reads back from the results file: the one form of a result."""
    return json.loads(json.dumps(_jsonable(obj)))


def _describe(params: dict) -> dict:
    """Parameters for a failure report: scalars and short lists as they are, the rest abbreviated."""
    out = {}
    for k, v in params.items():
        v = _jsonable(v)
        if isinstance(v, list) and len(v) > 8:
            out[k] = f"<{len(v)} values>"
        elif isinstance(v, (dict, list)) and len(json.dumps(v)) > 200:
            out[k] = f"<{type(v).__name__} of {len(v)}>"
        else:
            out[k] = v
    return out


def _error_text(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _stdout_to_stderr() -> None:
    """In a worker process: what a job prints (Python or C, e.g. a solver's banner) goes to
    stderr; stdout stays the command's own (``--json`` prints one object there)."""
    sys.stdout.flush()
    os.dup2(2, 1)
    sys.stdout = sys.stderr


class _State:
    """A worker's state, built at its first job."""

    _UNBUILT = object()

    def __init__(self, factory):
        self.factory, self.value = factory, self._UNBUILT

    def call(self, fn, params):
        if self.factory is None:
            return fn(params)
        if self.value is self._UNBUILT:
            self.value = self.factory()
        return fn(self.value, params)


# --- in this process ------------------------------------------------------------------------

class _Inline:
    name = "this process"

    def __init__(self, factory):
        self.state, self.slots, self._done = _State(factory), 1, []

    def submit(self, fn, params, key):
        try:
            self._done.append((key, True, self.state.call(fn, params)))
        except Exception as exc:         # noqa: BLE001  (reported and retried by the runner)
            self._done.append((key, False, exc))

    def wait(self):
        done, self._done = self._done, []
        return done

    def close(self):
        pass


# --- the workers' threads -------------------------------------------------------------------

# one job per CPU: each worker's BLAS / OpenMP on one thread, set before its numpy loads, the
# same on the pool and on Ray (a thread count changes the order of a sum, i.e. the last digits
# of a solve); a value the user set in the environment is passed on instead
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def worker_env() -> dict:
    return {name: os.environ.get(name, "1") for name in THREAD_ENV}


class _SpawnWithEnv(type(mp.get_context("spawn")).Process):
    """A spawned process started with :func:`worker_env` in its environment."""

    def start(self):
        saved = {name: os.environ.get(name) for name in THREAD_ENV}
        os.environ.update(worker_env())
        try:
            super().start()
        finally:
            for name, value in saved.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value


class _SpawnContext(type(mp.get_context("spawn"))):
    Process = _SpawnWithEnv


# --- local process pool ---------------------------------------------------------------------

_WORKER_STATE: _State | None = None


def _init_worker(factory) -> None:
    global _WORKER_STATE
    _stdout_to_stderr()
    _WORKER_STATE = _State(factory)


def _call_in_worker(fn, params):
    return _WORKER_STATE.call(fn, params)


class _Pool:
    """Spawned processes (a fresh interpreter each: no state inherited from the driver)."""

    def __init__(self, factory, workers: int):
        self.factory, self.slots, self.name = factory, workers, f"{workers} local processes"
        self._executor = self._start()
        self._futures: dict = {}

    def _start(self):
        return cf.ProcessPoolExecutor(self.slots, mp_context=_SpawnContext(),
                                      initializer=_init_worker, initargs=(self.factory,))

    def submit(self, fn, params, key):
        try:
            fut = self._executor.submit(_call_in_worker, fn, params)
        except cf.process.BrokenProcessPool:
            # a worker died (killed, out of memory, a crash) since the last wait: the broken pool's
            # jobs each end with BrokenProcessPool (a failed attempt); the new ones go to a new pool
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = self._start()
            fut = self._executor.submit(_call_in_worker, fn, params)
        self._futures[fut] = key

    def wait(self):
        done, _ = cf.wait(list(self._futures), return_when=cf.FIRST_COMPLETED)
        out = []
        for fut in done:
            key = self._futures.pop(fut)
            exc = fut.exception()
            out.append((key, exc is None, fut.result() if exc is None else exc))
        return out

    def close(self):
        if self._futures:                # interrupted: stop the jobs still running, too
            for proc in list(getattr(self._executor, "_processes", {}).values()):
                proc.terminate()
        self._executor.shutdown(wait=True, cancel_futures=True)
        self._futures = {}


# --- Ray ------------------------------------------------------------------------------------

class _Actor:
    """The body of a Ray actor: one worker, its state built at its first job."""

    def __init__(self, factory):
        _stdout_to_stderr()
        self.state = _State(factory)

    def call(self, fn, params):
        return self.state.call(fn, params)


class _Ray:
    """Ray core actors, one job at a time each; an actor that dies is replaced."""

    def __init__(self, factory, address: str, workers: int | None, actor_options: dict | None = None):
        try:
            # the one import inside a function here: ray is the optional extra [cluster]
            import ray
        except ImportError:
            raise InputError("--ray needs Ray: pip install 'crunner-gym[cluster]'") from None
        self.ray, self._started, self._all, self._idle, self._refs = ray, False, [], [], {}
        if not ray.is_initialized():
            try:
                if address == "local":
                    ray.init(num_cpus=workers, include_dashboard=False)
                else:
                    ray.init(address=address)
            except (ConnectionError, ValueError, RuntimeError) as exc:
                raise InputError(f"--ray {address}: no Ray cluster there ({_error_text(exc)}); start one "
                                 f"with `ray start --head`, or use --ray local") from None
            self._started = True
        need = (actor_options or {}).get("memory", 0)
        largest = max((n["Resources"].get("memory", 0) for n in ray.nodes() if n.get("Alive")), default=0)
        if need > largest:               # Ray would wait for such a node for ever
            self.close()
            raise InputError(f"--ray {address}: a worker needs {need / 1e9:.1f} GB of memory; the largest node "
                             f"of the cluster offers {largest / 1e9:.1f} GB")
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.slots = workers or max(cpus, 1)
        self.name = f"{self.slots} Ray actors ({cpus} CPUs in the cluster)"
        self._remote = ray.remote(**{"num_cpus": 1, "max_restarts": 0, "runtime_env": {"env_vars": worker_env()},
                                     **(actor_options or {})})(_Actor)
        self.factory = factory

    def _actor(self):
        if self._idle:
            return self._idle.pop()
        actor = self._remote.remote(self.factory)
        self._all.append(actor)
        return actor

    def submit(self, fn, params, key):
        actor = self._actor()
        self._refs[actor.call.remote(fn, params)] = (actor, key)

    def wait(self):
        ray = self.ray
        ready, _ = ray.wait(list(self._refs), num_returns=1)
        out = []
        for ref in ready:
            actor, key = self._refs.pop(ref)
            try:
                out.append((key, True, ray.get(ref)))
                self._idle.append(actor)
            except ray.exceptions.RayActorError as exc:       # the actor died: not reused
                self._all.remove(actor)
                out.append((key, False, exc))
            except ray.exceptions.RayTaskError as exc:        # the job raised
                cause = getattr(exc, "cause", None)
                out.append((key, False, cause if isinstance(cause, BaseException) else exc))
                self._idle.append(actor)
            except ray.exceptions.RayError as exc:            # e.g. the node went away
                out.append((key, False, exc))
        return out

    def close(self):
        for actor in self._all:
            self.ray.kill(actor)
        self._all, self._idle, self._refs = [], [], {}
        if self._started:
            self.ray.shutdown()


# --- the runner -----------------------------------------------------------------------------

class Runner:
    """Runs lists of :class:`Job` on the backend of ``options``; reusable for several
    :meth:`run` calls (the workers and their state stay), a context manager.

    ``results``: the results file (JSON: format, ``context``, ``results`` {id: result},
    ``failed``), rewritten atomically after every result; ``context``: the settings shared by
    all jobs (a resumed file must hold the same, else :class:`InputError`); ``desc`` / ``unit``:
    the progress bar's; ``ray_options``: what each Ray actor asks of a node beside its one CPU
    (e.g. ``{"memory": 4.5e9}`` bytes for a solver build, so Ray places no more on a node than fit)."""

    def __init__(self, options: SweepOptions | None = None, state: Callable | None = None,
                 results: str | Path | None = None, context: dict | None = None,
                 desc: str = "jobs", unit: str = "job", ray_options: dict | None = None):
        self.options, self.ray_options = options or SweepOptions(), ray_options
        self.state, self.desc, self.unit = state, desc, unit
        self.path = None if results is None else Path(results)
        self.context = _canonical(context or {})
        self._done: dict = {}
        self._failed: dict = {}
        if self.path is not None and self.options.resume and self.path.exists():
            self._done = self._load()
        self._backend = None

    def _load(self) -> dict:
        try:
            saved = json.loads(self.path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"--resume: {self.path} is not a readable results file ({exc})") from None
        if not isinstance(saved, dict) or saved.get("format") != RESULTS_FORMAT:
            raise InputError(f"--resume: {self.path} is not a results file of a sweep ({RESULTS_FORMAT})")
        if saved.get("context") != self.context:
            keys = sorted(k for k in set(self.context) | set(saved.get("context") or {})
                          if (saved.get("context") or {}).get(k) != self.context.get(k))
            raise InputError(f"--resume: {self.path} holds the results of other settings (differing: "
                             f"{', '.join(keys)}); run without --resume, or with the same settings")
        return dict(saved.get("results") or {})

    def _save(self) -> None:
        if self.path is None:
            return
        doc = {"format": RESULTS_FORMAT, "context": self.context,
               "results": {k: self._done[k] for k in sorted(self._done)},
               "failed": [self._failed[k] for k in sorted(self._failed)]}
        write_text_atomic(json.dumps(doc, indent=1), self.path)

    @property
    def finished(self) -> dict:
        """The results of the finished jobs so far by job id (on resume, those of the results file)."""
        return dict(self._done)

    @property
    def backend(self):
        if self._backend is None:
            o = self.options
            if o.ray is not None:
                self._backend = _Ray(self.state, o.ray, o.workers, self.ray_options)
            elif (o.workers or default_workers()) == 1:
                self._backend = _Inline(self.state)
            else:
                self._backend = _Pool(self.state, o.workers or default_workers())
        return self._backend

    def close(self) -> None:
        if self._backend is not None:
            self._backend.close()
            self._backend = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def run(self, jobs: list[Job], total: float | None = None) -> Outcome:
        """Run ``jobs`` (and their follow-ups); ``total``: the progress bar's total weight when
        follow-ups will add to the jobs' own. A KeyboardInterrupt (or another BaseException, in
        a job or here) stops the sweep; the results file keeps what finished."""
        from tqdm import tqdm

        t0 = time.perf_counter()
        order: list[str] = []            # ids in the merge order
        children: dict[str, list[str]] = {}
        seen: set[str] = set()
        results: dict = {}
        failed: dict = {}

        def register(job: Job, parent: str | None) -> None:
            if job.id in seen:
                raise ValueError(f"two jobs with the id {job.id!r}")
            seen.add(job.id)
            (children.setdefault(parent, []) if parent is not None else order).append(job.id)

        def finish(job: Job, result) -> list[Job]:
            results[job.id] = result
            follow = list(job.then(result)) if job.then is not None else []
            for f in follow:
                register(f, job.id)
            return follow

        # the finished jobs of a resumed sweep first (and the follow-ups they make)
        queue: collections.deque = collections.deque()
        for job in jobs:
            register(job, None)
        pending, reused, reused_weight = collections.deque((j, None) for j in jobs), 0, 0.0
        while pending:
            job, parent = pending.popleft()
            if job.id in self._done:
                reused, reused_weight = reused + 1, reused_weight + job.weight
                pending.extendleft((f, job.id) for f in reversed(finish(job, self._done[job.id])))
            else:
                queue.append((job, 1))
        total = max(total if total is not None else sum(j.weight for j, _ in queue) + reused_weight,
                    reused_weight)
        ran = 0
        bar = None
        if queue:
            backend = self.backend
            bar = tqdm(total=total, initial=reused_weight, desc=f"{self.desc} on {backend.name}", unit=self.unit,
                       disable=not self.options.progress, file=sys.stderr, smoothing=0.1)
            inflight: dict[int, tuple[Job, int]] = {}
            keys = iter(range(1 << 62))
            try:
                while queue or inflight:
                    while queue and len(inflight) < backend.slots:
                        job, attempt = queue.popleft()
                        key = next(keys)
                        inflight[key] = (job, attempt)
                        backend.submit(job.fn, job.params, key)
                    for key, ok, value in backend.wait():
                        job, attempt = inflight.pop(key)
                        ran += 1
                        if ok:
                            result = _canonical(value)
                            self._done[job.id] = result
                            self._failed.pop(job.id, None)
                            self._save()
                            queue.extendleft((f, 1) for f in reversed(finish(job, result)))
                            bar.update(job.weight)
                            bar.set_postfix_str(job.id[:60])
                            continue
                        if not isinstance(value, Exception):
                            raise value          # KeyboardInterrupt, SystemExit: stop the sweep
                        if attempt < ATTEMPTS:
                            bar.write(f"{self.desc}: job {job.id} failed ({_error_text(value)}); retrying",
                                      file=sys.stderr)
                            queue.append((job, attempt + 1))
                            continue
                        bar.write(f"{self.desc}: job {job.id} failed again ({_error_text(value)}); "
                                  f"reported in 'failed'", file=sys.stderr)
                        failed[job.id] = self._failed[job.id] = {
                            "id": job.id, "params": _describe(job.params), "error": _error_text(value),
                            "attempts": attempt}
                        self._save()
                        bar.update(job.weight)
            except BaseException:
                self.close()             # no worker keeps running a job nobody waits for
                raise
            finally:
                bar.close()

        def walk(ids):
            for i in ids:
                yield i
                yield from walk(children.get(i, ()))

        merged = list(walk(order))
        return Outcome(results={i: results[i] for i in merged if i in results},
                       failed=[failed[i] for i in merged if i in failed],
                       reused=reused, ran=ran, wall_s=time.perf_counter() - t0)


def run_jobs(jobs: list[Job], options: SweepOptions | None = None, **runner_kwargs) -> Outcome:
    """One :meth:`Runner.run` on a runner closed afterwards."""
    with Runner(options, **runner_kwargs) as runner:
        return runner.run(jobs)


__all__ = ["ATTEMPTS", "Job", "Outcome", "RESULTS_FORMAT", "Runner", "SweepOptions", "add_arguments",
           "default_workers", "job_id", "options_from_args", "report", "run_jobs"]
