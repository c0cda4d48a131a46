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
    # the swing foot lands ~4 cm further than without (relative to the stance foot)
    assert np.mean(shifted[1:] - plain[1:]) == pytest.approx(0.04, abs=0.015)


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
