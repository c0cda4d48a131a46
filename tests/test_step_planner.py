"""MPC step planner, eq. (15)-(16): feasibility of every plan on the grid and a 10x finer
grid, step adaptation, warm start, optimality against an independent QP solver, fallback."""

import dataclasses

import numpy as np
import pytest
import quadprog

from crunner_gym.config import ConfigError, from_mapping, load_yaml
from crunner_gym.control.contact import ContactModel
from crunner_gym.planning.touchdowns import sample_touchdown_states
from crunner_gym.robot.params import load_robot
from crunner_gym.robot.params import GRAVITY_M_S2
from crunner_gym.planning.mpc import (DEFAULT_PLANNER_YAML, PlannerConfig, FootstepMpc,
                                       load_planner_config)


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def planner(robot):
    return FootstepMpc(load_planner_config(), robot.total_mass_kg, robot.foot)


def _violations(planner, plan, t, contact):
    """Largest eq. (6) violation per time, relative to the normal force (a CoP/friction
    excess in m of CoP or in units of mu), over the feet in contact."""
    W = planner.contact_wrenches(plan, t)
    alpha = planner.load_weights(t)
    worst = np.full(len(t), -np.inf)
    for i in range(len(t)):
        for j in np.flatnonzero(alpha[i] > 1e-12):
            worst[i] = max(worst[i], contact.violation(W[i, j]) / W[i, j, 1])
    return worst


def test_every_plan_satisfies_eq6_on_the_grid_and_a_finer_grid(planner, robot):
    full_foot = ContactModel.from_foot(robot.foot)          # the controller's level
    cfg = planner.config
    fine = np.linspace(0.0, cfg.horizon_s, 10 * (len(planner.t_grid) - 1) + 1)
    n_ok = 0
    for state in sample_touchdown_states(60, seed=7):
        plan = planner.plan(**state)
        if not plan.success:
            continue
        n_ok += 1
        # on the evaluation grid: the planning margins hold to solver precision
        assert np.all(_violations(planner, plan, planner.t_grid, planner.contact) <= 1e-9)
        # between the grid points the CoP may leave the planning window by at most 5 mm,
        # and never leaves the physical foot
        assert np.all(_violations(planner, plan, fine, planner.contact) <= 5e-3)
        assert np.all(_violations(planner, plan, fine, full_foot) <= 0.0)
        # the plan starts in the current CoM state and on the current footholds
        assert plan.com_x(0.0)[0] == pytest.approx(state["com_x_m"], abs=1e-9)
        assert plan.com_x(0.0, 1)[0] == pytest.approx(state["com_vx_mps"], abs=1e-9)
        np.testing.assert_allclose(plan.footholds_m[:2], [state["stance_x_m"], state["touchdown_x_m"]])
        assert np.all(np.abs(np.diff(plan.footholds_m[1:])) <= cfg.step_length_max_m + 1e-9)
        assert plan.step_length_m == pytest.approx(plan.footholds_m[2] - plan.footholds_m[1])
        # the feet's wrenches sum to the point mass's: m (x'', g) and no moment about the CoM
        W = planner.contact_wrenches(plan, fine)
        x, a, z, m = plan.com_x(fine), plan.com_x(fine, 2), plan.com_height_m, planner.mass_kg
        np.testing.assert_allclose(W[:, :, 0].sum(1), m * a, atol=1e-9)
        np.testing.assert_allclose(W[:, :, 1].sum(1), m * GRAVITY_M_S2, atol=1e-9)
        lever_x = x[:, None] - plan.footholds_m[None, :]
        moment_about_com = W[:, :, 2] - (z * W[:, :, 0] - lever_x * W[:, :, 1])
        np.testing.assert_allclose(moment_about_com.sum(1), 0.0, atol=1e-8)
    assert n_ok >= 40, f"only {n_ok} of 60 plausible touchdown states were plannable"


def test_disturbed_velocity_gives_a_longer_step(planner):
    state = dict(com_x_m=-0.07, com_z_m=0.85, stance_x_m=-0.14, touchdown_x_m=0.0, target_speed_mps=0.175)
    speeds = [0.2, 0.3, 0.4, 0.5]
    steps = [planner.plan(com_vx_mps=v, **state).step_length_m for v in speeds]
    assert all(planner.plan(com_vx_mps=v, **state).success for v in speeds)
    assert np.all(np.diff(steps) > 0.005), steps


def test_warm_start_reproduces_the_solution(planner):
    states = list(sample_touchdown_states(6, seed=3))
    previous = None
    for state in states:
        cold = planner.plan(**state)
        if not cold.success:
            continue
        for start in (cold, previous):       # its own solution, and the last touchdown's plan
            if start is None:
                continue
            warm = planner.plan(**state, warm_start=start)
            assert warm.success
            np.testing.assert_allclose(warm.decision, cold.decision, atol=1e-7)
            np.testing.assert_allclose(warm.footholds_m, cold.footholds_m, atol=1e-7)
        previous = cold
    assert previous is not None


def test_solution_is_the_optimum_of_an_independent_solver(planner):
    for state in sample_touchdown_states(10, seed=11):
        plan = planner.plan(**state)
        if not plan.success:
            continue
        origin = state["touchdown_x_m"]
        H, f, A, bu, *_ = planner.qp_matrices(state["com_x_m"] - origin, state["com_vx_mps"], state["com_z_m"],
                                           state["stance_x_m"] - origin, state["target_speed_mps"])
        # quadprog: min 1/2 x'Gx - a'x  s.t.  C'x >= b
        x_ref = quadprog.solve_qp(H, -f, -A.T, -bu)[0]
        np.testing.assert_allclose(plan.decision, x_ref, atol=1e-6)


def test_failure_returns_the_fallback_and_the_flag(planner):
    cfg = planner.config
    plan = planner.plan(com_x_m=-0.07, com_vx_mps=2.0, com_z_m=0.85, stance_x_m=-0.14, touchdown_x_m=0.0,
                        target_speed_mps=0.2)
    assert not plan.success
    assert "infeasible" in plan.status
    k = 0.2 * cfg.step_time_s
    assert plan.step_length_m == pytest.approx(k)
    np.testing.assert_allclose(plan.footholds_m, [-0.14, 0.0, k, 2 * k][: planner.n_contacts])
    assert plan.decision is None
    with pytest.raises(ValueError, match="fallback"):
        plan.com_x(0.5)
    # the nominal step is clipped to the maximum step length
    fast = planner.plan(com_x_m=-0.07, com_vx_mps=3.0, com_z_m=0.85, stance_x_m=-0.14, touchdown_x_m=0.0,
                        target_speed_mps=5.0)
    assert not fast.success and fast.step_length_m == pytest.approx(cfg.step_length_max_m)


def test_bad_input_names_the_problem(planner, robot):
    ok = dict(com_x_m=-0.07, com_vx_mps=0.2, com_z_m=0.85, stance_x_m=-0.14, touchdown_x_m=0.0,
              target_speed_mps=0.2)
    with pytest.raises(ValueError, match="com_vx_mps"):
        planner.plan(**{**ok, "com_vx_mps": np.nan})
    with pytest.raises(ValueError, match="com_z_m"):
        planner.plan(**{**ok, "com_z_m": -0.1})
    with pytest.raises(ValueError, match="mass_kg"):
        FootstepMpc(planner.config, 0.0, robot.foot)


@pytest.mark.parametrize("key,value,message", [
    ("grid_dt_s", 0.3, "multiple of grid_dt_s"),
    ("n_free_params", 0, "planner.n_free_params: must be > 0"),
    ("ssp_s", 2.0, "more than one step"),
    ("contact", {"cop_fraction": 1.5, "friction_fraction": 0.6}, "cop_fraction must be in \\(0, 1\\]"),
    ("weights", {"a0": 1.0, "a1": 1.0, "a2": 1.0}, "planner.weights.step_regularization: missing key"),
])
def test_bad_config_names_the_key(key, value, message):
    raw = load_yaml(DEFAULT_PLANNER_YAML)
    raw[key] = value
    with pytest.raises(ConfigError, match=message):
        from_mapping(PlannerConfig, raw, "planner")


def test_other_timing_is_configurable(robot):
    cfg = dataclasses.replace(load_planner_config(), ssp_s=0.5, dsp_s=0.3)
    planner = FootstepMpc(cfg, robot.total_mass_kg, robot.foot)
    alpha = planner.load_weights(np.linspace(0.0, cfg.horizon_s, 401))
    np.testing.assert_allclose(alpha.sum(1), 1.0)
    plan = planner.plan(com_x_m=-0.07, com_vx_mps=0.3, com_z_m=0.85, stance_x_m=-0.14, touchdown_x_m=0.0,
                        target_speed_mps=0.2)
    assert plan.success
    assert np.all(_violations(planner, plan, planner.t_grid, planner.contact) <= 1e-9)
