import numpy as np
import pytest

from crunner_gym.pushes import Push, PushSchedule, RandomPushes
from crunner_gym.envs.randomize import Randomization
from crunner_gym.robot.params import load_robot
from crunner_gym.robot.sim import CRunnerSim


def test_push_impulse_and_timing():
    p = Push.from_impulse(12.0, 0.1, start_s=1.0)
    assert p.force_N == pytest.approx(120.0) and p.impulse_Ns == pytest.approx(12.0)
    assert p.force_at(0.99) == 0.0 and p.force_at(1.0) == 120.0 and p.force_at(1.1) == 0.0
    with pytest.raises(ValueError, match="duration_s must be > 0"):
        Push(10.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="force_N must be finite"):
        Push(float("nan"), 0.1, 1.0)


def test_schedule_drives_the_base_and_the_impulse_shows_in_momentum():
    sim = CRunnerSim()
    sim.set_state(np.array([0.0, 30.0, 0.0]), np.zeros(6))   # in the air: momentum changes only by the push
    sched = PushSchedule(sim.trunk_body, [Push.from_impulse(10.0, 0.05, start_s=0.01)])
    v0 = sim.com_velocity()[0]
    for _ in range(100):
        sched.apply(sim.data, sim.time)
        sim.step(np.zeros(6))
    assert sim.total_mass_kg * (sim.com_velocity()[0] - v0) == pytest.approx(10.0, rel=0.02)


def test_random_pushes_are_seeded_and_bounded():
    rp = RandomPushes(interval_s=1.0, impulse_min_Ns=5.0, impulse_max_Ns=15.0)
    a = rp.sample(np.random.default_rng(3), 30.0)
    b = rp.sample(np.random.default_rng(3), 30.0)
    assert a == b and len(a) > 5
    assert all(5.0 <= abs(p.impulse_Ns) <= 15.0 + 1e-9 and p.start_s >= 2.0 for p in a)


def test_randomization_changes_what_it_says_and_is_seeded():
    p = load_robot()
    r = Randomization(mass_spread=0.1, stiffness_spread=0.2, motor_inertia_spread=0.1, friction_range=(0.5, 0.9))
    a, b = r.apply(p, np.random.default_rng(1)), r.apply(p, np.random.default_rng(1))
    assert a == b and a != p
    assert abs(a.trunk.mass_kg / p.trunk.mass_kg - 1) <= 0.1
    assert abs(a.actuators.stiffness_Nm_per_rad.knee / 560.0 - 1) <= 0.2
    assert 0.5 <= a.foot.friction <= 0.9
    sim = CRunnerSim(a)   # the plant rebuilds from the new parameters
    assert sim.stiffness[1] == a.actuators.stiffness_Nm_per_rad.knee
    assert not Randomization().enabled and Randomization().apply(p, np.random.default_rng(0)) == p
    with pytest.raises(ValueError, match="mass_spread"):
        Randomization(mass_spread=1.5)


def test_schedule_adds_and_takes_back_only_its_own_force():
    """A force someone else wrote into xfrc_applied (an env user, a wrapper) stays as written."""
    sim = CRunnerSim()
    sched = PushSchedule(sim.trunk_body, [Push(150.0, 0.1, start_s=0.0)])
    sim.data.xfrc_applied[sim.trunk_body, 0] = 20.0
    assert sched.apply(sim.data, 0.05) == 150.0 and sim.data.xfrc_applied[sim.trunk_body, 0] == 170.0
    sim.data.xfrc_applied[sim.trunk_body, 0] += 5.0            # the user changes theirs meanwhile
    assert sched.apply(sim.data, 0.2) == 0.0 and sim.data.xfrc_applied[sim.trunk_body, 0] == 25.0


def test_randomization_rejects_bad_ranges_by_name():
    with pytest.raises(ValueError, match="stiffness_spread"):
        Randomization(stiffness_spread=-0.1)
    with pytest.raises(ValueError, match="friction_range"):
        Randomization(friction_range=(0.9, 0.5))


def test_random_pushes_at_most_max_pushes():
    often = RandomPushes(interval_s=0.5, start_after_s=0.0)
    once = RandomPushes(interval_s=0.5, start_after_s=0.0, max_pushes=1)
    many = often.sample(np.random.default_rng(3), 20.0)
    assert len(many) > 5
    assert once.sample(np.random.default_rng(3), 20.0) == many[:1]      # the same draws, cut after the first


@pytest.mark.parametrize("make, error, message", [
    (lambda: Push.from_impulse(20.0, 0.0, 1.0), ValueError, "push duration_s must be > 0, got 0"),
    (lambda: Push.from_impulse(20.0, -0.1, 1.0), ValueError, "push duration_s must be > 0"),
    (lambda: Push.from_impulse(float("nan"), 0.1, 1.0), ValueError, "push impulse_Ns must be finite"),
    (lambda: Push.from_impulse("20", 0.1, 1.0), TypeError, "push impulse_Ns must be a number"),
    (lambda: Push(10.0, 0.1, -1.0), ValueError, "push start_s must be >= 0"),
    (lambda: RandomPushes(interval_s=0.0), ValueError, "random pushes interval_s must be > 0"),
    (lambda: RandomPushes(duration_s=0.0), ValueError, "random pushes duration_s must be > 0"),
    (lambda: RandomPushes(start_after_s=-1.0), ValueError, "random pushes start_after_s must be >= 0"),
    (lambda: RandomPushes(impulse_min_Ns=30.0), ValueError, "0 <= impulse_min_Ns <= impulse_max_Ns"),
    (lambda: PushSchedule(0, [12.0]), TypeError, "pushes must be crunner_gym.pushes.Push objects"),
    (lambda: PushSchedule(0).add((12.0, 0.1, 1.0)), TypeError, "pushes must be crunner_gym.pushes.Push objects"),
])
def test_pushes_name_a_bad_argument(make, error, message):
    with pytest.raises(error, match=message):
        make()
