"""``crunner stand``: the inner loop holding the SEA robot up in MuJoCo (paper sec. VI-VII).

Three parts, every tick through the balancer (eq. 18-22, QP 20-21 under eq. 6)
and the SEA motor cascade (eq. 30-31), the springs between motors and links:

1. double support: hold the standing posture for ``--ds-s`` s (CoM drift);
2. single support: shift the CoM over the front (right) foot while the planned
   wrenches move the load onto it, switch the rear foot to interaction mode and
   lift it ``--lift-m``, hold on one foot until ``--ss-s`` s after the switch;
3. pushes: from fresh double-support starts, a horizontal force on the trunk
   (``xfrc_applied`` at its CoM) for ``--push-duration-s``, forward and backward,
   impulse by bisection up to the largest one recovered standing (no stepping).

Writes PNG plots into ``--out`` and returns the figures (see :func:`run`).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

PAPER_K_COM_SSP = [[2220.0, -2925.0, -794.0], [-2925.0, 34205.0, -890.0], [-794.0, -890.0, 565.0]]  # eq. (32)
SETTLE_S = 0.5             # double support before a push [s]
FALL_COM_ERROR_M = 0.15    # a CoM this far from its reference counts as a fall (as does a non-foot contact)
RECOVERED_COM_ERROR_M = 0.02
RECOVERED_COM_SPEED_M_S = 0.05
FEET_MOVED_MAX_M = 0.01    # a recovery with a foot slid or stepped further does not count


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="out/stand", help="folder for the PNG plots")
    p.add_argument("--config", default=None, help="controller YAML (default configs/controller.yaml)")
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


# ---- references -----------------------------------------------------------------------------

def min_jerk(t: float, duration: float) -> tuple[float, float, float]:
    """Minimum-jerk profile 0 -> 1 over ``duration`` [s]: (p, dp/dt, d2p/dt2) at time t."""
    s = float(np.clip(t / duration, 0.0, 1.0))
    if not 0.0 < t < duration:
        return s, 0.0, 0.0
    return (10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / duration,
            (60 * s - 180 * s**2 + 120 * s**3) / duration**2)


def blend(y_a: np.ndarray, y_b: np.ndarray, t: float, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk blend y_a -> y_b: (y, dy, ddy) at time t."""
    p, dp, ddp = min_jerk(t, duration)
    d = y_b - y_a
    return y_a + p * d, dp * d, ddp * d


def lever_share(com_x: float, sole_x: np.ndarray, cop_range: tuple[float, float]) -> float:
    """Share of the weight on the right foot that the lever rule between the sole centres
    gives for a CoM at ``com_x`` [m] (1/2 for feet side by side)."""
    centre = 0.5 * sum(cop_range)
    if sole_x[0] == sole_x[1]:
        return 0.5
    return float(np.clip((com_x - sole_x[1] - centre) / (sole_x[0] - sole_x[1]), 0.0, 1.0))


def planned_wrenches(com_x: float, share_r: float, sole_x: np.ndarray, cop_range: tuple[float, float],
                     weight_N: float, f_min_N: float) -> np.ndarray:
    """Static foot wrenches (2, 3) holding the weight with a CoM at ``com_x`` [m], the share
    ``share_r`` on the right foot (the other keeps at least ``f_min_N``): both CoPs at the sole
    centre shifted alike until the moments about the CoM cancel (as far as the soles allow)."""
    lo, hi = cop_range
    shares = np.array([share_r, 1.0 - share_r])
    fz = np.maximum(weight_N * shares, f_min_N)
    cop = np.clip(com_x - shares @ sole_x, lo, hi)
    return np.column_stack([np.zeros(2), fz, -cop * fz])


# ---- the closed loop --------------------------------------------------------------------------

@dataclass
class Log:
    """Per-tick record of a run (arrays grow by whole runs, not by ticks)."""

    t: list = field(default_factory=list)
    com_err: list = field(default_factory=list)      # (3,) x - x_d [m, m, rad]
    W_cmd: list = field(default_factory=list)        # (2, 3) commanded balancing wrenches
    W_meas: list = field(default_factory=list)       # (2, 3) MuJoCo contact wrenches
    balancing: list = field(default_factory=list)    # (2,)
    tau_d: list = field(default_factory=list)        # (6,) balancer link torques
    tau: list = field(default_factory=list)          # (6,) spring torques K (theta - q)
    tau_m: list = field(default_factory=list)        # (6,) applied motor torques
    dtheta: list = field(default_factory=list)       # (6,) motor speeds
    tick_s: list = field(default_factory=list)       # wall time of the control tick

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


class Stand:
    """The robot, its inner loop, and the bookkeeping shared by the three parts."""

    def __init__(self, args: argparse.Namespace):
        import dataclasses

        from crunner_gym.control.inner_loop import InnerLoop
        from crunner_gym.control.params import DEFAULT_CONTROLLER_YAML, load_controller
        from crunner_gym.robot.sim import CRunnerSim

        cfg = load_controller(args.config or DEFAULT_CONTROLLER_YAML)
        if args.com_stiffness:
            cfg = dataclasses.replace(cfg, balancer=dataclasses.replace(cfg.balancer,
                                                                        com_stiffness=args.com_stiffness))
        self.cfg = cfg
        self.sim = CRunnerSim()
        self.planner = CRunnerSim(self.sim.params)      # scratch model for posture planning
        self.loop = InnerLoop(cfg, self.sim)
        self.p = self.sim.params
        self.dt = self.p.simulation.timestep_s
        self.contact = self.loop.balancer.contact
        self.weight_N = self.loop.balancer.weight_N
        self.sole_x = np.asarray(args.feet_x, dtype=float)
        self.violations = 0
        self.infeasible = 0
        self.unlogged_ticks = 0       # closed-loop ticks run without logging, and their wall time
        self.unlogged_wall_s = 0.0

    def gains(self, y: np.ndarray, balancing: tuple[bool, bool]):
        from crunner_gym.control.balancer import compliance_gains
        return compliance_gains(self.cfg.balancer, self.loop.model, y, balancing, self.sim.stiffness)

    def stand_pose(self, com_x: float | None = None) -> np.ndarray:
        from crunner_gym.robot.posture import double_support_pose
        base, q = double_support_pose(self.planner, feet_x=tuple(self.sole_x), com_x_target=com_x)
        return np.concatenate([base, q])

    def com_of(self, y: np.ndarray) -> np.ndarray:
        self.planner.set_state(y[:3], y[3:])
        return self.planner.com()

    def simulate(self, duration_s: float, reference, gains, log: Log | None,
                 push_N: float = 0.0, push_s: tuple[float, float] = (0.0, 0.0)) -> float | None:
        """Run the closed loop for ``duration_s`` with ``reference(t) -> Reference``.
        Returns the time of a fall (relative), or None."""
        sim, loop = self.sim, self.loop
        xfrc = sim.data.xfrc_applied[sim.trunk_body]    # the disturbance: force at the trunk CoM
        wall0 = time.perf_counter()
        fell = None
        for k in range(int(round(duration_s / self.dt))):
            t = k * self.dt
            ref = reference(t)
            xfrc[0] = push_N if push_s[0] <= t < push_s[1] else 0.0
            t0 = time.perf_counter()
            tau_m, out = loop.compute(ref, gains)
            tick = time.perf_counter() - t0
            self.violations += int(any(self.contact.violation(out.W_bal[s]) > 1e-6
                                       for s in (0, 1) if ref.balancing[s]))
            self.infeasible += int(not out.feasible)
            sim.step(tau_m)
            if log is not None:
                log.t.append(sim.time)
                log.com_err.append(out.com_error)
                log.W_cmd.append(out.W_bal)
                log.W_meas.append(sim.foot_wrenches())
                log.balancing.append(ref.balancing)
                log.tau_d.append(out.tau)
                log.tau.append(sim.spring_torque())
                log.tau_m.append(sim.motor_torque_applied.copy())
                log.dtheta.append(sim.dtheta())
                log.tick_s.append(tick)
            if sim.non_foot_contact() or np.hypot(*out.com_error[:2]) > FALL_COM_ERROR_M:
                fell = t
                break
        xfrc[0] = 0.0
        if log is None:
            self.unlogged_ticks += k + 1
            self.unlogged_wall_s += time.perf_counter() - wall0
        return fell

    def push_recovered(self, y0, impulse_Ns: float, duration_s: float, recover_s: float,
                       log: Log | None = None) -> bool:
        """Fresh double-support start, settle, push, ``recover_s``: standing again (no fall,
        CoM near its reference and slow, feet where they were)?"""
        from crunner_gym.control.balancer import Reference
        com0 = self.com_of(y0)
        share = lever_share(com0[0], self.sole_x, self.contact_range)
        ref = Reference.hold(y0, planned_wrenches(com0[0], share, self.sole_x, self.contact_range,
                                                  self.weight_N, self.cfg.contact.f_min_N))
        gains = self.gains(y0, (True, True))
        self.loop.precompensate(ref, gains)
        feet0 = [self.sim.foot_pose(s) for s in (0, 1)]
        fell = self.simulate(SETTLE_S + duration_s + recover_s, lambda t: ref, gains, log,
                             impulse_Ns / duration_s, (SETTLE_S, SETTLE_S + duration_s))
        if fell is not None:
            return False
        sim = self.sim
        feet_moved = max(np.abs(sim.foot_pose(s)[:2] - feet0[s][:2]).max() for s in (0, 1))
        return bool(np.hypot(*(sim.com() - com0)) < RECOVERED_COM_ERROR_M
                    and np.hypot(*sim.com_velocity()) < RECOVERED_COM_SPEED_M_S
                    and feet_moved < FEET_MOVED_MAX_M)

    @property
    def contact_range(self) -> tuple[float, float]:
        return (self.contact.cop_min_m, self.contact.cop_max_m)


def _max_push(stand: Stand, y0, sign: float, args) -> float:
    """Largest recovered impulse [N s] in direction ``sign`` by bisection on [0, push_max]."""
    lo, hi = 0.0, args.push_max_Ns
    if stand.push_recovered(y0, sign * hi, args.push_duration_s, args.recover_s):
        return hi
    for _ in range(args.push_iterations):
        mid = 0.5 * (lo + hi)
        if stand.push_recovered(y0, sign * mid, args.push_duration_s, args.recover_s):
            lo = mid
        else:
            hi = mid
    return lo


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


def run(args: argparse.Namespace) -> dict:
    """Figures: com_drift_m, ssp_hold_s, max_push_Ns, wrench_violations, k_com_ssp, k_x_opt_N_per_m,
    tick_us, rtf, raw_mj_step_per_s, step_rate_ratio, and more (see the keys)."""
    from crunner_gym.control import stiffness
    from crunner_gym.control.balancer import Reference
    from crunner_gym.robot.posture import leg_ik

    if args.fast:
        args.ds_s, args.ss_s, args.push_iterations = min(args.ds_s, 2.0), min(args.ss_s, 2.0), min(args.push_iterations, 3)
    for name in ("ds_s", "ss_s", "shift_s", "push_duration_s", "push_max_Ns", "recover_s", "lift_m",
                 "effort_push_Ns"):
        if not getattr(args, name) > 0.0:
            raise SystemExit(f"--{name.replace('_', '-')} must be > 0")
    if args.push_iterations < 0:
        raise SystemExit("--push-iterations must be >= 0")

    stand = Stand(args)
    sim, p, f_min = stand.sim, stand.p, stand.cfg.contact.f_min_N
    rng = stand.contact_range

    # 1. double support
    y0 = stand.stand_pose()
    c0 = stand.com_of(y0)
    share0 = lever_share(c0[0], stand.sole_x, rng)
    ref0 = Reference.hold(y0, planned_wrenches(c0[0], share0, stand.sole_x, rng, stand.weight_N, f_min))
    gains_ds = stand.gains(y0, (True, True))
    stand.loop.precompensate(ref0, gains_ds)
    log = Log()
    raw_rate = _raw_step_rate(sim)
    com_start = sim.com()
    wall0 = time.perf_counter()
    fell_ds = stand.simulate(args.ds_s, lambda t: ref0, gains_ds, log)
    com_end = sim.com()
    n_ds = len(log.t)
    ds_err = np.asarray(log.com_err)

    # 2. single support on the right (front) foot
    ssp_hold = 0.0
    t_switch = None
    n_switch = None
    clearance = float("nan")
    if fell_ds is None:
        com_ss = stand.sole_x[0] + 0.5 * sum(rng)
        y_shift = stand.stand_pose(com_ss)
        hip = y_shift[:2]
        y_lift = y_shift.copy()
        y_lift[6:9] = leg_ik(p, hip, y_shift[2], np.array([stand.sole_x[1], p.foot.ankle_height_m + args.lift_m]))

        def shift_ref(t):      # CoM over the right sole centre, the load onto the right foot
            y, dy, ddy = blend(y0, y_shift, t, args.shift_s)
            p_t = min_jerk(t, args.shift_s)[0]
            W = planned_wrenches(c0[0] + (com_ss - c0[0]) * p_t, share0 + (1.0 - share0) * p_t,
                                 stand.sole_x, rng, stand.weight_N, f_min)
            return Reference(y, dy, ddy, W, (True, True))

        fell_shift = stand.simulate(args.shift_s, shift_ref, stand.gains(y_shift, (True, True)), log)
        if fell_shift is None:
            t_switch = sim.time
            n_switch = len(log.t)
            W_ss = planned_wrenches(com_ss, 1.0, stand.sole_x, rng, stand.weight_N, f_min)
            W_ss[1] = 0.0
            lift_s = min(1.0, 0.5 * args.ss_s)

            def lift_ref(t):
                y, dy, ddy = blend(y_shift, y_lift, t, lift_s)
                return Reference(y, dy, ddy, W_ss, (True, False))

            fell_ss = stand.simulate(args.ss_s, lift_ref, stand.gains(y_lift, (True, False)), log)
            ssp_hold = args.ss_s if fell_ss is None else fell_ss
            if fell_ss is None:
                clearance = float(sim.foot_pose(1)[1])     # lifted sole height at the end
    wall = time.perf_counter() - wall0
    ticks = len(log.t)
    limits = sim.limit_counts.as_dict()
    infeasible_ds_ss, violations_ds_ss = stand.infeasible, stand.violations

    # 3. pushes
    push_fwd = _max_push(stand, y0, +1.0, args)
    push_bwd = _max_push(stand, y0, -1.0, args)

    loop_rate = stand.unlogged_ticks / stand.unlogged_wall_s    # pushes: closed loop, no logging

    # motor effort of one push (the paper: the intrinsic stiffness lowers it)
    effort_log = Log()
    effort_ok = stand.push_recovered(y0, args.effort_push_Ns, args.push_duration_s, args.recover_s, effort_log)
    eff = effort_log.arrays()

    # stiffness figures (stiffness.py), typical configuration and this experiment's posture
    model, data = stand.loop.model, stand.loop.model.createData()
    springs = sim.stiffness
    y_typ = stiffness.typical_configuration(p, "r")
    h_typ = stiffness.com_height(model, data, y_typ)
    mass = stand.loop.balancer.mass_kg

    arr = log.arrays()
    result = {
        "com_drift_m": float(np.hypot(*(com_end - com_start))),
        "com_error_max_ds_m": float(np.max(np.hypot(ds_err[:, 0], ds_err[:, 1]))) if n_ds else float("nan"),
        "pitch_error_max_ds_rad": float(np.max(np.abs(ds_err[:, 2]))) if n_ds else float("nan"),
        "ds_s": args.ds_s if fell_ds is None else fell_ds,
        "ssp_hold_s": float(ssp_hold),
        "com_error_max_ss_m": (float(np.max(np.hypot(*arr["com_err"][n_switch:, :2].T)))
                               if n_switch is not None and ticks > n_switch else float("nan")),
        "swing_sole_height_m": clearance,
        "max_push_Ns": float(min(push_fwd, push_bwd)),
        "max_push_forward_Ns": float(push_fwd),
        "max_push_backward_Ns": float(push_bwd),
        "push_duration_s": args.push_duration_s,
        # eq. (34): impulse sqrt(2 m W_max) that tips the robot over, K_x = K_CoM,xx (DS), s_rem to the
        # nearer edge of the support polygon
        "push_predicted_eq34_Ns": float(np.sqrt(2.0 * mass * stiffness.w_max(
            float(gains_ds.K_com[0, 0]), mass, float(c0[1]),
            min(c0[0] - (stand.sole_x.min() + rng[0]), stand.sole_x.max() + rng[1] - c0[0])))),
        "effort_push_Ns": args.effort_push_Ns,
        "effort_push_recovered": effort_ok,
        # eq. (5) of the motor torque change from its value before the push (gravity holding removed)
        "effort_push_motor_cost_Nm2s": float(np.sum((eff["tau_m"] - eff["tau_m"][eff["t"] < SETTLE_S][-1]) ** 2)
                                             * stand.dt),
        "effort_push_motor_travel_rad": float(np.sum(np.abs(eff["dtheta"])) * stand.dt),
        "wrench_violations": stand.violations,
        "wrench_violations_ds_ss": violations_ds_ss,
        "qp_infeasible_ticks_ds_ss": infeasible_ds_ss,
        "qp_infeasible_ticks_pushes": stand.infeasible - infeasible_ds_ss,
        "limit_ticks_ds_ss": limits,
        "com_stiffness": stand.cfg.balancer.com_stiffness,
        "k_com_ds": gains_ds.K_com,
        "d_com_ds": gains_ds.D_com,
        "k_com_ssp": stiffness.k_com_ssp(model, data, y_typ, springs, "r"),
        "k_com_ssp_paper": PAPER_K_COM_SSP,
        "k_x_opt_N_per_m": stiffness.k_x_opt(mass, h_typ),
        "com_height_typical_m": h_typ,
        "k_x_opt_stand_N_per_m": stiffness.k_x_opt(mass, float(c0[1])),
        "tick_us": float(1e6 * np.median(arr["tick_s"])) if ticks else float("nan"),
        "rtf": float(loop_rate * stand.dt),
        "closed_loop_steps_per_s": float(loop_rate),
        "raw_mj_step_per_s": float(raw_rate),
        "step_rate_ratio": float(loop_rate / raw_rate),
        "rtf_with_logging": float(ticks * stand.dt / wall) if ticks else float("nan"),
    }
    if not args.no_plots and ticks:
        marks = [arr["t"][n_ds - 1]] + ([t_switch] if t_switch is not None else [])
        figures = _plots(arr, stand, Path(args.out), marks, "DS | CoM shift | SS")
        if push_fwd > 0.0:      # the largest recovered forward push, logged
            push_log = Log()
            stand.push_recovered(y0, push_fwd, args.push_duration_s, args.recover_s, push_log)
            figures += _plots(push_log.arrays(), stand, Path(args.out), [SETTLE_S, SETTLE_S + args.push_duration_s],
                              f"push {push_fwd:.1f} N s forward", prefix="push_")
        result["figures"] = figures
    return result


def _plots(arr: dict, stand: Stand, out: Path, marks: list[float], title: str, prefix: str = "") -> list[str]:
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

    c = stand.contact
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
    a = stand.p.actuators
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
