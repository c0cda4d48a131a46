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
- :mod:`crunner_gym.fast.tabulate`: a primitive's 1 ms table (Taylor arithmetic per sample);
- :mod:`crunner_gym.fast.loop`: the closed loop's ticks between events in one call (the walker,
  its inner loop and the plant, through the kernels above).

The kernels are module-level functions (picklable by reference) on plain arrays, so every
object that holds their inputs stays picklable. The first call in a fresh checkout compiles
them (a few seconds, :func:`warm_up` reports it); later processes load them from numba's
on-disk cache, kept for one version of this package's sources (:func:`drop_stale_kernels`).
"""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path

SOURCES_STAMP = "kernels.sha256"     # the digest of the sources the cached kernels were compiled from


def drop_stale_kernels(package: Path = Path(__file__).parent) -> bool:
    """Delete numba's cached kernels of ``package`` (``__pycache__/*.nbi``, ``*.nbc``) when its
    sources (``*.py``) changed since they were cached; returns whether it deleted them.

    numba checks only the file that defines a cached function, so a kernel calling one from
    another module (``qp.balance_qp`` calls ``planar.balance``) would keep the callee it was
    compiled with after that module changed (numba's documented cache limitation). The digest of
    every source is kept beside the caches; a read-only install (no stamp can be written) is left
    as it is."""
    cache = package / "__pycache__"
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sorted(package.glob("*.py")))).hexdigest()
    stamp = cache / SOURCES_STAMP
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        cache.mkdir(exist_ok=True)
        for f in [*cache.glob("*.nbi"), *cache.glob("*.nbc")]:
            f.unlink(missing_ok=True)
        tmp = cache / f"{SOURCES_STAMP}.{os.getpid()}.tmp"
        tmp.write_text(digest)
        os.replace(tmp, stamp)
    except OSError:
        return False
    return True


drop_stale_kernels()


def warm_up() -> float:
    """Compile (or load from the cache) every kernel once; returns the seconds it took."""
    t0 = time.perf_counter()
    from crunner_gym.fast import daqp_c, loop, planar, plant, qp, tabulate, tick  # noqa: F401

    daqp_c.warm_up()
    plant.warm_up()
    planar.warm_up()
    qp.warm_up()
    tick.warm_up()
    tabulate.warm_up()
    loop.warm_up()
    return time.perf_counter() - t0
