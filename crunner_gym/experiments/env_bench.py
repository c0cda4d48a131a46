"""``crunner env-bench``: env steps per second and real-time factor on one core, beside
Gymnasium's ``Walker2d-v5`` measured in the same run (a per-tick id, default ``CRunner-v5``, or
a footstep id, whose env step is a gait step: ``env_dt_s`` is then the mean simulated time per
step), and the 1 kHz control tick: ``loop_tick_us`` (``loop_tick_cpu_us``) per tick as the envs
run them (:meth:`crunner_gym.rollout.Rollout.advance`: compiled between events, Python at the
events; ``loop_speedup_env``, ``loop_speedup_step_env``: the env and the per-gait-step env
against themselves with every tick in Python, ``python_*`` keys), and the Python tick alone, ``tick_us`` its median (``tick_us_mean`` beside it: the whole
controller, physics and fall check, timed tick by tick on the same core, the events' ticks
among them); the per-gait-step env's decisions per second
(``step_env_decisions_per_s``, ``step_env_decisions_per_cpu_s``: ``--step-env``, default
``CRunnerFootstep-v3`` with its planner, the zero action, ``--decisions`` of them);
``--profile``: the per-part breakdown of the tick [us per tick]; ``--workers N``: a
vector env of N workers (Gymnasium's ``AsyncVectorEnv`` and SB3's ``SubprocVecEnv``) against
one worker (``vector_speedup``); ``--soak N``: N env steps with resets and random pushes,
reporting resident memory at start and end, non-finite observations and errors.

One core: the process pins itself to ``--cpu`` (default: the first CPU it may run on; -1
leaves the affinity alone) for everything but the vector envs, whose workers spread over the
machine. The kernels' JIT compile (or cache load) is timed apart (``compile_s``), before
anything is measured. Beside the wall-clock figures, the same rates in this thread's CPU time
(``*_cpu`` keys): what a core of its own gives when other processes share the machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", default="CRunner-v5", help="env id, per-tick or footstep (default %(default)s)")
    p.add_argument("--steps", type=int, default=200, help="env steps timed")
    p.add_argument("--control-rate", type=float, default=None, help="control_rate_hz of the env")
    p.add_argument("--soak", type=int, default=0, help="run a soak of this many env steps instead")
    p.add_argument("--max-episode-steps", type=int, default=None,
                   help="TimeLimit of the soak's episodes (default: the env's own, episode_s = 20 s)")
    p.add_argument("--random-actions", action="store_true",
                   help="soak with uniform random residuals (default: zero, the model-based system)")
    p.add_argument("--seed", type=int, default=0, help="seed of the resets, the random pushes and actions")
    p.add_argument("--ticks", type=int, default=3000, help="control ticks timed one by one for tick_us")
    p.add_argument("--step-env", default="CRunnerFootstep-v3",
                   help="per-gait-step env id whose zero-action decisions are timed (default %(default)s)")
    p.add_argument("--decisions", type=int, default=20, help="decisions of --step-env timed")
    p.add_argument("--profile", action="store_true", help="time the parts of the tick (printed, and under 'profile')")
    p.add_argument("--workers", type=int, default=0, help="also run a vector env of this many workers")
    p.add_argument("--cpu", type=int, default=None, help="pin to this CPU (default: the first allowed; -1: no pinning)")


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    return float("nan")


def _make(env_id: str, **kwargs):
    """The env, its argument errors (e.g. a control rate that does not divide 1 kHz) as a usage error."""
    import gymnasium as gym

    try:
        return gym.make(env_id, **kwargs)
    except (TypeError, ValueError) as exc:
        raise SystemExit(f"crunner env-bench: {exc}") from exc


def _sim_time(env) -> float:
    """Simulated time of the env's episode [s] (``data.time``: CRunner and Walker2d alike)."""
    return float(env.unwrapped.data.time)


def _rate(env, steps: int, seed: int, action) -> tuple[float, float, float, float]:
    """(steps per s, simulated s per wall s, steps per CPU s of this thread, mean simulated s per
    step) with zero or random actions, resetting as needed. The CPU-time rate is what a core of
    its own would give (the wall-clock rates count the time other processes hold the core). A
    footstep env's steps last a gait step each: the simulated time is summed step by step."""
    env.reset(seed=seed)
    simulated = 0.0
    t0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(steps):
        before = _sim_time(env)
        _, _, term, trunc, _ = env.step(action())
        simulated += _sim_time(env) - before
        if term or trunc:
            env.reset()
    wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    return steps / wall, simulated / wall, steps / cpu, simulated / steps


def _every_tick(info) -> None:
    """An observer of every tick (none of them compiled: the Python tick's rates)."""


def _pin(cpu: int | None) -> int | None:
    """Pin this process to one CPU (default the first it may use); the CPU, or None."""
    if cpu == -1 or not hasattr(os, "sched_setaffinity"):
        return None
    allowed = sorted(os.sched_getaffinity(0))
    cpu = allowed[0] if cpu is None else cpu
    os.sched_setaffinity(0, {cpu})
    return cpu


def tick_times(env, ticks: int, seed: int) -> tuple["np.ndarray", "np.ndarray"]:
    """Wall and thread CPU time [s] of ``ticks`` control ticks of a CRunner env, each timed
    alone (zero action, a reset after a fall)."""
    import numpy as np

    env.reset(seed=seed)
    wall, cpu = np.empty(ticks), np.empty(ticks)
    pc, tc = time.perf_counter, time.thread_time
    for i in range(ticks):
        rollout = env.unwrapped.rollout
        c0 = tc()
        t0 = pc()
        rollout.tick()
        wall[i] = pc() - t0
        cpu[i] = tc() - c0
        if rollout.fell:
            env.reset()
    return wall, cpu


def loop_tick_time(env, ticks: int, seed: int) -> tuple[float, float]:
    """Wall and thread CPU time [s] per control tick of ``ticks`` ticks as the env runs them:
    :meth:`crunner_gym.rollout.Rollout.advance`, compiled between events, Python at the events
    (zero action, a reset after a fall)."""
    env.reset(seed=seed)
    n = 0
    t0, c0 = time.perf_counter(), time.thread_time()
    while n < ticks:
        rollout = env.unwrapped.rollout
        n += rollout.advance(ticks - n)[0]
        if rollout.fell:
            env.reset()
    return (time.perf_counter() - t0) / n, (time.thread_time() - c0) / n


# parts of the tick: (name, what it covers); "rest" is the tick less every part (Python glue of
# the rollout and the walker, TickInfo/Reference objects, the profile's own wrappers)
PARTS = (("pushes", "push schedule into xfrc_applied"),
         ("pattern", "pattern generator: eq. (14) blend on packed tables, anchors, mirroring"),
         ("tabulation", "1 ms tables of new step lengths (compiled walking_step)"),
         ("gains", "compliance gains of eq. (25)-(29) on a contact change"),
         ("planner", "step planner at touchdowns (MPC eq. (15)-(16))"),
         ("balancer", "balancer, one compiled call: kinematics, eq. (17) shift, eq. (18)-(22), the force QP "
                      "eq. (20)-(21) built and solved through DAQP's C API"),
         ("qp", "the force QP's warm-start log and fallback (WrenchQP.settle)"),
         ("sea", "SEA cascade eq. (30)-(31)"),
         ("mj_step", "plant, one compiled call: drive limits, mj_step2 + mj_step1 through MuJoCo's C API"),
         ("fall", "fall check"),
         ("rest", "the rest (rollout/walker Python, objects, profiler wrappers)"))


def profile(env, ticks: int, seed: int) -> dict:
    """Mean and median [us per tick] of each part of the tick (:data:`PARTS`) over ``ticks``
    ticks, by timing wrappers on this episode's objects (they add ~0.3 us per wrapped call)."""
    import numpy as np

    import crunner_gym.gait.walker as walker_module
    from crunner_gym.primitives.primitive import Primitive

    pc = time.perf_counter
    cur: dict[str, float] = {}

    def timed(key, f):
        def w(*a, **k):
            t0 = pc()
            try:
                return f(*a, **k)
            finally:
                cur[key] = cur.get(key, 0.0) + pc() - t0
        return w

    env.reset(seed=seed)
    u = env.unwrapped

    def wrap_episode():
        sysm, rollout = u.system, u.rollout
        wk, sim = sysm.walker, sysm.sim
        bal = wk.inner.balancer
        for obj, name, key in ((rollout.pushes, "apply", "pushes"), (wk.pattern, "sample", "pattern"),
                               (wk, "plan", "planner"), (bal, "compute_at", "balancer"),
                               (bal.qp, "settle", "qp"), (wk.inner.sea, "compute_at", "sea"),
                               (sim, "step", "mj_step"), (sim, "fallen", "fall")):
            if name not in vars(obj):
                setattr(obj, name, timed(key, getattr(obj, name)))

    evaluate, gains = Primitive.evaluate, walker_module.compliance_gains
    Primitive.evaluate = timed("tabulation", evaluate)
    walker_module.compliance_gains = timed("gains", gains)
    rows = []
    try:
        wrap_episode()
        for _ in range(ticks):
            cur.clear()
            rollout = u.rollout
            t0 = pc()
            rollout.tick()
            cur["total"] = pc() - t0
            rows.append(dict(cur))
            if rollout.fell:
                env.reset()
                wrap_episode()
    finally:
        Primitive.evaluate, walker_module.compliance_gains = evaluate, gains
    col = {k: np.array([r.get(k, 0.0) for r in rows]) * 1e6 for k in ("total", *dict(PARTS))}
    col["balancer"] = col["balancer"] - col["qp"]
    col["pattern"] = col["pattern"] - col["tabulation"]
    col["rest"] = col["total"] - sum(col[k] for k, _ in PARTS if k != "rest")
    out = {k: {"mean_us": float(col[k].mean()), "median_us": float(np.median(col[k])), "what": what}
           for k, what in PARTS}
    out["total"] = {"mean_us": float(col["total"].mean()), "median_us": float(np.median(col["total"])),
                    "what": "the whole tick"}
    return out


def _print_profile(prof: dict) -> None:
    print(f"{'part':12s} {'mean us/tick':>12s} {'median':>8s}  what", file=sys.stderr)
    for k, v in prof.items():
        print(f"{k:12s} {v['mean_us']:12.1f} {v['median_us']:8.1f}  {v['what']}", file=sys.stderr)


def _vector_rate(make, n: int, steps: int, kind: str, action_shape: tuple[int, ...]) -> float:
    """Env steps per second of ``n`` workers stepping ``steps`` times (zero actions, auto-reset),
    after a warm-up (process start and the kernels' cache load are not timed)."""
    import numpy as np

    if kind == "gymnasium":
        from gymnasium.vector import AsyncVectorEnv

        venv = AsyncVectorEnv([make] * n)
        venv.reset(seed=0)
        zero = np.zeros((n, *action_shape), dtype=np.float32)
        step = lambda: venv.step(zero)  # noqa: E731
    else:
        from stable_baselines3.common.vec_env import SubprocVecEnv

        venv = SubprocVecEnv([make] * n)
        venv.seed(0)
        venv.reset()
        zero = np.zeros((n, *action_shape), dtype=np.float32)
        step = lambda: venv.step(zero)  # noqa: E731
    try:
        for _ in range(10):       # the workers' first steps: caches, tables of the start steps
            step()
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        return n * steps / (time.perf_counter() - t0)
    finally:
        venv.close()


def _make_env(env_id: str, kwargs: dict):
    """A worker's env (module level, so that spawned and forkserver workers find it; importing
    crunner_gym registers the envs there)."""
    import gymnasium as gym

    import crunner_gym  # noqa: F401

    return gym.make(env_id, **kwargs)


def vector(env_id: str, kwargs: dict, workers: int, steps: int, action_shape: tuple[int, ...]) -> dict:
    """Env steps per second with 1 and ``workers`` workers, Gymnasium and (if installed) SB3."""
    import functools

    make = functools.partial(_make_env, env_id, dict(kwargs))
    out = {"workers": workers}
    kinds = ["gymnasium"]
    try:
        import stable_baselines3  # noqa: F401
        kinds.append("sb3")
    except ImportError:
        out["sb3"] = "not installed (pip install crunner-gym[learning])"
    for kind in kinds:
        one = _vector_rate(make, 1, steps, kind, action_shape)
        many = _vector_rate(make, workers, steps, kind, action_shape)
        key = "" if kind == "gymnasium" else "sb3_"
        out.update({f"{key}one_worker_steps_per_s": one, f"{key}vector_steps_per_s": many,
                    f"{key}vector_speedup": many / one})
    return out


def run(args: argparse.Namespace) -> dict:
    import gymnasium as gym
    import numpy as np

    import crunner_gym  # noqa: F401
    from crunner_gym import fast
    from crunner_gym.pushes import RandomPushes

    if args.steps <= 0 or args.soak < 0 or args.ticks <= 0 or args.workers < 0 or args.decisions <= 0:
        raise SystemExit("--steps, --ticks and --decisions must be > 0, --soak and --workers >= 0")
    kwargs = {} if args.control_rate is None else {"control_rate_hz": args.control_rate}
    if args.soak:
        if args.max_episode_steps is not None:
            kwargs["max_episode_steps"] = args.max_episode_steps
        env = _make(args.env, pushes=RandomPushes(interval_s=2.0), **kwargs)
        rss0, nonfinite, errors, resets, falls = _rss_mb(), 0, [], 0, 0
        rng = np.random.default_rng(args.seed)
        env.reset(seed=args.seed)
        shape = env.action_space.shape
        t0 = time.perf_counter()
        for _ in range(args.soak):
            action = rng.uniform(-1, 1, shape) if args.random_actions else np.zeros(shape)
            try:
                obs, _, term, trunc, _ = env.step(action.astype(np.float32))
            except Exception as exc:   # recorded, the soak goes on from a fresh episode
                errors.append(repr(exc)[:200])
                term, trunc, obs = True, False, np.zeros(1)
            nonfinite += int(not np.all(np.isfinite(obs)))
            falls += int(term)
            if term or trunc:
                resets += 1
                env.reset()
        return {"env": args.env, "soak_steps": args.soak, "wall_s": time.perf_counter() - t0,
                "rss_start_mb": rss0, "rss_end_mb": _rss_mb(), "nonfinite_obs": nonfinite, "errors": len(errors),
                "error_messages": errors[:5], "resets": resets, "falls": falls,
                "actions": "random" if args.random_actions else "zero"}
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    cpu = _pin(args.cpu)
    compile_s = fast.warm_up()
    env = _make(args.env, **kwargs)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    _rate(env, 5, args.seed, lambda: zero)          # first episode: caches, tables of the start steps
    sps, rtf, sps_cpu, dt = _rate(env, args.steps, args.seed, lambda: zero)
    wall, cpu_s = tick_times(env, args.ticks, args.seed)
    loop_wall, loop_cpu = loop_tick_time(env, 10 * args.ticks, args.seed)
    step_env = _make(args.step_env)
    step_zero = np.zeros(step_env.action_space.shape, dtype=np.float32)
    _rate(step_env, 2, args.seed, lambda: step_zero)     # its first decisions: caches, tables of the start steps
    decisions, _, decisions_cpu, decision_dt = _rate(step_env, args.decisions, args.seed, lambda: step_zero)
    python = {}         # the same with every tick in Python (an observer that sees every tick)
    for name, e, n, zero_action in (("env", env, args.steps, zero), ("step_env", step_env, args.decisions, step_zero)):
        e.unwrapped.task.observers.append(_every_tick)
        python[name] = _rate(e, n, args.seed, lambda z=zero_action: z)[2]
        e.unwrapped.task.observers.remove(_every_tick)
    ref = gym.make("Walker2d-v5")
    ref.action_space.seed(args.seed)
    ref_sps, ref_rtf, ref_sps_cpu, _ = _rate(ref, max(args.steps, 2000), args.seed, ref.action_space.sample)
    ref_dt = ref.unwrapped.dt
    out = {"env": args.env, "env_steps_per_s": sps, "env_rtf": rtf, "env_dt_s": dt,
           "walker2d_steps_per_s": ref_sps, "walker2d_rtf": ref_rtf, "walker2d_dt_s": ref_dt,
           "rtf_ratio_to_walker2d": rtf / ref_rtf, "tick_us": float(np.median(wall) * 1e6),
           "tick_us_mean": float(np.mean(wall) * 1e6), "tick_cpu_us": float(np.median(cpu_s) * 1e6),
           "tick_cpu_us_mean": float(np.mean(cpu_s) * 1e6), "ticks_timed": int(args.ticks),
           "loop_tick_us": loop_wall * 1e6, "loop_tick_cpu_us": loop_cpu * 1e6, "loop_ticks_timed": 10 * int(args.ticks),
           "env_steps_per_cpu_s": sps_cpu, "env_rtf_cpu": sps_cpu * dt, "walker2d_rtf_cpu": ref_sps_cpu * ref_dt,
           "rtf_ratio_to_walker2d_cpu": sps_cpu * dt / (ref_sps_cpu * ref_dt), "cpu": cpu, "compile_s": compile_s,
           "step_env": args.step_env, "step_env_decisions_per_s": decisions,
           "step_env_decisions_per_cpu_s": decisions_cpu, "step_env_decision_dt_s": decision_dt,
           "python_env_rtf_cpu": python["env"] * dt, "python_step_env_decisions_per_cpu_s": python["step_env"],
           "loop_speedup_env": sps_cpu / python["env"], "loop_speedup_step_env": decisions_cpu / python["step_env"]}
    if args.profile:
        out["profile"] = profile(env, args.ticks, args.seed)
        _print_profile(out["profile"])
    if args.workers:
        if affinity is not None:
            os.sched_setaffinity(0, affinity)     # the workers inherit it
        out.update(vector(args.env, kwargs, args.workers, max(args.steps, 20), env.action_space.shape))
    return out
