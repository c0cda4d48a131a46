"""Pattern generator: a continuous walking reference from step primitives (paper sec. III-V).

A step primitive is sampled in its own frame: the stance sole point at the
origin, the stance leg first in q, the step starting at lift-off (single
support [0, t_ssp)) and ending with the double support [t_ssp, T). The
generator places each step in the world (x offset of the stance foot),
mirrors the legs when the left foot stands, and sequences steps from the
step tasks k that the planner hands it. A change of step length is a blend
of eq. (14) over the single support of the new step, from the primitive of
the previous length (whose start is the mirrored end of the last step) to
the primitive of the new one, so the reference stays C2.

Where the swing foot actually lands (the planner's proposal, the
swing-foot adjustment of eq. (17), an RL residual, a push) can differ from
the primitive's k, and the floor need not be where the plan assumes it (an
unmodelled step): the next step is anchored at the foot's measured position
(x and height z), and the anchor moves there smoothly with the same blend
weight, so the reference has no jump.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from crunner_gym.gait.blend import BlendWeight, blend
from crunner_gym.primitives.protocol import PrimitiveFor
from crunner_gym.primitives.reference import Reference, mirror

RIGHT, LEFT = 0, 1


class GaitPhase(NamedTuple):
    """Where in the walk an instant lies."""

    stance: int          # RIGHT or LEFT
    phase: float         # time within the step / step duration, [0, 1)
    step_index: int


class PatternGenerator:
    """Sequences step primitives into a world-frame reference; :meth:`sample` per tick."""

    def __init__(self, primitive_for: PrimitiveFor):
        """``primitive_for(k_m)`` returns the StepPrimitive of step length k (library or learned)."""
        self.primitive_for = primitive_for
        self._step = None

    def start(self, t_s: float, k_m: float, stance: int, stance_x_m: float, stance_z_m: float = 0.0) -> None:
        """Begin walking at time ``t_s`` with a step of length ``k_m`` (the previous one too)."""
        self.step_index = 0
        anchor = np.array([stance_x_m, stance_z_m], dtype=float)
        self._begin(t_s, self.primitive_for(k_m), self.primitive_for(k_m), stance, anchor, anchor)
        self._next_k = k_m

    def request(self, k_m: float) -> None:
        """The step task for the next step (the planner's output, at touchdown)."""
        if not np.isfinite(k_m):
            raise ValueError(f"step length must be finite, got {k_m}")
        self._next_k = float(k_m)

    @property
    def current(self):
        """The primitive of the current step (the blend's target)."""
        return self._new

    @property
    def current_k(self) -> float:
        return self._new.step_length_m

    @property
    def anchor_x_m(self) -> float:
        """World x of the current stance sole point as the reference places it."""
        return float(self._anchor_to[0])

    @property
    def anchor_z_m(self) -> float:
        """Height of the current stance sole point as the reference places it."""
        return float(self._anchor_to[1])

    @property
    def next_k(self) -> float:
        return self._next_k

    def _begin(self, t_s, old, new, stance, anchor_from, anchor_to) -> None:
        if old.duration_s != new.duration_s or old.t_ssp_s != new.t_ssp_s:
            raise ValueError("blended primitives must share their timing")
        self._t0, self._old, self._new, self.stance = t_s, old, new, stance
        self._anchor_from, self._anchor_to = anchor_from, anchor_to
        self._beta = BlendWeight(0.0, new.t_ssp_s)

    def advance(self, t_s: float, touchdown_xz_m=None) -> bool:
        """Start the next step if the current one is over at ``t_s``. ``touchdown_xz_m``:
        the measured sole point (x, z) of the foot that becomes the stance foot (default:
        where it was planned). Returns True when a new step began."""
        if t_s < self._t0 + self._new.duration_s - 1e-9:
            return False
        planned = self._anchor_to + [self._new.step_length_m, 0.0]
        landed = planned if touchdown_xz_m is None else np.asarray(touchdown_xz_m, dtype=float)
        if landed.shape != (2,) or not np.all(np.isfinite(landed)):
            raise ValueError(f"touchdown must be a finite (x, z) pair, got {touchdown_xz_m!r}")
        self.step_index += 1
        self._begin(self._t0 + self._new.duration_s, self._new, self.primitive_for(self._next_k),
                    1 - self.stance, planned, landed)
        return True

    def gait(self, t_s: float) -> GaitPhase:
        """Stance leg, phase and step index at ``t_s`` [s]."""
        return GaitPhase(self.stance, self._t_step(t_s) / self._new.duration_s, self.step_index)

    def _t_step(self, t_s: float) -> float:
        return min(max(t_s - self._t0, 0.0), self._new.duration_s)

    def sample(self, t_s: float) -> Reference:
        """The world-frame reference at ``t_s`` [s] (right leg first), with the contact state."""
        t_step = self._t_step(t_s)
        b = self._beta(t_step)
        a, n = self._old.sample(t_step), self._new.sample(t_step)
        torques = n.tau is not None and a.tau is not None
        if self._old is self._new:
            y, dy, ddy, W = n.y.copy(), n.dy.copy(), n.ddy.copy(), n.wrenches.copy()
            dtau, ddtau = (n.dtau, n.ddtau) if torques else (None, None)
        else:
            y, dy, ddy = blend(b, (a.y, a.dy, a.ddy), (n.y, n.dy, n.ddy))
            W = b[0] * a.wrenches + (1.0 - b[0]) * n.wrenches
            dtau = ddtau = None
            if torques:   # the same product rule as y: tau(t) = beta tau_1 + (1 - beta) tau_2
                _, dtau, ddtau = blend(b, (a.tau, a.dtau, a.ddtau), (n.tau, n.dtau, n.ddtau))
        # anchor: from the planned to the measured stance position, with the blend weight
        shift = self._anchor_to - self._anchor_from
        y[:2] += self._anchor_to - b[0] * shift
        dy[:2] -= b[1] * shift
        ddy[:2] -= b[2] * shift
        single = t_step < self._new.t_ssp_s
        balancing = (True, not single)            # [stance, swing]
        if self.stance == LEFT:
            y, dy, ddy, W = mirror(y), mirror(dy), mirror(ddy), mirror(W)
            if dtau is not None:
                dtau, ddtau = mirror(dtau), mirror(ddtau)
            balancing = balancing[::-1]
        return Reference(y, dy, ddy, W, balancing, dtau=dtau, ddtau=ddtau)
