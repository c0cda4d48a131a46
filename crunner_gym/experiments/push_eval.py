"""``crunner push-eval``: push recovery while walking, per controller (the [gym] benchmark).

Protocol (fixed, all arguments have these defaults):

- controllers: ``none`` (nominal steps), ``heuristic`` (eq. (17)), ``mpc``
  (eq. (15)-(16) + eq. (17)), ``mpc-timing`` (the MPC choosing the next step's
  length and duration together, :class:`~crunner_gym.planning.planners.TimingMpcPlanner`,
  on ``CRunner-v1`` with the 2-D library ``--timing-library``, default
  ``optimization/data/timing`` where it exists, else the 1-D library: then only its
  extended eq. (17) differs from ``mpc``); and each of them ``+rl`` (``mpc+rl``,
  ``heuristic+rl``, ...): that planner with the residual policy ``--policy`` (default the
  shipped one; skipped when it does not exist) acting on the env it was trained on
  (``--policy-env``, default its run's ``train.json``) with the keywords it was trained with
  (``hyperparams.env_kwargs``: the action's scales, e.g.; not with ``--policy-env``), less
  those the protocol sets (:data:`PROTOCOL_KEYWORDS`: its push only, the flat floor, the
  env's 20 s, no randomization; a policy trained on a changed inner loop, ``controller``, or
  walking configuration, ``walking``, is an error unless ``--controller-set`` or
  ``--walking-set`` makes the same change): a policy of ``CRunnerPush-v0`` acts
  per tick on the 1-D library, one of ``CRunnerStepPush-v1`` once per gait step on the 2-D
  library, one of ``-v2`` (the shipped one: the CoM damping alone) sets the balancer's CoM
  damping too;
- ``CRunner-v0`` at 0.175 m/s, pushes of 0.1 s on the trunk, impulses 0, 5,
  ..., 60 N s, forward (+) and backward (-) (issue [recovery]: the finer grid; the
  first protocol was 10 N s steps at phases 0.1, 0.4, 0.7: ``--impulse-step 10 --phases
  0.1 0.4 0.7``);
- gait phases 0, 0.25, 0.5, 0.75 of the nominal step (single support is 0 - 0.75);
- N seeded trials per cell (``--trials``, default 2): trial i pushes during
  step 5 + i, so each meets a different state of the walk;
- a trial succeeds if the robot has not fallen by the end of the first env step that ends
  4 s or more after the push (0.1 s steps for the per-tick envs, one gait step for the
  ``CRunnerStep`` envs).

Prints, per controller, the success rate at every signed impulse and the
largest impulse (per direction) recovered with at least 90 % success (every
smaller impulse too); writes a PNG plot of success rate versus impulse. Beside
it the physical limit (:mod:`crunner_gym.planning.capturability`): the N-step
capturability bound (N = 1, 2, 3, inf) of a point mass at this robot's CoM height,
with its feet, the step-length range and the shortest step time of the library the
controller walks, as impulses forward and backward, and achieved / bound (N = inf); and the
tighter bound over the library's region, each duration with its own longest step
(``region_impulse_Ns``, ``achieved_over_region_bound``; dotted in the plot).

``--controller-set KEY=VALUE`` changes the inner loop (``configs/controller.yaml``) of every
controller alike, e.g. ``balancer.com_damping_ratio=0.7``: how much of the recovery is the
balancer's and how much the step planner's. ``--walking-set KEY=VALUE`` changes
``configs/walking.yaml`` alike, e.g. ``adjustment.b0=0`` with ``adjustment.b1=0``: eq. (17)'s
landing shift off (its ``step_planner`` and ``target_speed_mps`` are ``--controllers``' and
``--speed``'s).

The trials are a sweep (:mod:`crunner_gym.sweep`), one job per (controller, impulse, phase,
trial): ``--workers`` local processes (default one per CPU), or ``--ray ADDRESS`` on a Ray
cluster; every trial goes into ``--out``/trials.json as it finishes, ``--resume`` goes on
from there after an interruption; a trial that fails twice is listed in ``failed`` (its
cell's rate is over the trials that ran) and the command exits 1.
"""

from __future__ import annotations

import argparse
from pathlib import Path



def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controllers", nargs="+", default=["none", "heuristic", "mpc", "mpc+rl", "mpc-timing"],
                   help="controllers to compare: none, heuristic, mpc, mpc-timing (step length and duration "
                        "together), each also with the residual policy: mpc+rl, heuristic+rl, ...")
    p.add_argument("--impulse-max", type=float, default=60.0, help="largest impulse [N s]")
    p.add_argument("--impulse-step", type=float, default=5.0, help="impulse increment [N s]")
    p.add_argument("--phases", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75], help="gait phases in [0, 1)")
    p.add_argument("--timing-library", default=None,
                   help="2-D library folder (ssp_*.npz) for mpc-timing (default: optimization/data/timing if it "
                        "exists, else --library)")
    p.add_argument("--trials", type=int, default=2, help="seeded trials per cell")
    p.add_argument("--duration", type=float, default=0.1, help="push duration [s]")
    p.add_argument("--speed", type=float, default=0.175, help="target speed [m/s]")
    p.add_argument("--library", default=None, help="primitive library file (default: the shipped one)")
    p.add_argument("--realism", default="ideal", help="non-idealities: a profile of configs/realism.yaml")
    p.add_argument("--controller-set", action="append", default=[], metavar="KEY=VALUE",
                   help="change one key of configs/controller.yaml for every controller (dotted, value parsed as "
                        "YAML; repeatable), e.g. balancer.com_damping_ratio=0.7: the inner loop's share in recovery")
    p.add_argument("--walking-set", action="append", default=[], metavar="KEY=VALUE",
                   help="change one key of configs/walking.yaml for every controller (dotted, value parsed as "
                        "YAML; repeatable), e.g. adjustment.b0=0: eq. (17)'s share in recovery")
    p.add_argument("--policy", default=None, help="residual policy of the +rl controllers (default: the shipped one)")
    p.add_argument("--policy-env", default=None,
                   help="env id the policy acts on (default: the one it was trained on, its train.json's)")
    p.add_argument("--out", default="out/push_eval", help="folder for the plot and trials.json (the results)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from crunner_gym.sweep import add_arguments as add_sweep_arguments

    add_sweep_arguments(p)


PLANNER_CONTROLLERS = ("none", "heuristic", "mpc", "mpc-timing")
RL = "+rl"                  # a planner with the residual policy
CONTROLLERS = PLANNER_CONTROLLERS + tuple(c + RL for c in PLANNER_CONTROLLERS)
DEFAULT_TIMING_LIBRARY = Path(__file__).resolve().parents[2] / "optimization" / "data" / "timing"
# a policy's training keywords the protocol replaces (those of the trial's gym.make, and the
# episode's length and randomization: the trial runs 4 s past its push on the nominal robot)
PROTOCOL_KEYWORDS = ("step_planner", "target_speed_mps", "reset_noise_scale", "library", "realism", "pushes",
                     "terrain", "controller", "walking", "episode_s", "randomization")
# walking.yaml's keys that push-eval's own options set
WALKING_PROTOCOL_KEYS = {"step_planner": "--controllers", "target_speed_mps": "--speed"}


def _timing_library(args) -> str | None:
    """The library mpc-timing walks: --timing-library, the shipped 2-D folder, or --library."""
    if args.timing_library is not None:
        return str(args.timing_library)
    if any(DEFAULT_TIMING_LIBRARY.glob("ssp_*.npz")):
        return str(DEFAULT_TIMING_LIBRARY)
    return args.library


def controller_env(controller: str, policy_env: str | None, library: str | None,
                   timing_library: str | None) -> tuple[str, str, str | None]:
    """(env id, step planner, library) of a controller: ``P+rl`` the policy's env with planner P,
    ``mpc-timing`` CRunner-v1, the others CRunner-v0; an env of the v1 action or later walks
    ``timing_library``, a v0 one ``library``."""
    planner = controller.removesuffix(RL)
    if controller.endswith(RL):
        env_id = policy_env
    else:
        env_id = "CRunner-v1" if planner == "mpc-timing" else "CRunner-v0"
    return env_id, planner, library if env_id.endswith("-v0") else timing_library


def capturability(library: str | None, speed_mps: float) -> dict:
    """The N-step capturability bounds (:mod:`crunner_gym.planning.capturability`) of the robot
    walking ``library`` (a 1-D file, a 2-D folder or None: the shipped one): CoM height at the
    start state, the feet's CoP range, its longest forward / backward step, its shortest step."""
    import math

    from crunner_gym.planning.capturability import capture_bound, region_capture_bound
    from crunner_gym.primitives.grid import feasible_region
    from crunner_gym.system import WalkingSystem

    system = WalkingSystem(library=library)
    system.walker.reset()
    region = feasible_region(system.source)
    z = float(system.sim.com()[1])
    k_fwd, k_bwd = max(region.k_hi_m), max(-min(region.k_lo_m), 0.0) + 0.0     # + 0.0: no -0.0
    T_min = region.duration_s(region.ssp_s[0])
    foot = system.nominal_robot.foot
    bounds = {str(n): capture_bound(n, system.sim.total_mass_kg, z, k_fwd, k_bwd, T_min, foot.cop_range_m, speed_mps)
              for n in (1, 2, 3, math.inf)}
    T = [region.duration_s(s) for s in region.ssp_s]
    fwd, bwd = list(zip(region.k_hi_m, T)), [(max(-lo, 0.0), t) for lo, t in zip(region.k_lo_m, T)]
    coupled = {str(n): region_capture_bound(n, system.sim.total_mass_kg, z, fwd, bwd, foot.cop_range_m, speed_mps)
               for n in (1, 2, 3, math.inf)}
    return {"com_height_m": z, "step_forward_max_m": k_fwd, "step_backward_max_m": k_bwd, "step_time_min_s": T_min,
            "cop_range_m": list(foot.cop_range_m), "speed_mps": speed_mps,
            "impulse_Ns": _impulses(bounds), "region_impulse_Ns": _impulses(coupled)}


def _impulses(bounds: dict) -> dict:
    """{N: {"forward", "backward"} [N s]} of capture bounds by N."""
    return {n: {"forward": b.impulse_forward_Ns, "backward": b.impulse_backward_Ns} for n, b in bounds.items()}


def _key(impulse: float) -> str:
    return f"{float(impulse) + 0.0:+.1f}"     # + 0.0: no "-0.0"


def _trial(policies, job: dict) -> dict:
    """One push trial (a sweep job): {"recovered": not fallen by the first env step's end 4 s or
    more after the push}."""
    import gymnasium as gym
    import numpy as np

    import crunner_gym  # noqa: F401
    from crunner_gym.pushes import Push

    controller, impulse, phase, i = job["controller"], job["impulse_Ns"], job["phase"], job["trial"]
    env_id, planner, library = controller_env(controller, job["policy_env"], job["library"], job["timing_library"])
    # the exact start (no reset noise): the protocol varies the pushed step, not the start; the
    # protocol's push only (a policy's training env may have random pushes, a see-saw)
    kwargs, model = {}, None
    if controller.endswith(RL):     # the policy's training keywords (the action's scales), less the protocol's
        import torch

        from learning.residual import act, env_kwargs_from_mapping
        torch.set_num_threads(1)
        kwargs = env_kwargs_from_mapping("train.json: hyperparams.env_kwargs", job["policy_env_kwargs"])
        model = policies.get()
    env = gym.make(env_id, **kwargs, step_planner=planner, target_speed_mps=job["speed_mps"], reset_noise_scale=0.0,
                   library=library, realism=job["realism"], pushes=None, terrain="flat",
                   controller=job["controller_overrides"] or None, walking=job["walking_overrides"] or None)
    step_s = env.unwrapped.walker.primitive_for(0.0).duration_s
    t_push = (5 + i + phase) * step_s
    pushes = [Push.from_impulse(impulse, job["duration_s"], t_push)] if impulse != 0.0 else []
    obs, _ = env.reset(seed=i, options={"pushes": pushes})
    fell = False
    while env.unwrapped.sim.time < t_push + 4.0:
        action = np.zeros(env.action_space.shape, dtype=np.float32) if model is None else act(model, obs)
        obs, _, fell, truncated, _ = env.step(action)
        if fell or truncated:
            break
    env.close()
    return {"recovered": not fell}


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from crunner_gym.sweep import Job, Runner, job_id, options_from_args, report

    controllers = list(args.controllers)
    unknown = set(controllers) - set(CONTROLLERS)
    if unknown:
        raise SystemExit(f"unknown controllers {sorted(unknown)}")
    from learning.residual import (SHIPPED_POLICY, PolicyFromBytes, check_policy_env, jsonable_env_kwargs, load_policy,
                                   policy_env, policy_env_kwargs, policy_files)

    policy = str(args.policy or SHIPPED_POLICY)
    skipped, env_of_policy, kwargs_of_policy = {}, None, {}
    rl = [c for c in controllers if c.endswith(RL)]
    if rl and not Path(policy).exists():
        for c in rl:
            controllers.remove(c)
            skipped[c] = f"no policy at {policy}"
    elif rl:
        env_of_policy = args.policy_env if args.policy_env is not None else policy_env(policy)
        check_policy_env(load_policy(policy), env_of_policy)    # a foreign policy: named before any trial
        if args.policy_env is None:
            kwargs_of_policy = {k: v for k, v in jsonable_env_kwargs(policy_env_kwargs(policy)).items()
                                if k not in PROTOCOL_KEYWORDS}
    if not (args.impulse_max >= 0 and args.impulse_step > 0 and args.trials > 0):
        raise SystemExit("--impulse-max >= 0, --impulse-step > 0, --trials > 0 required")
    if not all(0.0 <= ph < 1.0 for ph in args.phases):
        raise SystemExit("--phases must lie in [0, 1)")
    if args.library is not None:
        from crunner_gym.primitives.library import PrimitiveLibrary

        PrimitiveLibrary(args.library)      # a missing or corrupt file: its named error before any trial
    from crunner_gym.robot.realism import load_realism

    load_realism(args.realism)              # an unknown profile: its named error before any trial
    from crunner_gym.config import dotted_overrides, load_yaml, with_overrides
    from crunner_gym.control.params import DEFAULT_CONTROLLER_YAML, load_controller
    from crunner_gym.errors import InputError
    from crunner_gym.gait.walker import DEFAULT_WALKING_YAML, load_walking

    overrides = {}
    trained_with = policy_env_kwargs(policy) if env_of_policy is not None and args.policy_env is None else {}
    for key, flag, settings, yaml_path, load in (
            ("controller", "--controller-set", args.controller_set, DEFAULT_CONTROLLER_YAML, load_controller),
            ("walking", "--walking-set", args.walking_set, DEFAULT_WALKING_YAML, load_walking)):
        overrides[key] = dotted_overrides(settings, load_yaml(yaml_path), flag)
        ours = with_overrides(load(), overrides[key], key)                  # a bad key or value: named now
        trained = trained_with.get(key)
        if trained is not None and with_overrides(load(), trained, f"the policy's {key}") != ours:
            raise InputError(f"the policy was trained on another {key} configuration (its train.json's {key}: "
                             f"{trained!r}); push-eval runs every controller on one, {yaml_path.name} changed by "
                             f"{flag}: repeat the policy's changes there")
    for key, option in WALKING_PROTOCOL_KEYS.items():
        if key in overrides["walking"]:
            raise InputError(f"--walking-set {key}: push-eval sets it by {option}")
    timing_library = _timing_library(args)
    mags = np.arange(0.0, args.impulse_max + 1e-9, args.impulse_step)
    impulses = sorted({float(s * m) + 0.0 for m in mags for s in (1.0, -1.0)})
    jobs = [Job(job_id(controller=c, impulse_Ns=imp, phase=float(ph), trial=i), _trial,
                {"controller": c, "impulse_Ns": imp, "phase": float(ph), "trial": i,
                 "duration_s": args.duration, "speed_mps": args.speed, "library": args.library,
                 "realism": args.realism, "timing_library": timing_library, "policy_env": env_of_policy,
                 "policy_env_kwargs": kwargs_of_policy, "controller_overrides": overrides["controller"],
                 "walking_overrides": overrides["walking"]})
            for c in controllers for imp in impulses for ph in args.phases for i in range(args.trials)]
    out = Path(args.out)
    import functools
    import hashlib

    files = policy_files(policy) if env_of_policy is not None else None
    context = {"command": "push-eval", "duration_s": args.duration, "speed_mps": args.speed, "policy": policy,
               "policy_env": env_of_policy, "policy_env_kwargs": kwargs_of_policy,
               "library": args.library, "realism": args.realism, "controller_set": args.controller_set,
               "walking_set": args.walking_set,
               "policy_sha256": None if files is None else hashlib.sha256(files["policy.zip"]).hexdigest()[:16]}
    with Runner(options_from_args(args, progress=not args.no_progress), state=functools.partial(PolicyFromBytes, files),
                results=out / "trials.json", context=context, desc="push trials", unit="trial") as runner:
        outcome = runner.run(jobs)
    table = {}
    for c in controllers:
        rates = {}
        for imp in impulses:
            ok = [outcome.results[j.id]["recovered"] for j in jobs
                  if j.params["controller"] == c and j.params["impulse_Ns"] == imp and j.id in outcome.results]
            rates[_key(imp)] = float(np.mean(ok)) if ok else None
        largest = {}
        for sign, name in ((1.0, "forward"), (-1.0, "backward")):
            best = 0.0
            for m in mags:
                if rates[_key(sign * m)] is None or rates[_key(sign * m)] < 0.9:
                    break
                best = float(m)
            largest[name] = best
        table[c] = {"success_rate": rates, "largest_90pct_Ns": largest}
    walked = {c: controller_env(c, env_of_policy, args.library, timing_library)[2] for c in controllers}
    bounds = {lib: capturability(lib, args.speed) for lib in set(walked.values())}
    for c in controllers:
        lib = walked[c]
        table[c]["capturability_library"] = lib
        for name, key in (("achieved_over_bound", "impulse_Ns"), ("achieved_over_region_bound", "region_impulse_Ns")):
            limit = bounds[lib][key]["inf"]
            table[c][name] = {d: table[c]["largest_90pct_Ns"][d] / limit[d] if limit[d] > 0 else None
                              for d in ("forward", "backward")}
    plot = _plot(table, impulses, out, bounds)
    return {"protocol": {"impulses_Ns": impulses, "phases": args.phases, "trials": args.trials,
                         "duration_s": args.duration, "speed_mps": args.speed, "library": args.library,
                         "realism": args.realism, "timing_library": timing_library,
                         "controller_set": args.controller_set, "walking_set": args.walking_set},
            "controllers": table, "capturability": {str(lib): b for lib, b in bounds.items()}, "skipped": skipped,
            "policy_env": env_of_policy, "policy_env_kwargs": kwargs_of_policy, "plot": plot,
            "results": str(out / "trials.json"),
            **report(outcome)}


def _plot(table: dict, impulses: list, out: Path, bounds: dict) -> str:
    """Success rate versus impulse per controller; dashed: the capturability bounds (N = inf)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(10, 4))
    for c, row in table.items():
        rates = [row["success_rate"][_key(i)] for i in impulses]
        ax.plot(impulses, [np.nan if r is None else r for r in rates], "o-", label=c)
    for i, (lib, b) in enumerate(bounds.items()):
        limit = b["impulse_Ns"]["inf"]
        name = "shipped library" if lib is None else Path(lib).name
        region = b["region_impulse_Ns"]["inf"]
        for sign, d in ((1.0, "forward"), (-1.0, "backward")):
            ax.axvline(sign * limit[d], color=f"C{7 + i}", ls="--", lw=1,
                       label=f"capturability bound ({name}, T_min {b['step_time_min_s']:.2f} s)" if sign > 0 else None)
            ax.axvline(sign * region[d], color=f"C{7 + i}", ls=":", lw=1,
                       label=f"bound over its (k, T) region ({name})" if sign > 0 else None)
    ax.set_xlabel("push impulse [N s] (+ forward)")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)   # beside the curves, not on them
    ax.set_title("push recovery while walking at 0.175 m/s")
    path = out / "push_recovery.png"
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return str(path)
