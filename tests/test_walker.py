"""Closed-loop walking of the whole model-based system (slow: seconds of simulation each)."""

import dataclasses

import numpy as np
import pytest

from crunner_gym.gait.walker import Walker, load_walking
from crunner_gym.robot.sim import CRunnerSim
from learning.source import PrimitiveSource
from optimization.primitive import PrimitiveLibrary
from optimization.step_planner import StepPlanner, load_planner_config

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def library():
    return PrimitiveLibrary()


def _walk(library, seconds, planner="mpc", speed=0.175, residual=0.0, source=None):
    sim = CRunnerSim()
    cfg = dataclasses.replace(load_walking(), step_planner=planner, target_speed_mps=speed)
    walker = Walker(sim, source or PrimitiveSource(library), cfg,
                    planner=StepPlanner(load_planner_config(), sim.total_mass_kg, sim.params.foot))
    walker.reset()
    walker.set_residual(residual)
    landings, x_at = [], {}
    while sim.time < seconds:
        info = walker.tick()
        sim.step(info.tau_m)
        assert not sim.non_foot_contact(), f"fell at t = {sim.time:.2f} s"
        if info.touchdown:
            landings.append(walker._landed[0] - walker.pattern.anchor_x_m)
        for t in (4.0, seconds - 1e-3):
            if t not in x_at and sim.time >= t:
                x_at[t] = sim.com()[0]
    speed_measured = (x_at[seconds - 1e-3] - x_at[4.0]) / (seconds - 4.0) if 4.0 in x_at else None
    return sim, walker, speed_measured, np.array(landings)


@pytest.mark.parametrize("planner", ["mpc", "heuristic", "none"])
def test_walks_at_the_target_speed(library, planner):
    sim, walker, v, _ = _walk(library, 14.0, planner=planner)
    assert v == pytest.approx(0.175, rel=0.10)
    assert sim.limit_counts.motor_torque == 0
    if planner == "mpc":
        assert len(walker.planner_times_s) >= 15 and walker.planner_failures == 0


def test_landing_residual_moves_the_foot(library):
    _, _, _, plain = _walk(library, 4.0, planner="none")
    _, _, _, shifted = _walk(library, 4.0, planner="none", residual=0.04)
    # the swing foot lands ~4 cm further than without (relative to the stance foot)
    assert np.mean(shifted[1:] - plain[1:]) == pytest.approx(0.04, abs=0.015)


def test_same_start_same_walk(library):
    a, *_ = _walk(library, 2.0)
    b, *_ = _walk(library, 2.0)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)


@pytest.mark.parametrize("kind", ["gp", "nn"])
def test_walks_on_learned_primitives_between_the_library_steps(library, kind):
    from pathlib import Path

    folder = Path(__file__).resolve().parent.parent / "learning" / "data" / kind
    source = PrimitiveSource(library, generator=folder)
    sim, walker, v, _ = _walk(library, 12.0, planner="mpc", speed=0.235, source=source)
    k = walker.pattern.current_k                      # ~0.188 m: between the grid's 0.175 and 0.20
    assert np.min(np.abs(library.step_lengths - k)) > 0.01
    assert v == pytest.approx(0.235, rel=0.10) and sim.limit_counts.motor_torque == 0
