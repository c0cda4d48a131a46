"""Closed-loop walking of the whole model-based system (slow: seconds of simulation each)."""

import numpy as np
import pytest

from crunner_gym.rollout import Rollout
from crunner_gym.system import WalkingSystem

pytestmark = pytest.mark.slow


def _walk(library, seconds, planner="mpc", speed=0.175, residual=0.0, generator=None):
    system = WalkingSystem(walking={"step_planner": planner, "target_speed_mps": speed}, library=library,
                           generator=generator)
    sim, walker = system.sim, system.walker
    rollout = Rollout.of(system)
    rollout.reset()
    walker.set_residual(residual)
    landings, x_at = [], {}

    def observe(info):
        if info.touchdown:       # the landed sole relative to the stance foot's planned position
            landings.append(sim.foot_pose(1 - info.gait.stance)[0] - walker.pattern.anchor_x_m)
        for t in (4.0, seconds - 1e-3):
            if t not in x_at and sim.time >= t:
                x_at[t] = sim.com()[0]

    rollout.run(until_s=seconds, observers=[observe])
    assert not rollout.fell, f"fell at t = {sim.time:.2f} s"
    speed_measured = (x_at[seconds - 1e-3] - x_at[4.0]) / (seconds - 4.0) if seconds > 4.0 else None
    return system, speed_measured, np.array(landings)


@pytest.mark.parametrize("planner", ["mpc", "heuristic", "none"])
def test_walks_at_the_target_speed(library, planner):
    system, v, _ = _walk(library, 14.0, planner=planner)
    assert v == pytest.approx(0.175, rel=0.10)
    assert system.sim.limit_counts.motor_torque == 0
    if planner == "mpc":
        assert len(system.planner.times_s) >= 15 and system.planner.failures == 0


def test_landing_residual_moves_the_foot(library):
    _, _, plain = _walk(library, 4.0, planner="none")
    _, _, shifted = _walk(library, 4.0, planner="none", residual=0.04)
    # the swing foot lands ~4 cm further than without (relative to the stance foot); each time the
    # double support is held a little (the landed foot's reference ahead of the capture point), so
    # fewer steps fit in the 4 s
    n = min(len(plain), len(shifted))
    assert n >= 4 and np.mean(shifted[1:n] - plain[1:n]) == pytest.approx(0.04, abs=0.015)


def test_same_start_same_walk(library):
    a, *_ = _walk(library, 2.0)
    b, *_ = _walk(library, 2.0)
    np.testing.assert_array_equal(a.sim.data.qpos, b.sim.data.qpos)


@pytest.mark.parametrize("kind", ["gp", "nn"])
def test_walks_on_learned_primitives_between_the_library_steps(library, kind):
    from pathlib import Path

    folder = Path(__file__).resolve().parent.parent / "learning" / "data" / kind
    system, v, _ = _walk(library, 12.0, planner="mpc", speed=0.235, generator=folder)
    k = system.walker.pattern.current_k                      # ~0.188 m: between the grid's 0.175 and 0.20
    assert np.min(np.abs(library.step_lengths - k)) > 0.01
    assert v == pytest.approx(0.235, rel=0.10) and system.sim.limit_counts.motor_torque == 0


def _swing_wrench_after_liftoff(library, fraction):
    """The swing foot's compliance wrench [N, N, N m] 5 ms after the lift-off that follows a push
    tipping the stance foot onto its toe (+20 N s at phase 0.25 of the sixth step), and the
    walker's lift-off error then."""
    from crunner_gym.pushes import Push

    system = WalkingSystem(walking={"liftoff_blend_fraction": fraction}, library=library)
    walker, rollout = system.walker, Rollout.of(system)
    rollout.reset([Push.from_impulse(20.0, 0.1, 4.2)])
    compute, outputs = walker.inner.compute, []

    def recording(*args, **kwargs):
        tau_m, out = compute(*args, **kwargs)
        outputs.append(out.W_int.copy())
        return tau_m, out

    walker.inner.compute = recording
    while system.sim.time < 4.805:      # tick by tick: the Python tick's compute (the compiled loop has its own)
        rollout.tick()
    assert walker.pattern.step_index == 6 and not walker.pattern.gait(system.sim.time).phase > 0.01
    return outputs[-1][1], walker._lift_error


def test_a_swing_that_starts_where_the_foot_is(library):
    """With ``liftoff_blend_fraction`` the swing foot's target starts at its measured pose: the
    tipped foot lifts off far from the primitive's pose, and its compliance no longer yanks it
    (and, by reaction, the trunk) there."""
    plain, none = _swing_wrench_after_liftoff(library, 0.0)
    blended, lifted = _swing_wrench_after_liftoff(library, 0.5)
    assert none is None
    np.testing.assert_array_less([0.1, 0.1, 1.0], np.abs(lifted))   # the tipped foot: ~0.2 m, 0.18 m, 1.4 rad off
    assert abs(plain[0]) > 300.0 and abs(plain[2]) > 100.0          # without: ~430 N, ~140 N m
    np.testing.assert_array_less(np.abs(blended), 0.1 * np.abs(plain))


def test_liftoff_blend_fraction_is_a_share_of_the_single_support():
    from crunner_gym.config import ConfigError, with_overrides
    from crunner_gym.gait.walker import load_walking

    for bad in (-0.1, 1.5):
        with pytest.raises((ConfigError, ValueError), match="liftoff_blend_fraction"):
            with_overrides(load_walking(), {"liftoff_blend_fraction": bad}, "walking")
