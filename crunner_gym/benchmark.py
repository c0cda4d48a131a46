"""Push recovery as a benchmark: walking (:func:`push_recovery`, per controller) and standing
(:class:`StandingPushes`, the inner loop alone).

Walking protocol (:class:`PushProtocol`; ``crunner push-eval`` is its command):

- controllers (:data:`CONTROLLERS`): ``none`` (nominal steps), ``heuristic`` (eq. (17)),
  ``mpc`` (eq. (15)-(16) + eq. (17)), ``mpc-timing`` (the MPC choosing the next step's length
  and duration together, :class:`~crunner_gym.planning.planners.TimingMpcPlanner`, on the 2-D
  library); and each of them ``+rl`` (``mpc+rl``, ...): that planner with a residual policy
  (:class:`PolicySpec`) acting on the env it was trained on, with the keywords it was trained
  with less those the protocol sets (:data:`PROTOCOL_KEYWORDS`). Which env and library a
  controller walks is :func:`trial_env`'s choice;
- the per-tick env at ``speed_mps`` on the flat floor, no reset noise, no randomization, a push
  of ``duration_s`` on the trunk of each impulse 0, ``impulse_step_Ns``, ...,
  ``impulse_max_Ns``, forward (+) and backward (-);
- at each gait phase of ``phases`` (of the nominal step; single support is 0 - 0.75);
- ``trials`` seeded trials per cell: trial i pushes during step :data:`FIRST_PUSHED_STEP` + i,
  so each meets a different state of the walk, and resets with seed i;
- a trial succeeds if the robot has not fallen by the end of the first env step that ends
  :data:`RECOVERY_S` or more after the push (0.1 s steps for the per-tick envs, one gait step
  for the footstep envs);
- every trial is watched tick by tick from the push's onset (:class:`~crunner_gym.failures.FailureWatch`):
  the causes of :data:`~crunner_gym.failures.CAUSES` seen, each with its onset after the push,
  and for a fall its first cause.

The result (:class:`PushRecoveryResult`) holds per controller the success rate at every signed
impulse (and split by gait phase) and the largest impulse per direction recovered with at least :data:`SUCCESS_RATE_MIN`
success (every smaller impulse too), per direction the logistic success curve over every trial
(:func:`~crunner_gym.success_curve.fit_success`: the impulses at 50 % and 90 % success, a bootstrap
interval), per signed impulse the count of the falls' first causes, and beside it the physical limit
(:func:`capturability_bounds`): the N-step capturability bound (N = 1, 2, 3, inf) of a point mass
at this robot's CoM height, with its feet, the step-length range and the shortest step time of
the library the controller walks, and the tighter bound over the library's (k, T) region.

The trials are a sweep (:mod:`crunner_gym.sweep`), one job per (controller, impulse, phase,
trial) on the backend of its :class:`~crunner_gym.sweep.SweepOptions`; with a results file
every trial is saved as it finishes and a resumed sweep goes on from there.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import gymnasium as gym
import numpy as np

from crunner_gym.config import with_overrides
from crunner_gym.control.params import DEFAULT_CONTROLLER_YAML, load_controller
from crunner_gym.envs import ENV_IDS  # (the import registers the env ids)
from crunner_gym.envs.task import default_timing_library
from crunner_gym.errors import InputError
from crunner_gym.failures import CAUSES, FailureWatch
from crunner_gym.gait.walker import DEFAULT_WALKING_YAML, load_walking
from crunner_gym.planning.capturability import capture_bound, region_capture_bound
from crunner_gym.paths import PRIMITIVE_LIBRARY
from crunner_gym.primitives.grid import feasible_region
from crunner_gym.profiles import DEFAULT as DEFAULT_PROFILE
from crunner_gym.profiles import LOADERS, load_profile
from crunner_gym.pushes import Push
from crunner_gym.robot.realism import load_realism
from crunner_gym.success_curve import fit_success
from crunner_gym.sweep import Job, Outcome, Runner, SweepOptions, job_id, report
from crunner_gym.system import WalkingSystem

PLANNER_CONTROLLERS = ("none", "heuristic", "mpc", "mpc-timing")
RL = "+rl"                  # a planner with the residual policy
CONTROLLERS = PLANNER_CONTROLLERS + tuple(c + RL for c in PLANNER_CONTROLLERS)
TIMING_PLANNERS = ("mpc-timing",)     # the planners choosing step durations: they walk the 2-D library
ZERO_ACTION_ENV = ENV_IDS[0]        # the per-tick env a planner alone walks (the zero action), on either library
FIRST_PUSHED_STEP = 5       # trial i pushes during gait step FIRST_PUSHED_STEP + i
RECOVERY_S = 4.0            # a trial succeeds if not fallen this long after its push [s]
SUCCESS_RATE_MIN = 0.9      # the largest impulse "recovered": every one up to it at this rate or more
TRIAL_FORMAT = "recovered+causes"   # what a trial's result holds (a results file of another format: refused on resume)
DIRECTIONS = ((1.0, "forward"), (-1.0, "backward"))
CAPTURE_STEPS = (1, 2, 3, math.inf)
# a policy's training keywords the protocol replaces (those of the trial's gym.make, and the
# episode's length and randomization: the trial runs RECOVERY_S past its push on the nominal robot)
PROTOCOL_KEYWORDS = ("step_planner", "target_speed_mps", "reset_noise_scale", "library", "realism", "pushes",
                     "terrain", "controller", "walking", "profile", "episode_s", "randomization")
# walking.yaml's keys the protocol sets itself (by the controller and by speed_mps)
WALKING_PROTOCOL_KEYS = {"step_planner": "controllers", "target_speed_mps": "speed_mps"}


def _number(name: str, value, lower: float, strict: bool) -> float:
    """``value`` as a float; InputError naming ``PushProtocol.<name>`` unless finite and above
    ``lower`` (``strict``: >, else >=)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"PushProtocol.{name} must be a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and (v > lower if strict else v >= lower)):
        raise InputError(f"PushProtocol.{name} must be finite and {'>' if strict else '>='} {lower:g}, got {value!r}")
    return v


def _overrides(name: str, value, base_yaml: Path, load: Callable) -> dict:
    """A nested mapping of config fields to change (None: none), checked against the file now."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise InputError(f"PushProtocol.{name} must be a mapping of {base_yaml.name}'s fields to change, "
                         f"got {type(value).__name__}")
    overrides = {str(k): v for k, v in value.items()}
    with_overrides(load(), overrides or None, f"PushProtocol.{name}")      # a bad key or value: named now
    return overrides


@dataclass(frozen=True)
class PushProtocol:
    """The walking push-recovery protocol (see the module docstring); every field validated,
    a bad one an :class:`~crunner_gym.errors.InputError` naming it.

    ``library``: the 1-D library file (None: the shipped one); ``timing_library``: the 2-D
    library folder (``ssp_*.npz``) the timing planners and the policies of 2-D envs walk
    (None: the shipped one where it exists, else ``library``); ``realism``: a profile of
    ``configs/realism.yaml``; ``controller`` / ``walking``: nested mappings of fields of
    ``configs/controller.yaml`` / ``configs/walking.yaml`` to change for every controller alike
    (``walking`` may not set ``step_planner`` or ``target_speed_mps``: the controllers and
    ``speed_mps`` do); ``profile``: a named configuration of ``configs/profiles.yaml`` beneath
    those changes (None: ``default``, the files as they are)."""

    impulse_max_Ns: float = 60.0
    impulse_step_Ns: float = 5.0
    phases: Sequence[float] = (0.0, 0.25, 0.5, 0.75)
    trials: int = 2
    duration_s: float = 0.1
    speed_mps: float = 0.175
    library: str | None = None
    timing_library: str | None = None
    realism: str = "ideal"
    controller: Mapping[str, Any] | None = None
    walking: Mapping[str, Any] | None = None
    profile: str | None = None

    def __post_init__(self) -> None:
        put = functools.partial(object.__setattr__, self)
        put("impulse_max_Ns", _number("impulse_max_Ns", self.impulse_max_Ns, 0.0, strict=False))
        put("impulse_step_Ns", _number("impulse_step_Ns", self.impulse_step_Ns, 0.0, strict=True))
        put("duration_s", _number("duration_s", self.duration_s, 0.0, strict=True))
        put("speed_mps", _number("speed_mps", self.speed_mps, 0.0, strict=True))
        if isinstance(self.trials, bool) or not isinstance(self.trials, (int, np.integer)) or self.trials < 1:
            raise InputError(f"PushProtocol.trials must be an integer >= 1, got {self.trials!r}")
        put("trials", int(self.trials))
        if isinstance(self.phases, (str, bytes)) or not isinstance(self.phases, Sequence) or not self.phases:
            raise InputError(f"PushProtocol.phases must be a non-empty sequence of gait phases, got {self.phases!r}")
        phases = tuple(_number("phases", ph, 0.0, strict=False) for ph in self.phases)
        if not all(ph < 1.0 for ph in phases):
            raise InputError(f"PushProtocol.phases must lie in [0, 1), got {list(self.phases)}")
        put("phases", phases)
        for name in ("library", "timing_library", "realism"):
            value = getattr(self, name)
            if isinstance(value, Path):
                put(name, str(value))
            elif not (isinstance(value, str) or (value is None and name != "realism")):
                raise InputError(f"PushProtocol.{name} must be a path (str){' or None' * (name != 'realism')}, "
                                 f"got {value!r}")
        load_profile(self.profile)      # a wrong type or an unknown name: a ConfigError naming it
        put("controller", _overrides("controller", self.controller, DEFAULT_CONTROLLER_YAML, load_controller))
        put("walking", _overrides("walking", self.walking, DEFAULT_WALKING_YAML, load_walking))
        for key, by in WALKING_PROTOCOL_KEYS.items():
            if key in self.walking:
                raise InputError(f"PushProtocol.walking.{key}: the protocol sets it by its {by}")

    @property
    def magnitudes_Ns(self) -> np.ndarray:
        """The impulse magnitudes 0, step, ..., max [N s], ascending."""
        return np.arange(0.0, self.impulse_max_Ns + 1e-9, self.impulse_step_Ns)

    @property
    def impulses_Ns(self) -> list[float]:
        """The signed impulses [N s], ascending (+ forward)."""
        return sorted({float(s * m) + 0.0 for m in self.magnitudes_Ns for s in (1.0, -1.0)})   # + 0.0: no -0.0

    def walked_library(self, two_d: bool) -> str:
        """The library file or folder a controller walks: the 2-D one (``timing_library``, the
        shipped folder where it has files, else the 1-D one) or the 1-D one (``library``, the
        shipped file)."""
        one_d = self.library if self.library is not None else str(PRIMITIVE_LIBRARY)
        if not two_d:
            return one_d
        return self.timing_library or default_timing_library() or one_d

    def as_json(self) -> dict:
        return {"impulses_Ns": self.impulses_Ns, "phases": list(self.phases), "trials": self.trials,
                "duration_s": self.duration_s, "speed_mps": self.speed_mps, "library": self.library,
                "realism": self.realism, "timing_library": self.walked_library(True),
                "controller": self.controller, "walking": self.walking, "profile": self.profile}

    def configuration(self, key: str, changes: Any = None):
        """The ``controller`` or ``walking`` configuration a trial runs: the protocol's profile with
        ``changes`` (None: the protocol's) on top."""
        prof = load_profile(self.profile)
        changes = (getattr(self, key) or None) if changes is None else changes
        return with_overrides(LOADERS[key](), prof.overrides(key, changes), f"PushProtocol.{key}")


@dataclass(frozen=True)
class PolicySpec:
    """A residual policy for the ``+rl`` controllers, in a form the runtime can run without the
    learning code: ``env_id`` the env it acts on, ``factory`` a picklable callable without
    arguments that returns the policy as ``observation -> action`` (called once in each sweep
    worker, at its first ``+rl`` trial), ``env_kwargs`` the ``gym.make`` keywords it was trained
    with (JSON, as a run's ``train.json`` keeps them; those of :data:`PROTOCOL_KEYWORDS` are the
    protocol's, and a ``controller`` or ``walking`` among them must be the protocol's too),
    ``name`` where it came from and ``digest`` a hash of its files (both for a resumed sweep:
    the same policy or an error)."""

    env_id: str
    factory: Callable[[], Callable[[np.ndarray], np.ndarray]]
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    name: str | None = None
    digest: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.env_id, str) or self.env_id not in gym.registry:
            raise InputError(f"PolicySpec.env_id must be a registered env id, got {self.env_id!r}")
        if not callable(self.factory):
            raise InputError(f"PolicySpec.factory must be callable, got {self.factory!r}")
        if not isinstance(self.env_kwargs, Mapping):
            raise InputError(f"PolicySpec.env_kwargs must be a mapping of gym.make keywords, got {self.env_kwargs!r}")

    @property
    def acting_kwargs(self) -> dict:
        """The training keywords the policy acts with in a trial (the action's scales, e.g.)."""
        return {k: v for k, v in self.env_kwargs.items() if k not in PROTOCOL_KEYWORDS}

    @property
    def profile(self) -> str:
        """The profile the policy was trained on: its ``profile`` keyword, else its env id's
        registered one, else ``default``."""
        registered = gym.spec(self.env_id).kwargs.get("profile")
        return self.env_kwargs.get("profile") or registered or DEFAULT_PROFILE

    def check_configs(self, protocol: PushProtocol) -> None:
        """InputError when the policy was trained on another profile than the protocol runs every
        controller on, or with changes to the inner loop (``controller``) or the walking
        configuration that the protocol does not make (a protocol may change what the policy's
        training left as it was: an ablation of the policy's system)."""
        ours = protocol.profile or DEFAULT_PROFILE
        theirs = load_profile(self.profile)
        if any(with_overrides(load(), theirs.overrides(key), "the policy's profile") != protocol.configuration(key, {})
               for key, load in LOADERS.items()):
            raise InputError(f"the policy was trained on the profile {self.profile!r}, the protocol runs every "
                             f"controller on {ours!r}: run the protocol on the policy's profile")
        for key in LOADERS:
            trained = self.env_kwargs.get(key)
            if trained is not None and protocol.configuration(key, trained) != protocol.configuration(key):
                raise InputError(f"the policy was trained on another {key} configuration (its {key}: {trained!r}); "
                                 f"the protocol runs every controller on one ({key}: {getattr(protocol, key)!r}): "
                                 f"repeat the policy's changes there")


def _walks_2d(env_id: str, kwargs: dict) -> bool:
    """Whether ``env_id`` made with ``kwargs`` walks a 2-D library by default."""
    env = gym.make(env_id, **kwargs)
    try:
        return len(env.unwrapped.system.source.grid.libraries) > 1
    finally:
        env.close()


def trial_env(controller: str, protocol: PushProtocol, policy: PolicySpec | None = None) -> tuple[str, dict]:
    """(env id, ``gym.make`` keywords) of ``controller``'s trials: the library kind decides
    first, the 2-D one for the timing planners (:data:`TIMING_PLANNERS`) and for a policy trained
    on one (its ``library`` keyword's kind: a folder, not a ``.npz`` file; without the keyword its
    env's default), else the 1-D one (the protocol's files of that kind: a policy trained on a 1-D
    library is compared with its planner alone on the same library); a planner alone walks the per-tick env
    (:data:`ZERO_ACTION_ENV`) on that library with the zero action, ``P+rl`` the policy's env
    with planner P and the policy's acting keywords. The protocol's keywords: its speed, library, realism,
    configuration overrides, the flat floor, no reset noise (the exact start: the protocol
    varies the pushed step, not the start) and no random pushes (its push only)."""
    if controller not in CONTROLLERS:
        raise InputError(f"unknown controller {controller!r}; choose from {', '.join(CONTROLLERS)}")
    planner = controller.removesuffix(RL)
    if controller.endswith(RL):
        if policy is None:
            raise InputError(f"controller {controller}: a +rl controller needs a policy")
        env_id, kwargs = policy.env_id, policy.acting_kwargs
        trained = policy.env_kwargs.get("library")
        two_d = _walks_2d(env_id, kwargs) if trained is None else Path(trained).suffix != ".npz"
    else:
        two_d = planner in TIMING_PLANNERS
        env_id, kwargs = ZERO_ACTION_ENV, {}
    return env_id, {**kwargs, "step_planner": planner, "target_speed_mps": protocol.speed_mps,
                    "reset_noise_scale": 0.0, "library": protocol.walked_library(two_d),
                    "realism": protocol.realism, "pushes": None, "terrain": "flat",
                    "controller": protocol.controller or None, "walking": protocol.walking or None,
                    "profile": protocol.profile}


def capturability_bounds(library: str | None, speed_mps: float) -> dict:
    """The N-step capturability bounds (:mod:`crunner_gym.planning.capturability`) of the robot
    walking ``library`` (a 1-D file, a 2-D folder or None: the shipped one) at ``speed_mps``: CoM
    height at the start state, the feet's CoP range, its longest forward / backward step, its
    shortest step; ``impulse_Ns`` {N: {"forward", "backward"}} with the shortest step time and the
    longest steps together, ``region_impulse_Ns`` over the library's (k, T) region, each duration
    with its own longest step."""
    system = WalkingSystem(library=library)
    system.walker.reset()
    region = feasible_region(system.source)
    z = float(system.sim.com()[1])
    k_fwd, k_bwd = max(region.k_hi_m), max(-min(region.k_lo_m), 0.0) + 0.0     # + 0.0: no -0.0
    T_min = region.duration_s(region.ssp_s[0])
    foot, mass = system.nominal_robot.foot, system.sim.total_mass_kg
    bounds = {str(n): capture_bound(n, mass, z, k_fwd, k_bwd, T_min, foot.cop_range_m, speed_mps)
              for n in CAPTURE_STEPS}
    T = [region.duration_s(s) for s in region.ssp_s]
    fwd, bwd = list(zip(region.k_hi_m, T)), [(max(-lo, 0.0), t) for lo, t in zip(region.k_lo_m, T)]
    coupled = {str(n): region_capture_bound(n, mass, z, fwd, bwd, foot.cop_range_m, speed_mps) for n in CAPTURE_STEPS}
    return {"com_height_m": z, "step_forward_max_m": k_fwd, "step_backward_max_m": k_bwd, "step_time_min_s": T_min,
            "cop_range_m": list(foot.cop_range_m), "speed_mps": speed_mps,
            "impulse_Ns": _impulses(bounds), "region_impulse_Ns": _impulses(coupled)}


def _impulses(bounds: dict) -> dict:
    """{N: {"forward", "backward"} [N s]} of capture bounds by N."""
    return {n: {"forward": b.impulse_forward_Ns, "backward": b.impulse_backward_Ns} for n, b in bounds.items()}


def impulse_key(impulse_Ns: float) -> str:
    """A signed impulse as the JSON keys write it: ``"+10.0"``, ``"-5.0"``, ``"+0.0"``."""
    return f"{float(impulse_Ns) + 0.0:+.1f}"     # + 0.0: no "-0.0"


class _WorkerPolicy:
    """A sweep worker's state: the policy of a :class:`PolicySpec`, made at its first use."""

    def __init__(self, factory: Callable | None):
        self.factory, self.policy = factory, None

    def get(self) -> Callable[[np.ndarray], np.ndarray]:
        if self.policy is None:
            self.policy = self.factory()
        return self.policy


def push_trial(env_id: str, env_kwargs: dict, impulse_Ns: float, phase: float, trial: int, duration_s: float,
               policy: Callable[[np.ndarray], np.ndarray] | None = None, observers: Sequence[Callable] = ()) -> dict:
    """One trial of the protocol on ``gym.make(env_id, **env_kwargs)`` (:func:`trial_env`'s):
    a push of ``impulse_Ns`` over ``duration_s`` at gait phase ``phase`` of step
    :data:`FIRST_PUSHED_STEP` + ``trial``, reset with seed ``trial``, the zero action or
    ``policy``'s; ``observers``: callables of the env's task (after the reset) that return an
    observer of its ticks (e.g. a recorder), beside the failure watch. Returns {"recovered": not fallen by the end of the first env
    step that ends :data:`RECOVERY_S` or more after the push, "cause": the fall's first cause
    (None when recovered), "causes": {cause: onset [s after the push's onset]} of every cause
    seen, "push_s": the push's onset [s], "end_s": where the trial ended [s]}."""
    env = gym.make(env_id, **env_kwargs)
    step_s = env.unwrapped.walker.primitive_for(0.0).duration_s
    t_push = (FIRST_PUSHED_STEP + trial + phase) * step_s
    pushes = [Push.from_impulse(impulse_Ns, duration_s, t_push)] if impulse_Ns != 0.0 else []
    obs, _ = env.reset(seed=trial, options={"pushes": pushes})
    task = env.unwrapped.task
    watch = FailureWatch(task, t_push)
    task.observers.extend([watch, *(make(task) for make in observers)])
    fell = False
    while env.unwrapped.sim.time < t_push + RECOVERY_S:
        action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype) if policy is None else policy(obs)
        obs, _, fell, truncated, _ = env.step(action)
        if fell or truncated:
            break
    end_s = env.unwrapped.sim.time
    env.close()
    return {"recovered": not fell, "cause": watch.first_cause if fell else None, "causes": watch.causes,
            "push_s": t_push, "end_s": end_s}


def _trial(worker: _WorkerPolicy, job: dict) -> dict:
    """One push trial (a sweep job): :func:`push_trial`'s "recovered", "cause" and "causes"."""
    policy = worker.get() if job["policy"] else None
    r = push_trial(job["env_id"], job["env_kwargs"], job["impulse_Ns"], job["phase"], job["trial"], job["duration_s"],
                   policy)
    return {k: r[k] for k in ("recovered", "cause", "causes")}


@dataclass(frozen=True)
class ControllerResult:
    """One controller's figures: ``success_rate`` {signed impulse [N s]: rate over the trials
    that ran, None if none did}, ``largest_90pct_Ns`` {"forward", "backward"}: the largest
    impulse recovered at :data:`SUCCESS_RATE_MIN` or more (every smaller one too), the env and
    library it walked, the achieved impulse over the capturability bound (N = inf) of that
    library, plain and over its (k, T) region (None where the bound is 0), ``fit`` {"forward",
    "backward"}: the logistic success curve over the direction's trials (the zero impulse's in
    both; :func:`~crunner_gym.success_curve.fit_success`), and ``failure_causes`` {signed impulse
    [N s]: {cause: trials that fell with it first}} over every cause of
    :data:`~crunner_gym.failures.CAUSES`, and ``causes_seen`` {cause: {"fell", "recovered"}: trials
    in which it was seen at all}: a cause seen as often in recovered trials says little of a fall;
    ``success_by_phase`` {signed impulse [N s]: {gait phase: rate over that phase's trials}}: where
    in the step a controller loses pushes."""

    env_id: str
    library: str
    success_rate: dict[float, float | None]
    largest_90pct_Ns: dict[str, float]
    achieved_over_bound: dict[str, float | None]
    achieved_over_region_bound: dict[str, float | None]
    fit: dict[str, dict]
    failure_causes: dict[float, dict[str, int]]
    causes_seen: dict[str, dict[str, int]]
    success_by_phase: dict[float, dict[float, float | None]]

    def as_json(self) -> dict:
        return {"success_rate": {impulse_key(i): r for i, r in self.success_rate.items()},
                "success_by_phase": {impulse_key(i): {f"{ph:g}": r for ph, r in rates.items()}
                                     for i, rates in self.success_by_phase.items()},
                "largest_90pct_Ns": self.largest_90pct_Ns, "capturability_library": self.library,
                "achieved_over_bound": self.achieved_over_bound,
                "achieved_over_region_bound": self.achieved_over_region_bound, "env_id": self.env_id,
                "fit": self.fit}


@dataclass(frozen=True)
class PushRecoveryResult:
    """What :func:`push_recovery` gives back: the protocol, per controller its
    :class:`ControllerResult`, the capturability bounds by library walked
    (:func:`capturability_bounds`), the policy's env and acting keywords (None and {} without
    one), the sweep's outcome (``failed`` trials, trials reused from the results file and run
    now) and where the results file is."""

    protocol: PushProtocol
    controllers: dict[str, ControllerResult]
    capturability: dict[str, dict]
    policy_env: str | None
    policy_env_kwargs: dict
    outcome: Outcome
    results: str | None

    @property
    def all_trials_ran(self) -> bool:
        """No trial failed twice (every cell's rate is over all its trials)."""
        return not self.outcome.failed

    def to_json(self) -> dict:
        """The JSON ``crunner push-eval`` prints: ``protocol``, ``controllers`` (per controller
        ``success_rate`` keyed ``"+10.0"`` etc., ``success_by_phase`` {impulse key: {phase: rate}},
        ``largest_90pct_Ns``, ``capturability_library``,
        ``achieved_over_bound``, ``achieved_over_region_bound``, ``env_id``, ``fit`` {"forward",
        "backward"} of :func:`~crunner_gym.success_curve.fit_success`), ``failure_causes``
        {controller: {signed impulse key: {cause: count}}} with every name of
        :data:`~crunner_gym.failures.CAUSES` as a key (the falls' first causes), ``causes_seen``
        {controller: {cause: {"fell", "recovered"}}} (trials in which each cause was seen at all),
        ``capturability`` by library, ``policy_env``, ``policy_env_kwargs``, ``results``, and the sweep's ``failed``,
        ``success`` (every trial ran: none failed twice; not whether the robot recovered),
        ``jobs_reused``, ``jobs_run``."""
        return {"protocol": self.protocol.as_json(),
                "controllers": {c: row.as_json() for c, row in self.controllers.items()},
                "failure_causes": {c: {impulse_key(i): counts for i, counts in row.failure_causes.items()}
                                   for c, row in self.controllers.items()},
                "causes_seen": {c: row.causes_seen for c, row in self.controllers.items()},
                "capturability": self.capturability, "policy_env": self.policy_env,
                "policy_env_kwargs": self.policy_env_kwargs, "results": self.results, **report(self.outcome)}


def _largest(rates: dict[float, float | None], magnitudes: np.ndarray, sign: float) -> float:
    """The largest magnitude up to which every impulse in direction ``sign`` was recovered at
    :data:`SUCCESS_RATE_MIN` or more [N s]."""
    best = 0.0
    for m in magnitudes:
        rate = rates[float(sign * m) + 0.0]
        if rate is None or rate < SUCCESS_RATE_MIN:
            break
        best = float(m)
    return best


def push_recovery(controllers: Sequence[str], protocol: PushProtocol = PushProtocol(),
                  policy: PolicySpec | None = None, sweep: SweepOptions | None = None,
                  results: str | Path | None = None) -> PushRecoveryResult:
    """Run the walking push-recovery protocol (module docstring) for ``controllers`` (names of
    :data:`CONTROLLERS`; the ``+rl`` ones need ``policy``) on the sweep backend of ``sweep``
    (default: one process per CPU, a progress bar), every trial saved into ``results`` (a JSON
    file, optional; ``sweep.resume`` takes the finished trials from it). Everything is checked
    before the first trial: the controllers, the policy's configurations, the libraries and the
    realism profile (named errors)."""
    if isinstance(controllers, str) or not controllers:
        raise InputError(f"controllers must be a non-empty list of names, got {controllers!r}")
    controllers = list(dict.fromkeys(controllers))
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise InputError(f"unknown controllers {unknown}; choose from {', '.join(CONTROLLERS)}")
    if not isinstance(protocol, PushProtocol):
        raise InputError(f"protocol must be a PushProtocol, got {type(protocol).__name__}")
    rl = any(c.endswith(RL) for c in controllers)
    if rl and policy is None:
        raise InputError(f"controllers {[c for c in controllers if c.endswith(RL)]} need a policy")
    if rl:
        policy.check_configs(protocol)
    envs = {c: trial_env(c, protocol, policy) for c in controllers}
    walked = {c: kwargs["library"] for c, (_, kwargs) in envs.items()}
    load_realism(protocol.realism)          # an unknown profile, a missing or corrupt library: named now
    bounds = {lib: capturability_bounds(lib, protocol.speed_mps) for lib in dict.fromkeys(walked.values())}
    impulses = protocol.impulses_Ns
    jobs = [Job(job_id(controller=c, impulse_Ns=imp, phase=ph, trial=i), _trial,
                {"controller": c, "impulse_Ns": imp, "phase": ph, "trial": i, "duration_s": protocol.duration_s,
                 "env_id": envs[c][0], "env_kwargs": envs[c][1], "policy": c.endswith(RL)})
            for c in controllers for imp in impulses for ph in protocol.phases for i in range(protocol.trials)]
    acting = policy.acting_kwargs if rl else {}
    context = {"benchmark": "push-recovery", "duration_s": protocol.duration_s, "speed_mps": protocol.speed_mps,
               "library": protocol.library, "timing_library": protocol.walked_library(True),
               "realism": protocol.realism, "controller": protocol.controller, "walking": protocol.walking,
               "profile": protocol.profile, "policy": policy.name if rl else None, "policy_env": policy.env_id if rl else None,
               "policy_env_kwargs": acting, "policy_sha256": policy.digest if rl else None,
               "trial_format": TRIAL_FORMAT}
    state = functools.partial(_WorkerPolicy, policy.factory if rl else None)
    with Runner(sweep, state=state, results=results, context=context, desc="push trials", unit="trial") as runner:
        outcome = runner.run(jobs)
    rows = {}
    for c in controllers:
        by_phase = [(j.params["impulse_Ns"], j.params["phase"], outcome.results[j.id]) for j in jobs
                    if j.params["controller"] == c and j.id in outcome.results]
        ran = [(i, r) for i, _, r in by_phase]
        rates, phase_rates, causes = {}, {}, {}
        for imp in impulses:
            ok = [r["recovered"] for i, r in ran if i == imp]
            rates[imp] = float(np.mean(ok)) if ok else None
            phase_rates[imp] = {}
            for ph in protocol.phases:
                at = [r["recovered"] for i, p, r in by_phase if i == imp and p == ph]
                phase_rates[imp][ph] = float(np.mean(at)) if at else None
            first = [r["cause"] for i, r in ran if i == imp and not r["recovered"]]
            causes[imp] = {cause: first.count(cause) for cause in CAUSES}
        seen = {cause: {"fell": sum(cause in r["causes"] for _, r in ran if not r["recovered"]),
                        "recovered": sum(cause in r["causes"] for _, r in ran if r["recovered"])} for cause in CAUSES}
        largest = {d: _largest(rates, protocol.magnitudes_Ns, sign) for sign, d in DIRECTIONS}
        fit = {d: fit_success([abs(i) for i, _ in ran if sign * i >= 0.0],
                              [r["recovered"] for i, r in ran if sign * i >= 0.0]) for sign, d in DIRECTIONS}
        ratios = {}
        for name, key in (("achieved_over_bound", "impulse_Ns"), ("achieved_over_region_bound", "region_impulse_Ns")):
            limit = bounds[walked[c]][key]["inf"]
            ratios[name] = {d: largest[d] / limit[d] if limit[d] > 0 else None for d in ("forward", "backward")}
        rows[c] = ControllerResult(env_id=envs[c][0], library=walked[c], success_rate=rates,
                                   largest_90pct_Ns=largest, **ratios, fit=fit, failure_causes=causes,
                                   causes_seen=seen, success_by_phase=phase_rates)
    return PushRecoveryResult(protocol=protocol, controllers=rows, capturability=bounds,
                              policy_env=policy.env_id if rl else None, policy_env_kwargs=acting, outcome=outcome,
                              results=None if results is None else str(results))


# ---- standing --------------------------------------------------------------------------------

SETTLE_S = 0.5             # double support before a standing push [s]
# the recovery criterion after a standing push (a fall is the one criterion of configs/walking.yaml):
RECOVERY_COM_ERROR_MAX_M = 0.15    # the CoM once farther than this from its reference: not recovered (run stops)
RECOVERED_COM_ERROR_M = 0.02       # at the end: the CoM this near its start ...
RECOVERED_COM_SPEED_M_S = 0.05     # ... and this slow ...
FEET_MOVED_MAX_M = 0.01            # ... and neither foot slid or stepped further


class StandingPushes:
    """Pushes on the standing robot (no stepping): runs of ``rollout`` (a
    :class:`~crunner_gym.rollout.Rollout` of ``stander``, a
    :class:`~crunner_gym.control.standing.Stander`) from fresh double-support starts at the
    posture ``y0``: :data:`SETTLE_S`, a push of ``duration_s``, ``recover_s``. Tallies the ticks
    and wall time of the runs without observers, the QP-infeasible ticks and the wrench
    violations over all runs."""

    def __init__(self, rollout, stander, y0: np.ndarray, duration_s: float = 0.1, recover_s: float = 3.0):
        for name, v in (("duration_s", duration_s), ("recover_s", recover_s)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"StandingPushes {name} must be > 0, got {v}")
        self.rollout, self.stander, self.duration_s = rollout, stander, duration_s
        self.hold = stander.hold(y0, SETTLE_S + duration_s + recover_s, "push")
        self.com0 = stander.com_of(y0)
        self.unobserved_ticks, self.unobserved_wall_s, self.qp_infeasible, self.violations = 0, 0.0, 0, 0

    def recovered(self, impulse_Ns: float, observers: Sequence[Callable] = ()) -> bool:
        """Settle, push, recover: no fall, the CoM never beyond :data:`RECOVERY_COM_ERROR_MAX_M` of
        its reference, and at the end near its start and slow, the feet where they were."""
        r, sim = self.rollout, self.rollout.sim
        self.stander.follow([self.hold])
        r.reset([Push.from_impulse(impulse_Ns, self.duration_s, SETTLE_S)])
        feet0 = [sim.foot_pose(s) for s in (0, 1)]
        lost = []

        def watch(info) -> None:
            if np.hypot(*info.com_error[:2]) > RECOVERY_COM_ERROR_MAX_M:
                lost.append(True)

        wall0 = time.perf_counter()
        n = r.run(max_ticks=self.hold.ticks, observers=[*observers, watch], stop=lambda: bool(lost))
        if not observers:
            self.unobserved_ticks += n
            self.unobserved_wall_s += time.perf_counter() - wall0
        self.qp_infeasible += r.qp_infeasible_ticks
        self.violations += self.stander.violation_ticks
        if r.fell or lost:
            return False
        feet_moved = max(np.abs(sim.foot_pose(s)[:2] - feet0[s][:2]).max() for s in (0, 1))
        return bool(np.hypot(*(sim.com() - self.com0)) < RECOVERED_COM_ERROR_M
                    and np.hypot(*sim.com_velocity()) < RECOVERED_COM_SPEED_M_S
                    and feet_moved < FEET_MOVED_MAX_M)

    def largest(self, sign: float, impulse_max_Ns: float, iterations: int) -> float:
        """Largest recovered impulse [N s] in direction ``sign`` (+1 forward, -1 backward) by
        ``iterations`` bisection steps on [0, ``impulse_max_Ns``] (``impulse_max_Ns`` itself if
        it is recovered)."""
        lo, hi = 0.0, impulse_max_Ns
        if self.recovered(sign * hi):
            return hi
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            if self.recovered(sign * mid):
                lo = mid
            else:
                hi = mid
        return lo


__all__ = ["CONTROLLERS", "ControllerResult", "PolicySpec", "PushProtocol", "PushRecoveryResult", "StandingPushes",
           "capturability_bounds", "impulse_key", "push_recovery", "push_trial", "trial_env"]
