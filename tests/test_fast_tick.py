"""The compiled tick (crunner_gym.fast) against the NumPy/SciPy/Pinocchio formulation it replaced
(tests/oracle_tick.py), tick by tick while walking, and the compiled tabulation against the Jet
arithmetic of crunner_gym.primitives.parameterization.walking_step."""

import copy

import mujoco
import numpy as np
import pytest

import oracle_tick
from crunner_gym.control.wrench_qp import WrenchQP
from crunner_gym.fast.planar import L_S, L_SWING
from crunner_gym.gait.blend import BlendWeight
from crunner_gym.rollout import Rollout
from crunner_gym.system import WalkingSystem


def _close(worst, name, fast, slow, tol):
    fast, slow = np.asarray(fast, dtype=float), np.asarray(slow, dtype=float)
    err = float(np.max(np.abs(fast - slow), initial=0.0) / (1.0 + np.max(np.abs(slow), initial=0.0)))
    worst[name] = max(worst.get(name, 0.0), err)
    assert err <= tol, f"{name}: {fast} vs {slow} (scaled error {err:.3g})"


@pytest.mark.slow
def test_compiled_tick_matches_the_numpy_pinocchio_oracle(library):
    """1200 ticks (1.2 s: single and double support, a touchdown with the MPC, a step-length
    blend): the pattern sample is bit for bit the NumPy one; balancer (with the eq. (17) shift
    from the shared kinematics pass), QP, SEA cascade, drive limits and fall check agree with
    the Pinocchio/NumPy ones evaluated on the same state to 1e-9; the compiled plant step (drive
    limits, then mj_step2 + mj_step1 through MuJoCo's C API) is bit for bit the oracle's drive and
    the bindings' step."""
    system = WalkingSystem(walking={"target_speed_mps": 0.31}, library=library)
    rollout = Rollout.of(system)
    rollout.reset()
    walker, sim = system.walker, system.sim
    inner, pattern = walker.inner, walker.pattern
    bal = inner.balancer
    qp = bal.config.qp
    oracle = oracle_tick.Balancer(inner.model, bal.weight_N, WrenchQP(bal.contact, qp.wrench_weights,
                                                                       qp.fallback_task_weights,
                                                                       qp.fallback_regularization))
    com_data = inner.model.createData()
    worst: dict[str, float] = {}
    seen = {"blend": 0, "left": 0, "interaction": 0, "touchdown": 0, "limit": 0}
    sample, compute, step = pattern.sample, inner.compute, sim.step

    def checked_sample(t):
        ref = sample(t)
        y, dy, ddy, W, dtau, ddtau, balancing = oracle_tick.pattern_sample(pattern, t)
        for name, a, b in (("y", ref.y, y), ("dy", ref.dy, dy), ("ddy", ref.ddy, ddy), ("W", ref.wrenches, W),
                           ("dtau", ref.dtau, dtau), ("ddtau", ref.ddtau, ddtau)):
            np.testing.assert_array_equal(a, b, err_msg=f"pattern {name} at t = {t}")
        assert ref.balancing == balancing
        seen["blend"] += pattern._old is not pattern._new
        seen["left"] += pattern.stance == 1
        return ref

    def checked_compute(ref, gains, landing=None, sensed=None):
        y, dy = sim.y(), sim.dy()
        offset = ref.foot_offset.copy()
        shift = None
        if landing is not None:
            shift = oracle_tick.landing_shift(walker, ref.y, ref.dy, inner.model, com_data)
            offset[int(landing[L_SWING]), 0] += landing[L_S] * shift
        seen["interaction"] += not all(ref.balancing)
        tau, W_bal, W_int, W_x, err, feasible = oracle.compute(y, dy, ref.y, ref.dy, ref.ddy, ref.wrenches,
                                                               ref.balancing, offset, gains)
        integral = inner.sea.integral.copy()
        s = inner.sea
        tau_m = oracle_tick.sea(s.gains, s.K, s.B, s.torque_max, s.speed_max, s.dt, integral, tau, sim.q(), sim.dq(),
                                sim.theta(), sim.dtheta(), ref.dtau, ref.ddtau,
                                None if ref.ddtau is None else ref.ddy[3:])
        fast_tau_m, out = compute(ref, gains, landing, sensed)
        if shift is not None:
            _close(worst, "shift", bal.landing_shift(), shift, 1e-9)
        _close(worst, "foot_offset", ref.foot_offset, offset, 1e-9)
        _close(worst, "tau_d", out.tau, tau, 1e-9)
        _close(worst, "W_bal", out.W_bal, W_bal, 1e-9)
        _close(worst, "W_int", out.W_int, W_int, 1e-9)
        _close(worst, "W_x", out.W_x, W_x, 1e-9)
        _close(worst, "com_error", out.com_error, err, 1e-9)
        assert out.feasible == feasible
        _close(worst, "tau_m", fast_tau_m, tau_m, 1e-9)
        _close(worst, "sea_integral", inner.sea.integral, integral, 1e-9)
        return fast_tau_m, out

    def checked_step(cmd):
        """The compiled drive + MuJoCo step (fast.plant) against the oracle's drive and the
        bindings' mj_step2 + mj_step1 on a copy of the state."""
        tau_m, over_speed, sat, over_link = oracle_tick.drive(sim, np.asarray(cmd, dtype=float))
        before = sim.limit_counts.as_dict()
        per_joint = {k: v.copy() for k, v in sim.limit_counts.per_joint.items()}
        twin = copy.copy(sim.data)
        twin.ctrl[:] = tau_m
        mujoco.mj_step2(sim.model, twin)
        mujoco.mj_step1(sim.model, twin)
        step(cmd)
        np.testing.assert_array_equal(sim.motor_torque_applied, tau_m)
        np.testing.assert_array_equal(sim.data.ctrl, tau_m)
        for name in ("qpos", "qvel", "qacc", "subtree_com", "site_xpos"):
            np.testing.assert_array_equal(getattr(sim.data, name), getattr(twin, name), err_msg=name)
        after = sim.limit_counts.as_dict()
        for key, hit in (("motor_speed", over_speed), ("motor_torque", sat), ("link_torque", over_link)):
            assert after[key] - before[key] == int(hit.any())
            np.testing.assert_array_equal(sim.limit_counts.per_joint[key] - per_joint[key], hit)
            seen["limit"] += int(hit.any())

    pattern.sample, inner.compute, sim.step = checked_sample, checked_compute, checked_step
    for _ in range(1200):
        info = rollout.tick()
        seen["touchdown"] += info.touchdown
        assert rollout.fell == oracle_tick.fallen(sim, system.walking.fall.base_height_min_m)
        np.testing.assert_array_equal(sim.in_contact(), oracle_tick.in_contact(sim))
        assert not rollout.fell
    for sign in (1.0, -1.0):           # the drive's torque limit met (walking meets none)
        sim.step(np.full(6, sign * 1e4))
    assert all(seen.values()), seen       # every branch was met
    print("worst scaled errors:", {k: f"{v:.2g}" for k, v in worst.items()})


def test_contact_queries_survive_copies_and_resets():
    """The contact geoms are read through a view of MjData's arena: a copy reads its own."""

    system = WalkingSystem(walking={"target_speed_mps": 0.31})
    rollout = Rollout.of(system)
    rollout.reset()
    for _ in range(300):
        rollout.tick()
    sim = system.sim
    twin = copy.deepcopy(sim)
    np.testing.assert_array_equal(twin.in_contact(), oracle_tick.in_contact(twin))
    twin.set_state(np.array([0.0, 0.3, 0.0]), np.zeros(6))      # lying on the floor: a fall
    assert twin.fallen(0.55) and oracle_tick.fallen(twin, 0.55)
    assert not sim.fallen(0.55)
    np.testing.assert_array_equal(sim.in_contact(), oracle_tick.in_contact(sim))


def test_blend_weight_is_scipys_bspline_bit_for_bit():
    rng = np.random.default_rng(1)
    for t0, t1 in ((0.0, 0.6), (0.1, 0.5), (0.0, 0.55)):
        bw = BlendWeight(t0, t1)
        ts = np.concatenate([rng.uniform(t0 - 0.1, t1 + 0.1, 2000), np.linspace(t0, t1, 4),
                             np.arange(0.0, 0.8, 1e-3) + 1e-13])
        for t in ts:
            assert bw(t) == oracle_tick.beta(t0, t1, t)


def _jet_evaluation(prim, t):
    """Primitive.evaluate as it was: the Jet arithmetic of walking_step on NumPy arrays."""
    from crunner_gym.primitives.parameterization import walking_step

    out = walking_step(prim.robot, *prim.par.jets(prim.controls, t))
    y = np.array([[v.deriv(k) for v in out["y"]] for k in range(3)], dtype=float).transpose(0, 2, 1)
    tr = lambda v: np.array(v, dtype=float).T  # noqa: E731
    tau, tau_m = tr([v.c[0] for v in out["tau"]]), tr(out["tau_m"])
    return {"y": y[0], "dy": y[1], "ddy": y[2], "tau": tau, "dtau": tr([v.deriv(1) for v in out["tau"]]),
            "ddtau": prim.robot.stiffness * ((tau_m - tau) / prim.robot.motor_inertia - y[2][:, 3:]),
            "theta": tr(out["theta"]), "dtheta": tr(out["dtheta"]), "tau_m": tau_m,
            "wrench": np.array([[w.c[0] for w in Wf] for Wf in out["W"]], dtype=float).transpose(2, 0, 1)}


@pytest.mark.parametrize("k", [0.0, 0.13, 0.2, 0.3453])
def test_compiled_tabulation_matches_the_jet_arithmetic(library, k):
    """The 1 ms table (library entries, and interpolated steps between them) equals the Jet
    evaluation to 1e-12 of each channel's scale."""
    from crunner_gym.primitives.source import PrimitiveSource

    prim = PrimitiveSource(library)(k)
    t = np.linspace(0.0, prim.duration_s, int(round(prim.duration_s / prim.TABLE_DT_S)) + 1)
    fast, slow = prim.evaluate(t), _jet_evaluation(prim, t)
    for key, ref in slow.items():
        scale = max(1.0, float(np.max(np.abs(ref))))
        assert np.max(np.abs(fast[key] - ref)) <= 1e-12 * scale, key
    table = prim.table
    np.testing.assert_array_equal(table[:, :9], fast["y"])
    np.testing.assert_array_equal(table[:, 27:33], fast["wrench"].reshape(-1, 6))


def test_rigid_robot_tabulation_matches_the_jet_arithmetic(library):
    """K^-1 = 0 (the equivalent rigid robot): theta = q, tau_m = B ddq + tau."""
    import dataclasses

    from crunner_gym.primitives.primitive import Primitive

    entry = library.primitive(library.step_lengths[3])
    rigid = dataclasses.replace(entry.robot, rigid=True)
    prim = Primitive(entry.step_length_m, entry.controls, entry.par, rigid, {})
    t = np.linspace(0.0, prim.duration_s, 57)
    fast, slow = prim.evaluate(t), _jet_evaluation(prim, t)
    for key, ref in slow.items():
        if key == "ddtau":      # K (tau_m - tau) / B - K ddq: rounding of terms of size K ddq (zero when rigid)
            scale = float(np.max(np.abs(rigid.stiffness * slow["ddy"][:, 3:])))
        else:
            scale = max(1.0, float(np.max(np.abs(ref))))
        assert np.max(np.abs(fast[key] - ref)) <= 1e-12 * scale, key
    np.testing.assert_array_equal(fast["theta"], fast["y"][:, 3:])
