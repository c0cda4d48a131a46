"""The robot description: mass, DoF order, MuJoCo vs Pinocchio, SEA physics, energy, limits."""

import dataclasses

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from crunner_gym.robot.mjcf import build_mjcf, build_sea_rig, write_mjcf
from crunner_gym.robot.params import load_robot
from crunner_gym.robot.pinocchio_model import build_link_model, frame_id, planar_jacobian
from crunner_gym.control.posture import double_support_pose
from crunner_gym.robot.sim import CRunnerSim


@pytest.fixture(scope="module")
def sim():
    return CRunnerSim()


def test_total_mass(sim):
    assert abs(sim.total_mass_kg - 67.0) <= 0.5
    assert sim.total_mass_kg == pytest.approx(sim.params.total_mass_kg)


def test_dof_names_and_order(sim):
    m = sim.model
    names = [m.joint(i).name for i in range(m.njnt)]
    assert names == ["base_x", "base_z", "base_pitch",
                     "rotor_hip_r", "hip_r", "rotor_knee_r", "knee_r", "rotor_ankle_r", "ankle_r",
                     "rotor_hip_l", "hip_l", "rotor_knee_l", "knee_l", "rotor_ankle_l", "ankle_l"]
    assert m.nq == m.nv == 15 and m.nu == 6
    assert list(sim.link_dof) == [0, 1, 2, 4, 6, 8, 10, 12, 14]
    assert list(sim.rotor_dof) == [3, 5, 7, 9, 11, 13]


def _random_state(rng, sim):
    base = np.array([rng.uniform(-1, 1), rng.uniform(0.5, 1.5), rng.uniform(-0.5, 0.5)])
    q = rng.uniform(-0.8, 0.8, 6)
    theta = q + rng.uniform(-0.1, 0.1, 6)
    return base, q, theta


def test_pinocchio_matches_mujoco(sim):
    pm = build_link_model(sim.params)
    pd = pm.createData()
    rng = np.random.default_rng(0)
    jac = np.zeros((3, sim.model.nv))
    jacr = np.zeros((3, sim.model.nv))
    M = np.zeros((sim.model.nv, sim.model.nv))
    for _ in range(20):
        base, q, theta = _random_state(rng, sim)
        sim.set_state(base, q, theta)
        y = sim.y()
        pin.crba(pm, pd, y)
        Mp = np.triu(pd.M) + np.triu(pd.M, 1).T
        mujoco.mj_fullM(sim.model, sim.data, M)
        L = sim.link_dof
        np.testing.assert_allclose(Mp, M[np.ix_(L, L)], atol=1e-9)
        np.testing.assert_allclose(pin.centerOfMass(pm, pd, y)[[0, 2]], sim.com(), atol=1e-9)
        pin.computeJointJacobians(pm, pd, y)
        pin.updateFramePlacements(pm, pd)
        for side, site in enumerate(sim.sole_site):
            mujoco.mj_jacSite(sim.model, sim.data, jac, jacr, site)
            Jm = np.vstack([jac[0], jac[2], jacr[1]])[:, L]
            Jp = planar_jacobian(pm, pd, frame_id(pm, f"sole_{'rl'[side]}"))
            np.testing.assert_allclose(Jp, Jm, atol=1e-9)
            np.testing.assert_allclose(pd.oMf[frame_id(pm, f"sole_{'rl'[side]}")].translation[[0, 2]],
                                       sim.foot_pose(side)[:2], atol=1e-9)


def test_spring_torque_is_K_times_deflection(sim):
    rng = np.random.default_rng(1)
    base, q, theta = _random_state(rng, sim)
    sim.set_state(base, q, theta)
    tau = sim.stiffness * (theta - q)
    np.testing.assert_allclose(sim.spring_torque(), tau, rtol=1e-12)
    # the tendon's passive force: +tau on the link, -tau on the rotor
    np.testing.assert_allclose(sim.data.qfrc_passive[sim.joint_dof], tau, atol=1e-9)
    np.testing.assert_allclose(sim.data.qfrc_passive[sim.rotor_dof], -tau, atol=1e-9)


def _oscillate(K, B, I, D, seconds=2.0, dt=1e-4):
    m = mujoco.MjModel.from_xml_string(build_sea_rig(K, B, I, D, timestep_s=dt))
    d = mujoco.MjData(m)
    # equal and opposite momenta: the relative mode only
    d.qvel[:] = [1.0 / B, -1.0 / I]
    rel = []
    for _ in range(int(seconds / dt)):
        mujoco.mj_step(m, d)
        rel.append(d.qpos[0] - d.qpos[1])
    return np.array(rel), dt


def _peaks(x):
    i = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:])) + 1
    return i[x[i] > 0]


@pytest.mark.parametrize("K,I", [(451.0, 2.7), (560.0, 0.3), (423.0, 0.05)])
def test_sea_natural_frequency(K, I):
    B = 1.62
    rel, dt = _oscillate(K, B, I, 0.0)
    peaks = _peaks(rel)
    period = np.mean(np.diff(peaks)) * dt
    omega_expected = np.sqrt(K * (1 / B + 1 / I))
    assert 2 * np.pi / period == pytest.approx(omega_expected, rel=0.01)


def test_sea_damper_ratio():
    K, B, I = 451.0, 1.62, 2.7
    mu = B * I / (B + I)                      # reduced inertia of the relative mode
    D = 2 * 0.1 * np.sqrt(K * mu)             # damping ratio 0.1
    zeta_expected = D / (2 * np.sqrt(K * mu))
    rel, dt = _oscillate(K, B, I, D, seconds=1.0)
    peaks = _peaks(rel)[:4]
    delta = np.mean(np.log(rel[peaks[:-1]] / rel[peaks[1:]]))   # logarithmic decrement
    zeta = delta / np.sqrt(4 * np.pi ** 2 + delta ** 2)
    assert zeta == pytest.approx(zeta_expected, rel=0.02)


def test_damper_is_off_by_default_and_configurable():
    p = load_robot()
    assert "damping=\"0\"" in build_mjcf(p)
    damped = dataclasses.replace(p, actuators=dataclasses.replace(
        p.actuators, damper_Nms_per_rad=dataclasses.replace(p.actuators.damper_Nms_per_rad, knee=3.0)))
    sim = CRunnerSim(damped)
    sim.set_state(np.array([0, 1, 0]), np.zeros(6), np.zeros(6), dtheta=np.array([0, 1.0, 0, 0, 0, 0]))
    np.testing.assert_allclose(sim.damper_torque(), [0, 3.0, 0, 0, 0, 0])
    np.testing.assert_allclose(sim.data.qfrc_passive[sim.joint_dof][1], 3.0, atol=1e-9)


def test_energy_conserved_rk4():
    p = load_robot()
    p = dataclasses.replace(p, simulation=dataclasses.replace(p.simulation, integrator="RK4"))
    sim = CRunnerSim(p)
    rng = np.random.default_rng(2)
    q = rng.uniform(-0.5, 0.5, 6)
    sim.set_state(np.array([0.0, 30.0, 0.1]), q, q + rng.uniform(-0.05, 0.05, 6),
                  dbase=np.array([0.3, 0.0, 0.5]), dq=rng.uniform(-1, 1, 6), dtheta=rng.uniform(-1, 1, 6))
    # the springs' potential is part of the bookkeeping
    mujoco.mj_energyPos(sim.model, sim.data)
    gravity_only = -sim.total_mass_kg * sim.model.opt.gravity[2] * sim.data.subtree_com[sim.trunk_body][2]
    spring = 0.5 * np.sum(sim.stiffness * (sim.theta() - sim.q()) ** 2)
    assert sim.data.energy[0] == pytest.approx(gravity_only + spring, rel=1e-9)
    e0 = sim.energy()
    energies = []
    for _ in range(2000):
        sim.step(np.zeros(6))
        energies.append(sim.energy())
    assert sim.data.ncon == 0
    assert np.max(np.abs(np.array(energies) - e0)) <= 0.01 * abs(e0)


def test_foot_wrenches_obey_newton_and_stay_in_the_sole():
    """Sum of foot wrenches = m (a_CoM - g) while the unpowered robot sinks onto its feet;
    every CoP lies on the sole (checks the moment's sign convention)."""
    p = load_robot()
    sim = CRunnerSim(dataclasses.replace(p, simulation=dataclasses.replace(p.simulation, timestep_s=1e-4)))
    base, q = double_support_pose(sim, feet_x=(0.1, -0.1), pitch=0.1)
    sim.set_state(base, q)
    lo, hi = p.foot.cop_range_m
    m, h, checked = sim.total_mass_kg, sim.model.opt.timestep, 0
    for k in range(3000):
        v0 = sim.com_velocity()
        W = sim.foot_wrenches()
        sim.step(np.zeros(6))
        if k % 100 == 50 and W[:, 1].sum() > 100.0:
            a = (sim.com_velocity() - v0) / h
            np.testing.assert_allclose(W[:, :2].sum(axis=0), m * (a + [0.0, 9.81]), rtol=0.02, atol=5.0)
            for w in W:
                if w[1] > 10.0:
                    assert lo - 2e-3 <= -w[2] / w[1] <= hi + 2e-3   # contact points sit ~penetration/2 below the sole
            checked += 1
    assert checked >= 10


def test_write_mjcf_roundtrip(tmp_path):
    p = load_robot()
    path = write_mjcf(p, tmp_path / "crunner.xml")
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.nv == 15 and float(np.sum(m.body_mass)) == pytest.approx(p.total_mass_kg)


def test_drive_limits_are_met_and_counted():
    sim = CRunnerSim()
    a = sim.params.actuators
    sim.set_state(np.array([0.0, 30.0, 0.0]), np.zeros(6))
    sim.step(np.array([1000.0, -1000.0, 0, 0, 0, 0]))
    np.testing.assert_allclose(sim.motor_torque_applied[:2], [a.motor_torque_max_Nm, -a.motor_torque_max_Nm])
    assert sim.limit_counts.motor_torque == 1
    assert list(sim.limit_counts.per_joint["motor_torque"]) == [1, 1, 0, 0, 0, 0]
    # at the speed limit, torque along the motion is cut, braking torque passes
    fast = np.array([a.motor_speed_max_rad_s + 0.1, 0, 0, 0, 0, 0])
    sim.set_state(np.array([0.0, 30.0, 0.0]), np.zeros(6), dtheta=fast)
    sim.step(np.array([100.0, 0, 0, 0, 0, 0]))
    assert sim.motor_torque_applied[0] == 0.0
    assert sim.limit_counts.motor_speed == 1
    sim.step(np.array([-100.0, 0, 0, 0, 0, 0]))
    assert sim.motor_torque_applied[0] == -100.0
    # link torque beyond 200 N m is counted (the mechanism itself does not stop it)
    q = np.zeros(6)
    sim.set_state(np.array([0.0, 30.0, 0.0]), q, theta=q + np.array([0, 0.5, 0, 0, 0, 0]))
    sim.step(np.zeros(6))
    assert sim.limit_counts.link_torque == 1 and sim.limit_counts.per_joint["link_torque"][1] == 1


def test_drive_rejects_bad_commands():
    sim = CRunnerSim()
    with pytest.raises(ValueError, match="6 finite"):
        sim.step(np.array([np.nan, 0, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match="6 finite"):
        sim.step(np.zeros(5))


def test_a_body_on_the_floor_is_a_fall_and_standing_feet_are_not():
    sim = CRunnerSim(load_robot())
    h_min = 0.55
    sim.set_state(np.array([0.0, 0.9, 0.0]), np.zeros(6))        # legs straight, feet just above the floor
    assert not sim.non_foot_contact() and not sim.fallen(h_min)
    assert sim.fallen(0.95)                                       # the base below the threshold
    sim.set_state(np.array([0.0, 0.5, 0.0]), np.zeros(6))        # base 0.5 m high, legs straight: shanks in the floor
    assert sim.data.ncon > 0 and sim.non_foot_contact() and sim.fallen(0.1)
    sim.data.qvel[0] = np.nan                                    # a diverged simulation is a fall too
    sim.set_state(np.array([0.0, 0.9, 0.0]), np.zeros(6), dbase=np.array([np.nan, 0.0, 0.0]))
    assert sim.fallen(h_min)
