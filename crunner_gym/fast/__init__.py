"""Compiled per-tick kernels of the 1 kHz walking system (numba, ``cache=True``).

Everything the walking system runs each millisecond goes through these kernels; there is no
slower twin beside them (the NumPy/Pinocchio formulation they replace lives on only as an
oracle inside ``tests/``):

- :mod:`crunner_gym.fast.planar`: the planar link model (kinematics, CoM, sole Jacobians,
  the inverse dynamics M ddy + C dy) and the balancer glue of eq. (18)-(22) around the QP,
  with the eq. (17) landing shift from the same kinematics pass;
- :mod:`crunner_gym.fast.qp`: the balancer's tick in one call (kinematics, the force QP's data
  built in place, DAQP solved, its answer checked, the torques finished);
- :mod:`crunner_gym.fast.daqp_c`: DAQP through its C interface, callable from the kernels;
- :mod:`crunner_gym.fast.plant`: the drive limits and MuJoCo's step through its C API, one call;
- :mod:`crunner_gym.fast.tick`: pattern sampling on packed primitive tables with the eq. (14)
  blend weight, the SEA cascade of eq. (30)-(31), the drive limits and the fall check;
- :mod:`crunner_gym.fast.tabulate`: a primitive's 1 ms table (Taylor arithmetic per sample).

The kernels are module-level functions (picklable by reference) on plain arrays, so every
object that holds their inputs stays picklable. The first call in a fresh checkout compiles
them (a few seconds, :func:`warm_up` reports it); later processes load them from numba's
on-disk cache.
"""

from __future__ import annotations

import time


def warm_up() -> float:
    """Compile (or load from the cache) every kernel once; returns the seconds it took."""
    t0 = time.perf_counter()
    from crunner_gym.fast import daqp_c, planar, plant, qp, tabulate, tick  # noqa: F401

    daqp_c.warm_up()
    plant.warm_up()
    planar.warm_up()
    qp.warm_up()
    tick.warm_up()
    tabulate.warm_up()
    return time.perf_counter() - t0
