"""What the walking system needs of a step primitive (paper sec. III-IV).

:class:`~crunner_gym.primitives.primitive.Primitive` (a library entry or a learned
generator's prediction) implements it; so can a test's analytic stand-in, which then
drives a whole :class:`~crunner_gym.gait.walker.Walker`.
"""

from __future__ import annotations

from typing import Callable, Protocol

from crunner_gym.primitives.reference import Reference


class StepPrimitive(Protocol):
    """One cyclic step of length ``step_length_m`` [m], lasting ``duration_s`` [s]: single support
    on the stance leg over [0, ``t_ssp_s``), then double support, ending at the next lift-off."""

    step_length_m: float
    t_ssp_s: float
    duration_s: float

    def sample(self, t_s: float) -> Reference:
        """The step at time ``t_s`` in [0, duration_s], in its own frame: the stance sole point
        at the origin, the stance leg first in q and in the wrenches. ``tau`` and ``dtau`` at
        t = 0 preload the springs when a walk starts (None: springs relaxed)."""
        ...


PrimitiveFor = Callable[[float], StepPrimitive]   # step length [m] -> primitive (e.g. a PrimitiveSource)
