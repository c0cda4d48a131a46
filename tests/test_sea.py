"""SEA motor position cascade, eq. (30)-(31): torque step response and saturations."""

import numpy as np
import pytest
import scipy.linalg

from crunner_gym.config import ConfigError, from_mapping, load_yaml
from crunner_gym.control.params import DEFAULT_CONTROLLER_YAML, ControllerConfig, SeaGains, load_controller
from crunner_gym.control.sea import SeaCascade

K_SPRING = 451.0     # hip [N m/rad]
B_MOTOR = 1.62       # [kg m^2]
TAU_MAX, SPEED_MAX = 400.0, 5.2
DT = 1e-3


def _gains() -> SeaGains:
    return load_controller().sea


def _simulate(tau_d: float, duration_s: float):
    """One SEA with its link held (q = 0): B theta'' = tau_m - K theta, semi-implicit Euler
    at 1 kHz (MuJoCo's integrator). Returns t, link torque, motor torque, speed, speed command."""
    sea = SeaCascade(_gains(), np.array([K_SPRING]), np.array([B_MOTOR]), TAU_MAX, SPEED_MAX, DT)
    theta = dtheta = 0.0
    rows = []
    zero = np.zeros(1)
    for k in range(int(duration_s / DT)):
        tau_m = sea.compute(np.array([tau_d]), zero, zero, np.array([theta]), np.array([dtheta]))[0]
        rows.append((k * DT, K_SPRING * theta, tau_m, dtheta, sea.velocity_command[0]))
        dtheta += DT * (tau_m - K_SPRING * theta) / B_MOTOR
        theta += DT * dtheta
    return np.array(rows).T


def _rise_time(t, y, final):
    return t[np.argmax(y >= 0.9 * final)] - t[np.argmax(y >= 0.1 * final)]


def _implied_step_response(g: SeaGains, t: np.ndarray) -> np.ndarray:
    """Link torque after a unit step of tau_d, from eq. (30)-(31) with the link held, linear,
    continuous time: state [theta, theta', int(dtheta_c - theta')]."""
    A = np.array([[0.0, 1.0, 0.0],
                  [-(g.K_VP * g.K_P + K_SPRING) / B_MOTOR, -g.K_VP / B_MOTOR, g.K_VI / B_MOTOR],
                  [-g.K_P, -1.0, 0.0]])
    b = np.array([0.0, (g.K_VP * g.K_P / K_SPRING + 1.0) / B_MOTOR, g.K_P / K_SPRING])
    # augmented exponential: x(t) = int_0^t e^{A s} ds b
    M = np.zeros((4, 4))
    M[:3, :3], M[:3, 3] = A, b
    return np.array([K_SPRING * scipy.linalg.expm(M * ti)[0, 3] for ti in t])


def test_torque_step_rise_time_matches_gains():
    step = 20.0                                    # small: no saturation
    t, tau, tau_m, _, _ = _simulate(step, 1.0)
    t_fine = np.linspace(0.0, 0.2, 2001)
    implied = step * _implied_step_response(_gains(), t_fine)
    rise_sim = _rise_time(t, tau, step)
    rise_implied = _rise_time(t_fine, implied, step)
    assert 0.015 < rise_implied < 0.030            # ~10 Hz torque loop, damping ratio ~0.45
    assert rise_sim == pytest.approx(rise_implied, rel=0.08)
    assert np.max(tau) == pytest.approx(np.max(implied), rel=0.05)   # same overshoot
    assert tau[-1] == pytest.approx(step, rel=1e-3)                   # integral: no steady error
    assert np.max(np.abs(tau_m)) < TAU_MAX


def test_saturations_hold_and_no_windup():
    step = 190.0                                   # rotor must travel 0.42 rad: speed- and torque-limited
    t, tau, tau_m, _, v_c = _simulate(step, 1.5)
    assert np.max(np.abs(tau_m)) <= TAU_MAX + 1e-9
    assert np.any(np.abs(tau_m) == TAU_MAX)        # the torque limit was reached
    assert np.max(np.abs(v_c)) <= SPEED_MAX + 1e-12
    assert np.any(np.abs(v_c) == SPEED_MAX)        # and the speed limit
    # (the motor's actual speed is limited by the drive, CRunnerSim.drive, not by the cascade:
    # cruising at the command limit the tau_d feedforward still accelerates it, eq. (30))
    # settles within 1 % by 0.5 s, overshooting no more than the linear loop (~20 %)
    assert np.all(np.abs(tau[t > 0.5] - step) < 0.01 * step)
    assert np.max(tau) < 1.2 * step


def test_integrator_frozen_while_saturated():
    """Conditional integration: a motor stalled at the torque limit (rotor blocked 0.5 rad short
    of theta_d for 2 s) does not wind the velocity integral up; it integrates again once the
    error reverses."""
    sea = SeaCascade(_gains(), np.array([K_SPRING]), np.array([B_MOTOR]), TAU_MAX, SPEED_MAX, DT)
    zero = np.zeros(1)
    for _ in range(2000):
        tau_m = sea.compute(np.array([150.0]), zero, zero, np.array([-0.2]), zero)
    assert tau_m[0] == TAU_MAX
    assert sea.integral[0] == 0.0
    sea.compute(np.array([0.0]), zero, zero, np.array([0.01]), zero)   # error reversed, unsaturated
    assert sea.integral[0] < 0.0


def test_feedforward_holds_a_moving_link():
    """theta_d = K^-1 tau_d + q (eq. 31): with the link moving at constant speed the cascade
    keeps the spring torque at tau_d (dtheta_d = dq)."""
    sea = SeaCascade(_gains(), np.array([K_SPRING]), np.array([B_MOTOR]), TAU_MAX, SPEED_MAX, DT)
    q_rate, tau_d = 1.0, 30.0
    theta, dtheta = tau_d / K_SPRING, q_rate
    for k in range(2000):
        q = k * DT * q_rate
        tau_m = sea.compute(np.array([tau_d]), np.array([q]), np.array([q_rate]),
                            np.array([theta]), np.array([dtheta]))[0]
        dtheta += DT * (tau_m - K_SPRING * (theta - q)) / B_MOTOR
        theta += DT * dtheta
    assert K_SPRING * (theta - 2000 * DT * q_rate) == pytest.approx(tau_d, abs=0.5)


def test_bad_gains_and_inputs_raise():
    raw = load_yaml(DEFAULT_CONTROLLER_YAML)
    raw["sea"]["K_P"] = -1.0
    with pytest.raises(ConfigError, match="controller.sea.K_P: must be > 0"):
        from_mapping(ControllerConfig, raw, "controller")
    raw = load_yaml(DEFAULT_CONTROLLER_YAML)
    raw["sea"]["K_D"] = 1.0
    with pytest.raises(ConfigError, match="unknown key"):
        from_mapping(ControllerConfig, raw, "controller")
    with pytest.raises(ValueError, match="torque_max_Nm"):
        SeaCascade(_gains(), np.ones(6), np.ones(6), 0.0, SPEED_MAX, DT)
    with pytest.raises(ValueError, match="positive vectors"):
        SeaCascade(_gains(), np.ones(6), np.ones(5), TAU_MAX, SPEED_MAX, DT)


def test_the_speed_command_fraction_keeps_the_velocity_command_below_the_drive_limit():
    from crunner_gym.config import with_overrides
    from crunner_gym.control.inner_loop import InnerLoop
    from crunner_gym.robot.sim import CRunnerSim

    sim = CRunnerSim()
    limit = sim.params.actuators.motor_speed_max_rad_s
    config = with_overrides(load_controller(), {"sea": {"speed_command_fraction": 0.8}}, "controller")
    inner = InnerLoop(config, sim)
    assert inner.sea.speed_max == pytest.approx(0.8 * limit)
    zero = np.zeros(6)
    inner.sea.compute(np.full(6, 150.0), zero, zero, zero, zero)     # a large torque step: the command saturates
    assert np.all(np.abs(inner.sea.velocity_command) <= 0.8 * limit + 1e-12)
    assert np.max(np.abs(inner.sea.velocity_command)) == pytest.approx(0.8 * limit)
    for bad in (0.0, 1.2):
        with pytest.raises(ConfigError, match="speed_command_fraction"):
            with_overrides(load_controller(), {"sea": {"speed_command_fraction": bad}}, "controller")
