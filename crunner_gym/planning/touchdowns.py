"""Seeded plausible touchdown states: the MPC planner's input domain, for its benchmark
(``crunner plan-bench``) and its tests.

CoM 2-12 cm behind the landed foot, moving forward at 0.05-0.6 m/s, 0.80-0.90 m high,
the old stance foot 5-30 cm behind, target speed 0-0.35 m/s.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np


def sample_touchdown_states(n: int, seed: int) -> Iterator[dict]:
    """``n`` seeded touchdown states as keyword arguments of
    :meth:`crunner_gym.planning.mpc.FootstepMpc.plan` (positions [m], velocities [m/s])."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        p1 = rng.uniform(-2.0, 5.0)
        yield dict(com_x_m=p1 - rng.uniform(0.02, 0.12), com_vx_mps=rng.uniform(0.05, 0.6),
                   com_z_m=rng.uniform(0.80, 0.90), stance_x_m=p1 - rng.uniform(0.05, 0.3),
                   touchdown_x_m=p1, target_speed_mps=rng.uniform(0.0, 0.35))
