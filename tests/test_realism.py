"""The non-idealities of crunner_gym.robot.realism: each does what it says, all off changes nothing."""

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym import cli
from crunner_gym.config import ConfigError
from crunner_gym.metrics import EnergyMeter
from crunner_gym.robot.params import Electrical
from crunner_gym.robot.realism import (BLOCKS, Actuation, Encoders, Latency, MotorFriction, PowerElectronics,
                                       Realism, Sensors, TorqueLag, TorqueSensing, load_realism, profiles,
                                       resolve_realism)
from crunner_gym.robot.sim import CRunnerSim
from crunner_gym.rollout import Rollout
from crunner_gym.system import WalkingSystem

DT = 1e-3


# ---- configuration ---------------------------------------------------------------------------
def test_profiles_load_ideal_is_all_off_realistic_has_every_block():
    assert set(profiles()) >= {"ideal", "realistic"}
    assert load_realism("ideal") == Realism() and Realism().blocks_on == ()
    realistic = load_realism("realistic")
    assert realistic.blocks_on == BLOCKS and realistic.senses and realistic.actuates and realistic.noisy
    assert resolve_realism("realistic") == realistic and resolve_realism(realistic) is realistic
    assert resolve_realism(None) == Realism()
    assert resolve_realism({"latency": {"ticks": 2}}) == Realism(latency=Latency(2))
    only = realistic.only("torque_lag")
    assert only.blocks_on == ("torque_lag",) and only.torque_lag == realistic.torque_lag


@pytest.mark.parametrize("value, match", [
    ("nope", "unknown profile 'nope'"),
    ({"latency": {"ticks": -1}}, r"realism\.latency\.ticks: must be >= 0"),
    ({"latency": {"ticks": 1.5}}, r"realism\.latency\.ticks: expected an integer"),
    ({"encoders": {"resolution": 1e-3}}, r"realism\.encoders\.resolution"),
    ({"power_electronics": {"drive_efficiency": 1.2}}, r"realism\.power_electronics: drive_efficiency"),
    (3, "realism: expected a mapping"),
])
def test_bad_realism_is_a_named_config_error(value, match):
    with pytest.raises(ConfigError, match=match):
        resolve_realism(value)


def test_env_checks_the_realism_argument():
    with pytest.raises(TypeError, match="realism must be"):
        gym.make("CRunner-v5", realism=3)
    with pytest.raises(ConfigError, match="unknown profile"):
        gym.make("CRunner-v5", realism="nope")


def test_commands_name_an_unknown_profile(capsys):
    assert cli.main(["rigid-compare", "--realism", "nope", "--json"]) == 2
    assert "unknown profile 'nope'" in capsys.readouterr().err


# ---- each non-ideality ----------------------------------------------------------------------
def test_rotor_friction_opposes_the_rotor_motion_with_the_set_magnitude():
    c, b = 5.0, 2.5
    sim = CRunnerSim(realism=Realism(motor_friction=MotorFriction(c, b)))
    dtheta = np.array([0.4, -0.3, 0.0, 1.2, -2.0, 0.05])
    sim.set_state(np.array([0.0, 1.5, 0.0]), np.zeros(6), dtheta=dtheta)     # in the air: no contacts
    sim.step(np.zeros(6))
    f = sim.friction_torque()
    np.testing.assert_allclose(f, -(c * np.sign(dtheta) + b * dtheta), rtol=0, atol=1e-15)
    assert np.all(f * dtheta <= 0.0) and np.all(np.abs(f[dtheta != 0]) >= c)
    ideal = CRunnerSim()
    ideal.set_state(np.array([0.0, 1.5, 0.0]), np.zeros(6), dtheta=dtheta)
    ideal.step(np.zeros(6))
    moving = dtheta != 0
    slowed = np.abs(sim.dtheta()[moving]) < np.abs(ideal.dtheta()[moving])        # it brakes every moving rotor
    assert slowed.all() and np.all(ideal.friction_torque() == 0.0)


def test_encoder_quantization_is_a_staircase_of_the_set_resolution():
    sim = CRunnerSim()
    res_link, res_motor = 2 * np.pi / 2 ** 14, 2 * np.pi / 2 ** 16
    sensors = Sensors(Realism(encoders=Encoders(res_link, res_motor)), sim.model.nq, sim.model.nv, sim.base_qpos,
                      sim.base_dof, sim.joint_qpos, sim.rotor_qpos, sim.stiffness, DT)
    qpos = sim.data.qpos.copy()
    levels = set()
    for q in np.linspace(0.1, 0.1 + 20 * res_link, 401):
        qpos[sim.joint_qpos] = q
        qpos[sim.rotor_qpos] = q
        mq, mv = sensors.read(qpos, sim.data.qvel)
        link, motor = mq[sim.joint_qpos], mq[sim.rotor_qpos]
        assert np.all(link == link[0]) and abs(link[0] - q) <= res_link / 2 + 1e-15
        assert abs(motor[0] - q) <= res_motor / 2 + 1e-15
        assert np.allclose(link[0] / res_link, round(link[0] / res_link), atol=1e-9)
        assert np.array_equal(mq[sim.base_qpos], qpos[sim.base_qpos]) and np.array_equal(mv, sim.data.qvel)
        levels.add(round(link[0] / res_link))
    assert len(levels) == 21          # 20 resolutions swept: 21 steps of the staircase


@pytest.mark.parametrize("n", [1, 2, 5])
def test_latency_delays_the_command_by_exactly_n_ticks(n):
    act = Actuation(Realism(latency=Latency(n)), DT)
    cmds = [np.full(6, float(k)) + np.arange(6) for k in range(1, 20)]
    out = [act.command(c) for c in cmds]
    for k, o in enumerate(out):
        np.testing.assert_array_equal(o, cmds[max(k - n, 0)])     # before the line fills: the first command
    with pytest.raises(ValueError, match="finite"):
        act.command(np.full(6, np.nan))


def test_torque_lag_step_response_has_the_set_time_constant():
    T = 0.004
    act = Actuation(Realism(torque_lag=TorqueLag(T)), DT)
    act.command(np.zeros(6))                                     # primed at rest
    u = np.array([act.command(np.ones(6))[0] for _ in range(40)])
    n = np.arange(1, 41)
    np.testing.assert_allclose(u, 1.0 - np.exp(-n * DT / T), rtol=1e-12)
    assert abs(u[round(T / DT) - 1] - (1.0 - math.exp(-1.0))) < 1e-12      # 63.2 % after one time constant


def test_sensing_noise_has_the_set_std_and_bias_and_is_seeded():
    sim = CRunnerSim()
    realism = resolve_realism({"torque_sensing": {"noise_std_Nm": 0.5, "bias_Nm": 1.0},
                               "base_estimate": {"position_std_m": 0.002, "pitch_std_rad": 0.003,
                                                 "velocity_std_mps": 0.02, "pitch_rate_std_rad_s": 0.01}})

    def draws(seed, n=20000):
        s = Sensors(realism, sim.model.nq, sim.model.nv, sim.base_qpos, sim.base_dof, sim.joint_qpos,
                    sim.rotor_qpos, sim.stiffness, DT, seed)
        tau, base = [], []
        for _ in range(n):
            mq, mv = s.read(sim.data.qpos, sim.data.qvel)
            tau.append(sim.stiffness * (mq[sim.rotor_qpos] - mq[sim.joint_qpos]))
            base.append(np.concatenate([mq[sim.base_qpos], mv[sim.base_dof]]))
        return np.array(tau) - sim.spring_torque(), np.array(base) - np.concatenate([sim.base_pose(),
                                                                                       sim.base_velocity()])

    tau_err, base_err = draws(7)
    np.testing.assert_allclose(tau_err.mean(axis=0), 1.0, atol=0.02)
    np.testing.assert_allclose(tau_err.std(axis=0), 0.5, rtol=0.03)
    stds = np.array([2e-3, 2e-3, 3e-3, 2e-2, 2e-2, 1e-2])
    assert np.all(np.abs(base_err.mean(axis=0)) < 4 * stds / np.sqrt(len(base_err)))      # unbiased
    np.testing.assert_allclose(base_err.std(axis=0), stds, rtol=0.03)
    again, _ = draws(7, 50)
    other, _ = draws(8, 50)
    assert np.array_equal(again, tau_err[:50]) and not np.array_equal(other, again)


def test_correlated_base_noise_keeps_its_std_and_has_the_set_correlation_time():
    sim = CRunnerSim()
    tau_c = 0.01
    realism = resolve_realism({"base_estimate": {"velocity_std_mps": 0.02, "correlation_time_s": tau_c}})
    s = Sensors(realism, sim.model.nq, sim.model.nv, sim.base_qpos, sim.base_dof, sim.joint_qpos, sim.rotor_qpos,
                sim.stiffness, DT, seed=3)
    v = np.array([s.read(sim.data.qpos, sim.data.qvel)[1][sim.base_dof[0]] for _ in range(100000)])
    v -= sim.base_velocity()[0]
    assert v.std() == pytest.approx(0.02, rel=0.05)
    lag1 = np.corrcoef(v[:-1], v[1:])[0, 1]
    assert lag1 == pytest.approx(math.exp(-DT / tau_c), abs=0.005)


def test_power_electronics_losses_in_the_electric_power():
    e = Electrical(10.0, 0.0, False)
    dq, tau, dth, tau_m = np.zeros(6), np.zeros(6), np.full(6, 2.0), np.full(6, 10.0)
    ideal = EnergyMeter(e).powers(dq, tau, dth, tau_m)[2]
    p_el = 6 * (2.0 * 10.0 + 10.0 ** 2 / 10.0 ** 2)
    assert ideal == p_el
    lossy = EnergyMeter(e, PowerElectronics(0.8, 3.0)).powers(dq, tau, dth, tau_m)[2]
    assert lossy == pytest.approx(p_el + 0.25 * p_el + 6 * 3.0)


# ---- all off changes nothing; seeded and picklable with it on ---------------------------------
def _rollout_state(**kwargs) -> np.ndarray:
    system = WalkingSystem(**kwargs)
    rollout = Rollout.of(system)
    rollout.reset()
    rollout.run(max_ticks=1500)
    d = system.sim.data
    return np.concatenate([d.qpos, d.qvel, system.sim.motor_torque_applied, [rollout.qp_infeasible_ticks]])


def test_every_non_ideality_off_is_the_default_bit_for_bit():
    default = _rollout_state()
    zeros = {"motor_friction": {"coulomb_Nm": 0.0}, "latency": {"ticks": 0}, "torque_lag": {"time_constant_s": 0.0},
             "encoders": {"link_resolution_rad": 0.0}, "torque_sensing": {"bias_Nm": 0.0}}
    for realism in ("ideal", Realism(), zeros):
        assert np.array_equal(_rollout_state(realism=realism), default)
    assert not np.array_equal(_rollout_state(realism={"latency": {"ticks": 1}}), default)


def _steps(env, n):
    return [env.step(np.zeros(1, dtype=np.float32))[0] for _ in range(n)]


@pytest.mark.slow
def test_env_with_realism_is_seeded_and_pickles_mid_episode():
    env = gym.make("CRunner-v5", realism="realistic", reset_noise_scale=0.0)
    env.reset(seed=3)
    a = _steps(env, 5)
    env.reset(seed=3)
    assert all(np.array_equal(x, y) for x, y in zip(_steps(env, 5), a))
    env.reset(seed=4)
    assert not all(np.array_equal(x, y) for x, y in zip(_steps(env, 5), a))    # the sensing noise follows the seed
    env.reset(seed=3)
    _steps(env, 4)                                                                # mid-episode
    copy = pickle.loads(pickle.dumps(env))
    rest = _steps(env, 8)
    assert all(np.array_equal(x, y) for x, y in zip(_steps(copy, 8), rest))
    default, ideal = gym.make("CRunner-v5"), gym.make("CRunner-v5", realism="ideal")
    assert np.array_equal(default.reset(seed=1)[0], ideal.reset(seed=1)[0])
    assert all(np.array_equal(x, y) for x, y in zip(_steps(default, 3), _steps(ideal, 3)))
    for e in (env, copy, default, ideal):
        e.close()


# ---- crunner rigid-compare's table -------------------------------------------------------------
def test_rigid_compare_limits_and_plot(tmp_path):
    from crunner_gym.experiments import rigid_compare

    def runs(walked):
        return {"runs": [{"planned_speed_m_s": 0.1 * i, "walked": w} for i, w in enumerate(walked)],
                "fastest_walked_m_s": max(0.1 * i for i, w in enumerate(walked) if w)}

    limits = rigid_compare.speed_limits({"sea": runs([True] * 4), "rigid": runs([True, True, False, True, False])})
    sea, rigid = limits["sea"], limits["rigid"]
    assert sea["slowest_fall_m_s"] is None and sea["walks_every_speed_up_to_m_s"] == pytest.approx(0.3)
    assert rigid["fastest_walked_m_s"] == pytest.approx(0.3) and rigid["slowest_fall_m_s"] == 0.2
    assert rigid["walks_every_speed_up_to_m_s"] == 0.1 and rigid["fell_m_s"] == [0.2, 0.4]
    path = rigid_compare.plot_limits({"ideal": limits, "latency alone": limits}, tmp_path / "limits.png")
    assert (tmp_path / "limits.png").stat().st_size > 1000 and path.endswith("limits.png")


def test_rigid_compare_share_over_seeds():
    from crunner_gym.experiments import rigid_compare

    def result(walked):
        return {"rigid": {"runs": [{"planned_speed_m_s": 0.1 * i, "walked": w} for i, w in enumerate(walked)]}}

    over = rigid_compare.over_seeds([result([True, True, True]), result([True, False, True])], [0, 1])["rigid"]
    assert over["walked_share"] == {"0.0000": 1.0, "0.1000": 0.5, "0.2000": 1.0}
    assert over["walks_in_every_seed_up_to_m_s"] == 0.0 and over["slowest_fall_in_any_seed_m_s"] == 0.1
