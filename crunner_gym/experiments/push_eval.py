"""``crunner push-eval``: push recovery while walking, per controller.

The protocol and its figures are :mod:`crunner_gym.benchmark`'s (:func:`~crunner_gym.benchmark.push_recovery`:
controllers, impulses, phases, trials, the success criterion, the capturability bounds); this
command parses its options into a :class:`~crunner_gym.benchmark.PushProtocol`, loads the
residual policy of the ``+rl`` controllers, runs the benchmark and reports:

- ``--controllers``: ``none``, ``heuristic``, ``mpc``, ``mpc-timing`` and each with ``+rl``
  (that planner with the residual policy ``--policy``, default the shipped one; the ``+rl``
  controllers are skipped, and listed in ``skipped``, when it does not exist). The policy acts on
  the env it was trained on (``--policy-env``, default its run's ``train.json``) with the keywords
  it was trained with (``hyperparams.env_kwargs``, not with ``--policy-env``) less the protocol's
  own; a policy whose observation or action is not its env's is refused, and one trained on
  another inner loop or walking configuration (its env's profile and its changes) than the
  protocol's (``--profile``, ``--controller-set``, ``--walking-set``) is skipped with the reason
  (refused when only ``+rl`` controllers were asked for);
- ``--profile NAME``: every controller on a named configuration of ``configs/profiles.yaml``
  (``paper``: the paper's inner loop, on which the shipped policy was trained);
- ``--impulse-max`` / ``--impulse-step`` (signed impulses 0, step, ..., max, both directions),
  ``--phases``, ``--trials``, ``--duration``, ``--speed``, ``--library``, ``--timing-library``
  (the 2-D library of ``mpc-timing`` and of the policies of 2-D envs), ``--realism``;
- ``--controller-set KEY=VALUE`` changes the inner loop (``configs/controller.yaml``) of every
  controller alike, e.g. ``balancer.com_damping_ratio=0.7``: how much of the recovery is the
  balancer's; ``--walking-set KEY=VALUE`` changes ``configs/walking.yaml`` alike, e.g.
  ``adjustment.b0=0`` with ``adjustment.b1=0``: eq. (17)'s landing shift off (its
  ``step_planner`` and ``target_speed_mps`` are ``--controllers``' and ``--speed``'s).

Prints :meth:`~crunner_gym.benchmark.PushRecoveryResult.to_json` (per controller the success
rate at every signed impulse, also per gait phase, the largest impulse per direction recovered at 90 % or more, the
library it walked and achieved / bound) with ``protocol.controller_set`` /
``protocol.walking_set`` (the options as given), ``skipped`` and ``plot`` added; ``success`` is
whether every trial ran (none failed twice; the command then exits 1), not whether the robot
recovered. Writes a PNG plot of success rate versus impulse into ``--out`` (each controller its
own marker and line style, the curves offset a little so identical ones stay visible), with the
capturability bounds, and below it the falls' first causes per impulse and controller (stacked
bars; the JSON's ``failure_causes``; the JSON's ``fit`` per controller and direction: the
logistic success curve's impulses at 50 % and 90 %).

The trials are a sweep (:mod:`crunner_gym.sweep`): ``--workers`` local processes (default one
per CPU), or ``--ray ADDRESS``; every trial goes into ``--out``/trials.json as it finishes,
``--resume`` goes on from there after an interruption; a trial that fails twice is listed in
``failed`` (its cell's rate is over the trials that ran).
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import sys
from pathlib import Path

import gymnasium as gym

from crunner_gym.benchmark import CONTROLLERS, RL, PolicySpec, PushProtocol, PushRecoveryResult, push_recovery
from crunner_gym.config import dotted_overrides, load_yaml
from crunner_gym.control.params import DEFAULT_CONTROLLER_YAML
from crunner_gym.envs import REGISTERED_ENV_IDS
from crunner_gym.errors import InputError
from crunner_gym.gait.walker import DEFAULT_WALKING_YAML
from crunner_gym.paths import POLICY
from crunner_gym.sweep import add_arguments as add_sweep_arguments
from crunner_gym.sweep import options_from_args

DEFAULTS = PushProtocol()
# the plot's per-controller vertical offset: identical curves side by side, not on top of each other
PLOT_OFFSET = 0.012


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controllers", nargs="+", default=["none", "heuristic", "mpc", "mpc+rl", "mpc-timing"],
                   help="controllers to compare: none, heuristic, mpc, mpc-timing (step length and duration "
                        "together), each also with the residual policy: mpc+rl, heuristic+rl, ...")
    p.add_argument("--impulse-max", type=float, default=DEFAULTS.impulse_max_Ns, help="largest impulse [N s]")
    p.add_argument("--impulse-step", type=float, default=DEFAULTS.impulse_step_Ns, help="impulse increment [N s]")
    p.add_argument("--phases", type=float, nargs="+", default=list(DEFAULTS.phases), help="gait phases in [0, 1)")
    p.add_argument("--timing-library", default=None,
                   help="2-D library folder (ssp_*.npz) for mpc-timing and the policies of 2-D envs (None: "
                        "optimization/data/timing if it has files, else --library)")
    p.add_argument("--trials", type=int, default=DEFAULTS.trials, help="seeded trials per cell")
    p.add_argument("--duration", type=float, default=DEFAULTS.duration_s, help="push duration [s]")
    p.add_argument("--speed", type=float, default=DEFAULTS.speed_mps, help="target speed [m/s]")
    p.add_argument("--library", default=None, help="primitive library file (None: the shipped one)")
    p.add_argument("--realism", default=DEFAULTS.realism, help="non-idealities: a profile of configs/realism.yaml")
    add_override_arguments(p)
    p.add_argument("--policy", default=None, help="residual policy of the +rl controllers (None: the shipped one)")
    p.add_argument("--policy-env", default=None,
                   help="env id the policy acts on (None: the one it was trained on, its train.json's)")
    p.add_argument("--out", default="out/push_eval", help="folder for the plot and trials.json (the results)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_sweep_arguments(p)


def add_override_arguments(p: argparse.ArgumentParser) -> None:
    """``--profile``, ``--controller-set`` / ``--walking-set``: the protocol's ``profile`` and its
    ``controller`` / ``walking`` changes."""
    p.add_argument("--profile", default=None,
                   help="named configuration of configs/profiles.yaml for every controller (e.g. paper: the "
                        "paper's inner loop; default: the configuration files as they are)")
    p.add_argument("--controller-set", action="append", default=[], metavar="KEY=VALUE",
                   help="change one key of configs/controller.yaml for every controller (dotted, value parsed as "
                        "YAML; repeatable), e.g. balancer.com_damping_ratio=0.7: the inner loop's share in recovery")
    p.add_argument("--walking-set", action="append", default=[], metavar="KEY=VALUE",
                   help="change one key of configs/walking.yaml for every controller (dotted, value parsed as "
                        "YAML; repeatable), e.g. adjustment.b0=0: eq. (17)'s share in recovery")


def overrides_from_args(args: argparse.Namespace) -> dict:
    """The protocol's ``profile``, ``controller`` and ``walking`` keywords of
    :func:`add_override_arguments`'s options (the changes merged into the top-level blocks of their
    YAML files)."""
    return {"controller": dotted_overrides(args.controller_set, load_yaml(DEFAULT_CONTROLLER_YAML), "--controller-set"),
            "walking": dotted_overrides(args.walking_set, load_yaml(DEFAULT_WALKING_YAML), "--walking-set"),
            "profile": args.profile}


def protocol_from_args(args: argparse.Namespace) -> PushProtocol:
    """The benchmark's protocol of the command's options (``--controller-set`` / ``--walking-set``
    merged into the top-level blocks of their YAML files)."""
    return PushProtocol(impulse_max_Ns=args.impulse_max, impulse_step_Ns=args.impulse_step, phases=args.phases,
                        trials=args.trials, duration_s=args.duration, speed_mps=args.speed, library=args.library,
                        timing_library=args.timing_library, realism=args.realism, **overrides_from_args(args))


def policy_actor(files: dict[str, bytes]):
    """A :class:`~crunner_gym.benchmark.PolicySpec` factory: the saved policy of ``files``
    (:func:`learning.policy.policy_files`) as ``observation -> action``, torch on one thread."""
    import torch

    from learning.policy import PolicyFromBytes, act

    torch.set_num_threads(1)
    return functools.partial(act, PolicyFromBytes(files).get())


def policy_spec(path: str | Path, env_id: str | None = None) -> PolicySpec:
    """The saved policy at ``path`` for the benchmark: on ``env_id`` (None: its train.json's, with
    the keywords it was trained with), refused when its spaces are not the env's. Needs the
    ``[learning]`` extra (imported here: the planners alone run without it)."""
    from learning.hyperparams import jsonable_env_kwargs
    from learning.policy import check_policy_env, load_policy, policy_env, policy_env_kwargs, policy_files

    trained_env = env_id is None
    env_id = policy_env(path) if trained_env else env_id
    if env_id not in gym.registry:
        raise InputError(f"the policy's env {env_id} is not a registered env id (a policy of an older id: "
                         f"give --policy-env, one of {', '.join(REGISTERED_ENV_IDS)})")
    env_kwargs = jsonable_env_kwargs(policy_env_kwargs(path)) if trained_env else {}
    check_policy_env(load_policy(path), env_id, env_kwargs)  # a foreign policy: named before any trial
    files = policy_files(path)
    return PolicySpec(env_id=env_id, factory=functools.partial(policy_actor, files), env_kwargs=env_kwargs,
                      name=str(path), digest=hashlib.sha256(files["policy.zip"]).hexdigest()[:16])


def run(args: argparse.Namespace) -> dict:
    protocol = protocol_from_args(args)
    controllers, skipped, policy = list(args.controllers), {}, None
    rl = [c for c in controllers if c.endswith(RL) and c in CONTROLLERS]
    path = Path(args.policy or POLICY / "policy.zip")
    if rl and not path.exists():
        skipped = {c: f"no policy at {path}" for c in rl}
        controllers = [c for c in controllers if c not in skipped]
        if not controllers:
            raise InputError(f"--controllers: nothing to run ({', '.join(rl)} need a policy; none at {path})")
    elif rl:
        policy = policy_spec(path, args.policy_env)
        try:
            policy.check_configs(protocol)
        except InputError as exc:       # a policy of another inner loop: the planners alone, the reason kept
            if len(rl) == len(controllers):
                raise
            skipped = {c: str(exc) for c in rl}
            controllers, policy = [c for c in controllers if c not in skipped], None
    for c, why in skipped.items():
        print(f"push-eval: {c} skipped: {why}", file=sys.stderr)
    out = Path(args.out)
    result = push_recovery(controllers, protocol, policy, options_from_args(args, progress=not args.no_progress),
                           results=out / "trials.json")
    report = result.to_json()
    report["protocol"].update(controller_set=args.controller_set, walking_set=args.walking_set)
    return {**report, "skipped": skipped, "plot": _plot(result, out)}


MARKERS = ("o", "s", "^", "v", "D", "P", "X", "*")
LINE_STYLES = ("-", "--", "-.", ":")
HATCHES = ("", "//", "..", "xx", "\\\\", "oo", "--", "++")


def _plot(result: PushRecoveryResult, out: Path) -> str:
    """Top: success rate versus impulse per controller (each its own marker, line style and a
    small vertical offset, so identical curves stay visible); dashed: the capturability bounds
    (N = inf), dotted: the bounds over the library's (k, T) region. Bottom: the falls' first
    causes per impulse (:func:`_plot_causes`)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out.mkdir(parents=True, exist_ok=True)
    fig, (ax, bars) = plt.subplots(2, 1, figsize=(10, 8), sharex=True)
    impulses = result.protocol.impulses_Ns
    n = len(result.controllers)
    for i, (c, row) in enumerate(result.controllers.items()):
        offset = (i - 0.5 * (n - 1)) * PLOT_OFFSET
        rates = [np.nan if row.success_rate[imp] is None else row.success_rate[imp] + offset for imp in impulses]
        ax.plot(impulses, rates, marker=MARKERS[i % len(MARKERS)], ls=LINE_STYLES[i % len(LINE_STYLES)],
                ms=7 - 0.5 * (i % 4), mfc="none", label=f"{c} ({offset:+.3f})")
    for i, (lib, b) in enumerate(result.capturability.items()):
        limit, region, name = b["impulse_Ns"]["inf"], b["region_impulse_Ns"]["inf"], Path(lib).name
        for sign, d in ((1.0, "forward"), (-1.0, "backward")):
            ax.axvline(sign * limit[d], color=f"C{7 + i}", ls="--", lw=1,
                       label=f"capturability bound ({name}, T_min {b['step_time_min_s']:.2f} s)" if sign > 0 else None)
            ax.axvline(sign * region[d], color=f"C{7 + i}", ls=":", lw=1,
                       label=f"bound over its (k, T) region ({name})" if sign > 0 else None)
    ax.set_ylabel("success rate")
    _plot_causes(bars, result)
    ax.set_ylim(-0.05 - n * PLOT_OFFSET, 1.05 + n * PLOT_OFFSET)
    # beside the curves, not on them
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8,
              title="controller (curve offset, so identical\ncurves stay visible)", title_fontsize=8)
    ax.set_title(f"push recovery while walking at {result.protocol.speed_mps:g} m/s")
    path = out / "push_recovery.png"
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return str(path)



def _plot_causes(ax, result: PushRecoveryResult) -> None:
    """Per signed impulse, one bar per controller (side by side, each its hatch) stacking the
    counts of its falls' first causes (each cause its colour)."""
    import numpy as np

    from crunner_gym.failures import CAUSES

    impulses = result.protocol.impulses_Ns
    n = len(result.controllers)
    width = 0.8 * result.protocol.impulse_step_Ns / n
    colours = {c: f"C{i % 10}" if i < 10 else ("0.4", "0.7")[i - 10] for i, c in enumerate(CAUSES)}
    shown = set()
    for i, (c, row) in enumerate(result.controllers.items()):
        x = np.asarray(impulses) + (i - 0.5 * (n - 1)) * width
        bottom = np.zeros(len(impulses))
        for cause in CAUSES:
            counts = np.array([row.failure_causes[imp][cause] for imp in impulses], dtype=float)
            if counts.any():
                ax.bar(x, counts, width, bottom=bottom, color=colours[cause], hatch=HATCHES[i % len(HATCHES)],
                       edgecolor="k", lw=0.5, label=cause if cause not in shown else None)
                shown.add(cause)
                bottom += counts
        ax.bar(x, np.zeros(len(impulses)), width, hatch=HATCHES[i % len(HATCHES)], fill=False, label=f"{c} (hatch)")
    ax.set_xlabel("push impulse [N s] (+ forward)")
    ax.set_ylabel("falls by first cause [trials]")
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8, title="first cause / controller",
              title_fontsize=8)
