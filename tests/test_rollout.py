"""The one closed loop: ticking before its reset is a named error; the progress bar ends full."""

import pytest

from crunner_gym.errors import NotResetError
from crunner_gym.rollout import Progress, Rollout
from crunner_gym.system import WalkingSystem


def test_tick_before_reset_is_a_named_error():
    rollout = Rollout.of(WalkingSystem())
    with pytest.raises(NotResetError, match="reset"):
        rollout.run(max_ticks=1)
    with pytest.raises(NotResetError):
        rollout.tick()
    rollout.reset()
    assert rollout.run(max_ticks=3) == 3


def test_progress_ends_at_100_percent_when_the_run_stops_early():
    system = WalkingSystem()
    rollout = Rollout.of(system)
    rollout.reset()
    progress = Progress(system.sim, total_s=10.0, desc="test")
    rollout.run(until_s=0.35, observers=[progress])
    progress.close()
    assert progress.bar.n == pytest.approx(progress.bar.total) and progress.bar.total == pytest.approx(system.sim.time)
