"""``crunner stand``: the inner loop holding the SEA robot up in MuJoCo (paper sec. VI-VII).

Three parts, every tick through the balancer (eq. 18-22, QP 20-21 under eq. 6)
and the SEA motor cascade (eq. 30-31), the springs between motors and links, the
controller :class:`~crunner_gym.control.standing.Stander` driven by
:class:`~crunner_gym.rollout.Rollout` (the one fall criterion, ``configs/walking.yaml``):

1. double support: hold the standing posture for ``--ds-s`` s (CoM drift);
2. single support: shift the CoM over the front (right) foot while the planned
   wrenches move the load onto it, switch the rear foot to interaction mode and
   lift it ``--lift-m``, hold on one foot until ``--ss-s`` s after the switch;
3. pushes: from fresh double-support starts, a horizontal force on the trunk
   (a :class:`~crunner_gym.pushes.Push`) for ``--push-duration-s``, forward and backward,
   impulse by bisection up to the largest one recovered standing (no stepping), by
   :class:`~crunner_gym.benchmark.StandingPushes` (its recovery criterion).

Writes PNG plots into ``--out`` and returns the figures (see :func:`run`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from crunner_gym.benchmark import SETTLE_S, StandingPushes
from crunner_gym.profiles import load_profile

POSITIVE = ("ds_s", "ss_s", "shift_s", "push_duration_s", "push_max_Ns", "recover_s", "lift_m", "effort_push_Ns")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="out/stand", help="folder for the PNG plots")
    p.add_argument("--config", default=None, help="controller YAML (default configs/controller.yaml)")
    p.add_argument("--profile", default=None,
                   help="named configuration of configs/profiles.yaml whose controller changes apply (e.g. paper)")
    p.add_argument("--com-stiffness", choices=("intrinsic", "diagonal"), default=None,
                   help="override balancer.com_stiffness of the config")
    p.add_argument("--ds-s", type=float, default=10.0, help="double-support hold [s]")
    p.add_argument("--ss-s", type=float, default=5.0, help="single-support hold after the switch [s]")
    p.add_argument("--shift-s", type=float, default=2.0, help="CoM shift onto the stance foot [s]")
    p.add_argument("--lift-m", type=float, default=0.03, help="swing-foot lift [m]")
    p.add_argument("--feet-x", type=float, nargs=2, default=(0.1, -0.1), metavar=("RIGHT", "LEFT"),
                   help="sole points below the ankles [m] (right foot in front)")
    p.add_argument("--push-duration-s", type=float, default=0.1, help="duration of each push [s]")
    p.add_argument("--push-max-Ns", type=float, default=60.0, help="upper end of the push bisection [N s]")
    p.add_argument("--push-iterations", type=int, default=7, help="bisection steps per direction")
    p.add_argument("--recover-s", type=float, default=3.0, help="time after a push to count as recovered [s]")
    p.add_argument("--effort-push-Ns", type=float, default=5.0,
                   help="forward push whose motor effort is reported (eq. 5 cost, motor travel) [N s]")
    p.add_argument("--fast", action="store_true",
                   help="short run for tests: 2 s DS, 2 s SS, 3 bisection steps")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


# what StandLog records per tick: name -> (sim after the step, StandTick) -> value
LOG = {"t": lambda s, i: s.time,                                   # [s]
       "com_err": lambda s, i: i.com_error,                        # (3,) x - x_d [m, m, rad]
       "W_cmd": lambda s, i: i.W_bal,                              # (2, 3) commanded balancing wrenches
       "W_meas": lambda s, i: s.foot_wrenches(),                   # (2, 3) MuJoCo contact wrenches
       "balancing": lambda s, i: i.reference.balancing,            # (2,)
       "tau_d": lambda s, i: i.tau_d,                              # (6,) balancer link torques
       "tau": lambda s, i: s.spring_torque(),                      # (6,) K (theta - q)
       "tau_m": lambda s, i: s.motor_torque_applied.copy(),        # (6,) applied motor torques
       "dtheta": lambda s, i: s.dtheta(),                          # (6,) motor speeds
       "com": lambda s, i: s.com(),                                # (2,) [x, z]
       "tick_s": lambda s, i: i.compute_s}                         # wall time of the control computation


class StandLog:
    """Observer: the :data:`LOG` channels of a stand run, per tick."""

    def __init__(self, sim):
        self.sim, self.rows = sim, {k: [] for k in LOG}

    def __call__(self, info) -> None:
        for k, f in LOG.items():
            self.rows[k].append(f(self.sim, info))

    def __len__(self) -> int:
        return len(self.rows["t"])

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.rows.items()}


def _raw_step_rate(sim, steps: int = 2000, repeats: int = 3) -> float:
    """Raw ``mj_step`` rate [steps/s] of this model from its current state, on a copy, motors
    holding the current spring torques (the robot stays standing); best of ``repeats``."""
    import mujoco
    d = mujoco.MjData(sim.model)
    best = 0.0
    for _ in range(repeats):
        d.qpos[:], d.qvel[:], d.ctrl[:] = sim.data.qpos, sim.data.qvel, sim.spring_torque()
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(sim.model, d)
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def _validate(args: argparse.Namespace) -> None:
    if args.fast:
        args.ds_s, args.ss_s = min(args.ds_s, 2.0), min(args.ss_s, 2.0)
        args.push_iterations = min(args.push_iterations, 3)
    for name in POSITIVE:
        if not getattr(args, name) > 0.0:
            raise SystemExit(f"--{name.replace('_', '-')} must be > 0")
    if args.push_iterations < 0:
        raise SystemExit("--push-iterations must be >= 0")


def _build(args: argparse.Namespace):
    """The stander and its rollout."""
    import dataclasses

    from crunner_gym.config import with_overrides
    from crunner_gym.control.params import DEFAULT_CONTROLLER_YAML, load_controller
    from crunner_gym.control.standing import Stander
    from crunner_gym.gait.walker import load_walking
    from crunner_gym.robot.sim import CRunnerSim
    from crunner_gym.rollout import Rollout

    cfg = load_controller(args.config or DEFAULT_CONTROLLER_YAML)
    cfg = with_overrides(cfg, load_profile(args.profile).overrides("controller"), "controller")
    if args.com_stiffness:
        cfg = dataclasses.replace(cfg, balancer=dataclasses.replace(cfg.balancer, com_stiffness=args.com_stiffness))
    sim = CRunnerSim()
    stander = Stander(sim, cfg, args.feet_x)
    return stander, Rollout(sim, stander, load_walking().fall)


def _balance(args: argparse.Namespace, stander, rollout) -> dict:
    """Parts 1 and 2 in one run (double support, CoM shift, single support), logged: the
    figures, and what the rest needs (``_``-keys)."""
    sim, dt = stander.sim, stander.dt
    y0 = stander.pose()
    ds = stander.hold(y0, args.ds_s, "ds")
    shift = stander.shift_onto(y0, 0, args.shift_s)
    ss = stander.lift(shift.y_end, 0, args.lift_m, min(1.0, 0.5 * args.ss_s), args.ss_s, "ss")
    stander.follow([ds, shift, ss])
    rollout.reset()
    raw_rate = _raw_step_rate(sim)
    com_start = sim.com()
    log = StandLog(sim)
    wall0 = time.perf_counter()
    n = rollout.run(max_ticks=ds.ticks + shift.ticks + ss.ticks, observers=[log])
    wall = time.perf_counter() - wall0
    arr = log.arrays()
    n_switch = ds.ticks + shift.ticks if n > ds.ticks + shift.ticks else None   # the SS phase began
    fell_ds = rollout.fell and n <= ds.ticks
    n_ds = min(len(log), ds.ticks)
    ds_err = arr["com_err"][:n_ds]
    com_end = sim.com() if fell_ds else arr["com"][ds.ticks - 1]
    return {
        "com_drift_m": float(np.hypot(*(com_end - com_start))),
        "com_error_max_ds_m": float(np.max(np.hypot(ds_err[:, 0], ds_err[:, 1]))) if n_ds else float("nan"),
        "pitch_error_max_ds_rad": float(np.max(np.abs(ds_err[:, 2]))) if n_ds else float("nan"),
        "ds_s": (n - 1) * dt if fell_ds else args.ds_s,
        "ssp_hold_s": float(0.0 if n_switch is None else (n - 1 - n_switch) * dt if rollout.fell else args.ss_s),
        "com_error_max_ss_m": (float(np.max(np.hypot(*arr["com_err"][n_switch:, :2].T)))
                               if n_switch is not None and len(log) > n_switch else float("nan")),
        "swing_sole_height_m": float("nan") if rollout.fell else float(sim.foot_pose(1)[1]),
        "_y0": y0, "_gains_ds": ds.gains, "_log": arr, "_wall_s": wall, "_raw_rate": raw_rate,
        "_marks": [arr["t"][n_ds - 1]] + ([arr["t"][n_switch - 1]] if n_switch is not None else []),
        "_limits": sim.limit_counts.as_dict(), "_qp_infeasible": rollout.qp_infeasible_ticks,
        "_violations": stander.violation_ticks,
    }


def _stiffness_figures(stander, gains_ds, c0: np.ndarray) -> dict:
    """The balancer's K_CoM, D_CoM in double support, eq. (25) at the typical posture beside
    eq. (32), K_x,opt of eq. (33) there and in this experiment's posture."""
    from crunner_gym.control import stiffness

    p, model = stander.sim.params, stander.loop.model
    data = model.createData()
    y_typ = stiffness.typical_configuration(p, "r")
    h_typ = stiffness.com_height(model, data, y_typ)
    mass = stander.loop.balancer.mass_kg
    return {"com_stiffness": stander.config.balancer.com_stiffness,
            "k_com_ds": gains_ds.K_com, "d_com_ds": gains_ds.D_com,
            "k_com_ssp": stiffness.k_com_ssp(model, data, y_typ, stander.sim.stiffness, "r"),
            "k_com_ssp_paper": stiffness.K_COM_SSP_PAPER,
            "k_x_opt_N_per_m": stiffness.k_x_opt(mass, h_typ), "com_height_typical_m": h_typ,
            "k_x_opt_stand_N_per_m": stiffness.k_x_opt(mass, float(c0[1]))}


def _push_predicted_eq34(stander, gains_ds, c0: np.ndarray) -> float:
    """Eq. (34): impulse sqrt(2 m W_max) that tips the robot over, K_x = K_CoM,xx (DS), s_rem to
    the nearer edge of the support polygon."""
    from crunner_gym.control import stiffness
    mass, (lo, hi), x = stander.loop.balancer.mass_kg, stander.cop_range, stander.sole_x
    s_rem = min(c0[0] - (x.min() + lo), x.max() + hi - c0[0])
    return float(np.sqrt(2.0 * mass * stiffness.w_max(float(gains_ds.K_com[0, 0]), mass, float(c0[1]), s_rem)))


def _push_figures(args: argparse.Namespace, pushes: StandingPushes, stander, gains_ds, c0: np.ndarray) -> dict:
    """Part 3: the largest recovered pushes by bisection, eq. (34)'s prediction, and the motor
    effort of one push (the paper: the intrinsic stiffness lowers it)."""
    fwd, bwd = (pushes.largest(sign, args.push_max_Ns, args.push_iterations) for sign in (+1.0, -1.0))
    log = StandLog(stander.sim)
    recovered = pushes.recovered(args.effort_push_Ns, [log])
    eff, dt = log.arrays(), stander.dt
    return {"max_push_Ns": float(min(fwd, bwd)), "max_push_forward_Ns": float(fwd),
            "max_push_backward_Ns": float(bwd), "push_duration_s": args.push_duration_s,
            "push_predicted_eq34_Ns": _push_predicted_eq34(stander, gains_ds, c0),
            "effort_push_Ns": args.effort_push_Ns, "effort_push_recovered": recovered,
            # eq. (5) of the motor torque change from its value before the push (gravity holding removed)
            "effort_push_motor_cost_Nm2s": float(np.sum((eff["tau_m"] - eff["tau_m"][eff["t"] < SETTLE_S][-1]) ** 2)
                                                 * dt),
            "effort_push_motor_travel_rad": float(np.sum(np.abs(eff["dtheta"])) * dt)}


def run(args: argparse.Namespace) -> dict:
    """Figures: com_drift_m, ssp_hold_s, max_push_Ns, wrench_violations, k_com_ssp, k_x_opt_N_per_m,
    tick_us, rtf, raw_mj_step_per_s, step_rate_ratio, and more (see the keys)."""
    _validate(args)
    stander, rollout = _build(args)
    bal = _balance(args, stander, rollout)
    y0, gains_ds, log, dt = bal["_y0"], bal["_gains_ds"], bal["_log"], stander.dt
    c0, ticks = stander.com_of(y0), len(log["t"])
    pushes = StandingPushes(rollout, stander, y0, args.push_duration_s, args.recover_s)
    result = {k: v for k, v in bal.items() if not k.startswith("_")}
    result.update(_push_figures(args, pushes, stander, gains_ds, c0))
    loop_rate = pushes.unobserved_ticks / pushes.unobserved_wall_s    # pushes: closed loop, no logging
    result.update({
        "wrench_violations": bal["_violations"] + pushes.violations,
        "wrench_violations_ds_ss": bal["_violations"],
        "qp_infeasible_ticks_ds_ss": bal["_qp_infeasible"],
        "qp_infeasible_ticks_pushes": pushes.qp_infeasible,
        "limit_ticks_ds_ss": bal["_limits"],
        **_stiffness_figures(stander, gains_ds, c0),
        "tick_us": float(1e6 * np.median(log["tick_s"])) if ticks else float("nan"),
        "rtf": float(loop_rate * dt),
        "closed_loop_steps_per_s": float(loop_rate),
        "raw_mj_step_per_s": float(bal["_raw_rate"]),
        "step_rate_ratio": float(loop_rate / bal["_raw_rate"]),
        "rtf_with_logging": float(ticks * dt / bal["_wall_s"]) if ticks else float("nan"),
        "profile": load_profile(args.profile).name,
    })
    if not args.no_plots and ticks:
        result["figures"] = _figures(args, stander, pushes, bal, result["max_push_forward_Ns"])
    return result


def _figures(args: argparse.Namespace, stander, pushes: StandingPushes, bal: dict, push_fwd: float) -> list[str]:
    """The plots of parts 1-2 and of the largest recovered forward push (run again, logged)."""
    out = Path(args.out)
    paths = _plots(bal["_log"], stander, out, bal["_marks"], "DS | CoM shift | SS")
    if push_fwd > 0.0:
        log = StandLog(stander.sim)
        pushes.recovered(push_fwd, [log])
        paths += _plots(log.arrays(), stander, out, [SETTLE_S, SETTLE_S + args.push_duration_s],
                        f"push {push_fwd:.1f} N s forward", prefix="push_")
    return paths


def _plots(arr: dict, stander, out: Path, marks: list[float], title: str, prefix: str = "") -> list[str]:
    """CoM error, contact wrenches with their limits, link and motor torques (PNG files
    ``<prefix>com_error.png``, ``<prefix>wrenches.png``, ``<prefix>torques.png``)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    t = arr["t"]

    def phases(ax):
        for m in marks:
            ax.axvline(m, color="k", lw=0.6, ls=":")

    paths = []
    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(8, 6))
    for ax, i, label in zip(axs, range(3), ("x_CoM [mm]", "z_CoM [mm]", "pitch [mrad]")):
        ax.plot(t, 1e3 * arr["com_err"][:, i])
        ax.set_ylabel(label)
        phases(ax)
    axs[0].set_title(f"CoM / base pitch error x - x_d ({title})")
    axs[-1].set_xlabel("t [s]")
    paths.append(_save(fig, out / f"{prefix}com_error.png"))

    c = stander.contact
    fig, axs = plt.subplots(3, 2, sharex=True, figsize=(10, 7))
    for side in (0, 1):
        Wc, Wm = arr["W_cmd"][:, side], arr["W_meas"][:, side]
        bal = arr["balancing"][:, side]
        fz = np.where(bal, Wc[:, 1], np.nan)
        axs[0, side].plot(t, Wm[:, 1], lw=0.6, label="MuJoCo")
        axs[0, side].plot(t, fz, label="commanded")
        axs[0, side].axhline(c.f_min_N, color="r", lw=0.6, ls="--", label="f_min")
        axs[0, side].set_ylabel("f_z [N]")
        axs[1, side].plot(t, Wm[:, 0], lw=0.6)
        axs[1, side].plot(t, np.where(bal, Wc[:, 0], np.nan))
        axs[1, side].plot(t, c.mu * fz, "r--", lw=0.6)
        axs[1, side].plot(t, -c.mu * fz, "r--", lw=0.6)
        axs[1, side].set_ylabel("f_x [N] (+- mu f_z)")
        with np.errstate(divide="ignore", invalid="ignore"):
            axs[2, side].plot(t, np.where(Wm[:, 1] > 1.0, -Wm[:, 2] / Wm[:, 1], np.nan), lw=0.6)
            axs[2, side].plot(t, -Wc[:, 2] / fz)
        for lim in (c.cop_min_m, c.cop_max_m):
            axs[2, side].axhline(lim, color="r", lw=0.6, ls="--")
        axs[2, side].set_ylabel("CoP [m]")
        axs[0, side].set_title(("right", "left")[side] + " foot (eq. 6 limits dashed)")
        axs[2, side].set_xlabel("t [s]")
        for ax in axs[:, side]:
            phases(ax)
    axs[0, 0].legend(fontsize=7)
    paths.append(_save(fig, out / f"{prefix}wrenches.png"))

    names = ("hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l")
    a = stander.sim.params.actuators
    fig, axs = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    for j in range(6):
        line, = axs[0].plot(t, arr["tau"][:, j], lw=0.8, label=names[j])
        axs[0].plot(t, arr["tau_d"][:, j], lw=0.6, ls="--", color=line.get_color())
        axs[1].plot(t, arr["tau_m"][:, j], lw=0.8, label=names[j])
    for lim, ax in ((a.link_torque_max_Nm, axs[0]), (a.motor_torque_max_Nm, axs[1])):
        ax.axhline(lim, color="r", lw=0.6, ls="--")
        ax.axhline(-lim, color="r", lw=0.6, ls="--")
        phases(ax)
    axs[0].set_ylabel("link torque K(theta-q) [N m]\n(dashed: desired)")
    axs[1].set_ylabel("motor torque [N m]")
    axs[1].set_xlabel("t [s]")
    axs[0].legend(fontsize=7, ncol=6)
    paths.append(_save(fig, out / f"{prefix}torques.png"))
    return paths


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return str(path)
