"""The double support held while the robot lags its reference (``walking.hold``,
:class:`crunner_gym.gait.walker.Hold`): off, the pattern's clock is the simulation's; on (the
default), undisturbed walking never holds, and a backward push at the touchdown that the
previous default (profile ``v4``) falls from is held in the double support and recovered."""

import numpy as np
import pytest

from crunner_gym.benchmark import PushProtocol, push_trial, trial_env
from crunner_gym.config import ConfigError
from crunner_gym.gait.walker import Hold
from crunner_gym.profiles import V4
from crunner_gym.rollout import Rollout
from crunner_gym.system import WalkingSystem


def test_the_default_holds_and_the_previous_profile_does_not():
    assert WalkingSystem().walking.hold == Hold(band_m=0.03, dead_band_m=0.03)
    assert WalkingSystem(profile=V4).walking.hold.band_m == 0.0


@pytest.mark.parametrize("walking", [{"hold": {"band_m": -0.01}}, {"hold": {"dead_band_m": float("nan")}}])
def test_a_bad_hold_is_named(walking):
    with pytest.raises(ConfigError, match="hold"):
        WalkingSystem(walking=walking)


def test_undisturbed_walking_never_holds_and_the_clock_is_the_simulations():
    system = WalkingSystem()
    rollout = Rollout.of(system)
    rollout.reset()
    walker = system.walker
    for _ in range(4000):       # 4 s: five steps, each double support tested
        rollout.tick()
        assert walker.clock_s == system.sim.time
    assert walker.held_s == 0.0 and not rollout.fell


def test_a_backward_push_at_the_touchdown_is_held_and_recovered():
    """-25 N s at phase 0.75 (the touchdown) of the protocol's first pushed step, the MPC: the
    robot falls without the hold (the QP infeasible), recovers with it, its clock held back."""
    recovered, held = {}, {}
    for profile in (None, V4):
        env_id, kwargs = trial_env("mpc", PushProtocol(profile=profile))
        seen = held[profile] = []
        watch = lambda task: (lambda info: seen.append(task.walker.held_s))  # noqa: E731
        recovered[profile] = push_trial(env_id, kwargs, -25.0, 0.75, 0, 0.1, observers=[watch])["recovered"]
    assert max(held[None]) > 0.05 and max(held[V4]) == 0.0
    assert recovered == {None: True, V4: False}


def test_the_compiled_capture_lag_is_the_capture_points_difference():
    """:func:`crunner_gym.fast.planar.capture_lag` against MuJoCo's CoM of the simulated robot and
    the link model's CoM of the reference, in a double support of the walk."""
    system = WalkingSystem()
    rollout = Rollout.of(system)
    rollout.reset()
    walker, sim = system.walker, system.sim
    checked = 0
    for _ in range(2000):
        info = rollout.tick()
        ref = info.reference
        if not all(ref.balancing):
            continue
        lag, v_term = walker.inner.capture_lag(sim.sensed(), ref, walker.pattern.anchor_z_m, 0.3)
        com, vcom = sim.com(), sim.com_velocity()
        omega = np.sqrt(9.81 / (com[1] - walker.pattern.anchor_z_m))
        c_ref, v_ref = walker.reference_com(ref)
        assert lag == pytest.approx(c_ref[0] - (com[0] + vcom[0] / omega), abs=1e-9)
        assert v_term == pytest.approx(max(v_ref, 0.0) / omega, abs=1e-9)
        checked += 1
    assert checked > 300
