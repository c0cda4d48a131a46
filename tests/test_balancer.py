"""The balancer of eq. (18)-(22): statics on the Pinocchio model, and the closed loop in MuJoCo."""

import copy
import json

import numpy as np
import pinocchio as pin
import pytest

from crunner_gym.cli import build_parser, main
from crunner_gym.config import ConfigError, from_mapping, load_yaml
from crunner_gym.control.balancer import Balancer, Reference, compliance_gains
from crunner_gym.control.params import DEFAULT_CONTROLLER_YAML, ControllerConfig, load_controller
from crunner_gym.robot.pinocchio_model import build_link_model, frame_id, planar_jacobian
from crunner_gym.control.posture import double_support_pose
from crunner_gym.robot.sim import CRunnerSim


@pytest.fixture(scope="module")
def setup():
    sim = CRunnerSim()
    base, q = double_support_pose(sim, feet_x=(0.1, -0.1))
    model = build_link_model(sim.params)
    cfg = load_controller()
    return sim, model, cfg, np.concatenate([base, q])


def _static_residual(model, y, tau, W):
    """g(y) - [0; tau] - sum_i J_C,i^T W_i: zero when (tau, W) hold y at rest, eq. (2)."""
    data = model.createData()
    r = pin.computeGeneralizedGravity(model, data, y) - np.concatenate([np.zeros(3), tau])
    pin.computeJointJacobians(model, data, y)
    pin.updateFramePlacements(model, data)
    for side, W_i in zip("rl", W):
        r -= planar_jacobian(model, data, frame_id(model, f"sole_{side}")).T @ W_i
    return r


@pytest.mark.parametrize("balancing", [(True, True), (True, False), (False, True)])
def test_torques_hold_the_posture_at_rest(setup, balancing):
    """At the reference, at rest, eq. (21)-(22) give exactly the static torques and wrenches."""
    sim, model, cfg, y = setup
    bal = Balancer(cfg, sim.params, model)
    gains = compliance_gains(cfg.balancer, model, y, balancing, sim.stiffness)
    W_plan = np.array([[0.0, 300.0, 0.0], [0.0, 300.0, 0.0]])
    out = bal.compute(y, np.zeros(9), Reference.hold(y, W_plan, balancing), gains)
    assert out.feasible
    np.testing.assert_allclose(out.com_error, 0.0, atol=1e-12)
    np.testing.assert_allclose(_static_residual(model, y, out.tau, out.W_bal + out.W_int), 0.0, atol=1e-8)
    for side in (0, 1):
        if balancing[side]:
            assert bal.contact.satisfied(out.W_bal[side])
        else:
            np.testing.assert_array_equal(out.W_bal[side], 0.0)


def test_compliance_restores_and_infeasible_is_flagged(setup):
    """A CoM displaced forward gets a backward compliance force through the feet; a
    displacement the feet cannot answer gives the flagged fallback, still inside eq. (6)."""
    sim, model, cfg, y = setup
    bal = Balancer(cfg, sim.params, model)
    gains = compliance_gains(cfg.balancer, model, y, (True, True), sim.stiffness)
    ref = Reference.hold(y, np.array([[0.0, 330.0, 0.0], [0.0, 330.0, 0.0]]))
    for dx, feasible in ((0.02, True), (1.5, False)):
        y_off = y + np.r_[dx, np.zeros(8)]                   # whole robot shifted forward
        out = bal.compute(y_off, np.zeros(9), ref, gains)
        assert out.feasible is feasible
        assert out.com_error[0] == pytest.approx(dx)
        assert out.W_bal[:, 0].sum() < 0.0                    # floor pushes it back
        assert np.all(np.isfinite(out.tau))
        assert all(bal.contact.satisfied(W) for W in out.W_bal)


def test_reference_and_config_errors(setup):
    sim, model, cfg, y = setup
    with pytest.raises(ValueError, match="at least one True"):
        Reference.hold(y, np.zeros((2, 3)), (False, False))
    with pytest.raises(ValueError, match="Reference.y"):
        Reference.hold(y[:8], np.zeros((2, 3)))
    raw = load_yaml(DEFAULT_CONTROLLER_YAML)
    bad = copy.deepcopy(raw)
    bad["balancer"]["com_stiffness"] = "stiff"
    with pytest.raises(ConfigError, match="controller.balancer.com_stiffness: must be one of"):
        from_mapping(ControllerConfig, bad, "controller")
    bad = copy.deepcopy(raw)
    bad["balancer"]["qp"]["weights"] = [1, 1, 1]
    with pytest.raises(ConfigError, match="unknown key"):
        from_mapping(ControllerConfig, bad, "controller")
    bad = copy.deepcopy(raw)
    bad["contact"]["cop_fraction"] = 1.5
    with pytest.raises(ConfigError, match="cop_fraction must be in"):
        from_mapping(ControllerConfig, bad, "controller")


def _stand(*argv):
    args = build_parser("stand").parse_args(["stand", *argv])
    from crunner_gym.experiments import stand
    return stand.run(args)


@pytest.mark.slow
@pytest.mark.parametrize("com_stiffness", ["diagonal", "intrinsic"])
def test_closed_loop_stand(com_stiffness):
    """Through the springs in MuJoCo: 10 s double support, 5 s on one foot with the other
    lifted 3 cm, a 5 N s push forward and backward recovered, eq. (6) never broken."""
    r = _stand("--com-stiffness", com_stiffness, "--push-max-Ns", "5", "--push-iterations", "0",
               "--no-plots")
    assert r["ds_s"] == 10.0
    assert r["com_drift_m"] < 5e-3
    assert r["com_error_max_ds_m"] < 5e-3
    assert r["ssp_hold_s"] == 5.0
    assert r["com_error_max_ss_m"] < 1e-2
    assert r["swing_sole_height_m"] == pytest.approx(0.03, abs=0.005)
    assert r["max_push_Ns"] == 5.0
    assert r["wrench_violations"] == 0
    assert r["qp_infeasible_ticks_ds_ss"] == 0
    assert r["limit_ticks_ds_ss"]["motor_torque"] == 0


@pytest.mark.slow
def test_stand_cli_fast_writes_plots(tmp_path, capsys):
    main(["stand", "--fast", "--json", "--out", str(tmp_path), "--push-max-Ns", "5",
          "--push-iterations", "0"])
    r = json.loads(capsys.readouterr().out)
    for key in ("com_drift_m", "ssp_hold_s", "max_push_Ns", "wrench_violations", "k_com_ssp",
                "k_x_opt_N_per_m", "tick_us", "rtf", "raw_mj_step_per_s", "step_rate_ratio"):
        assert key in r
    assert np.array(r["k_com_ssp"]).shape == (3, 3)
    assert r["wrench_violations"] == 0
    for name in ("com_error.png", "wrenches.png", "torques.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_reference_generator():
    from crunner_gym.control.standing import lever_share, min_jerk, planned_wrenches
    assert min_jerk(0.0, 2.0) == (0.0, 0.0, 0.0) and min_jerk(2.0, 2.0) == (1.0, 0.0, 0.0)
    p, dp, ddp = min_jerk(1.0, 2.0)
    assert p == pytest.approx(0.5) and dp == pytest.approx(15 / 16) and ddp == pytest.approx(0.0, abs=1e-12)
    sole_x, cop = np.array([0.1, -0.1]), (-0.05, 0.15)
    assert lever_share(0.15, sole_x, cop) == 1.0 and lever_share(0.05, sole_x, cop) == pytest.approx(0.5)
    assert lever_share(0.3, np.zeros(2), cop) == 0.5
    W = planned_wrenches(0.05, 0.5, sole_x, cop, 600.0, 10.0)
    assert W[:, 1] == pytest.approx([300.0, 300.0]) and not W[:, 0].any()
    # the moments of the planned wrenches about the CoM cancel: sum f_z (sole_x + CoP) = weight com_x
    assert np.sum(W[:, 1] * sole_x - W[:, 2]) == pytest.approx(600.0 * 0.05)


def test_stander_follows_its_plan_through_the_rollout():
    """The standing controller in the one closed loop: the plan's phases in turn, eq. (6) kept;
    a push through Rollout.reset(pushes) that it cannot take is a fall by the one criterion."""
    from crunner_gym.control.standing import Stander
    from crunner_gym.gait.walker import load_walking
    from crunner_gym.pushes import Push
    from crunner_gym.rollout import Rollout

    sim = CRunnerSim()
    stander = Stander(sim, load_controller(), feet_x=(0.1, -0.1))
    rollout = Rollout(sim, stander, load_walking().fall)
    y0 = stander.pose()
    plan = [stander.hold(y0, 0.2, "ds"), stander.shift_onto(y0, 0, 1.0)]
    stander.follow(plan)
    rollout.reset()
    phases = []
    assert rollout.run(max_ticks=1500, observers=[lambda info: phases.append(info.phase)]) == 1500
    assert phases == ["ds"] * 200 + ["shift"] * 1300      # the last phase held past its end
    assert not rollout.fell and stander.violation_ticks == 0 and rollout.qp_infeasible_ticks == 0
    np.testing.assert_allclose(sim.com()[0], 0.1 + 0.5 * sum(stander.cop_range), atol=0.01)   # over the right sole
    hold = stander.hold(y0, 3.0)
    stander.follow([hold])
    rollout.reset([Push.from_impulse(60.0, 0.1, 0.2)])
    assert rollout.run(max_ticks=hold.ticks) < hold.ticks and rollout.fell
