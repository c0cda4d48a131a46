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

Steps of different durations. A primitive of single support
t_ssp,n follows one of t_ssp,a: the old primitive is sampled at a warped time tau(t) of
the new step, so that its single support maps onto the new one's,

    y(t) = beta(t) y_a(tau(t)) + (1 - beta(t)) y_n(t),
    tau(t) = t + (rho - 1) t_ssp,n h(t / t_ssp,n),   rho = t_ssp,a / t_ssp,n,
    h(s) = 10 s^3 - 15 s^4 + 6 s^5   (s clipped to [0, 1]),

with tau(0) = 0, tau'(0) = 1, tau''(0) = 0 (the step begins exactly where and as fast as the
last one ended: y, y-dot, y-ddot continuous, hence C2 as before) and tau(t_ssp,n) = t_ssp,a
(both primitives touch down together, where beta reaches 0); tau' = 1 + (rho - 1) h' > 0
needs rho > 7/15 (h' <= 15/8). The old primitive's derivatives follow the chain rule,
y_a' tau' and y_a'' tau'^2 + y_a' tau'' (:func:`crunner_gym.fast.tabulate.chain_rule`), its
row linear between its 1 ms table rows (:func:`crunner_gym.fast.tabulate.table_row`). Equal
durations give tau = t: the same arithmetic as before.

Where the swing foot actually lands (the planner's proposal, the
swing-foot adjustment of eq. (17), an RL residual, a push) can differ from
the primitive's k, and the floor need not be where the plan assumes it (an
unmodelled step): the next step is anchored at the foot's measured position
(x and height z), and the anchor moves there smoothly, z with the same blend
weight, x with a blend of the same shape over the first ``anchor_blend_fraction``
of the single support (1: the same weight), so the reference has no jump. A shorter
anchor blend hands a landing shift to the reference sooner: the balancer then stops
pulling the CoM back toward the planned foothold.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from crunner_gym.fast.tabulate import chain_rule, table_row
from crunner_gym.fast.tick import P_DDTAU, P_DDY, P_DTAU, P_DY, P_SIZE, P_Y, ROW, pattern_sample, time_warp
from crunner_gym.gait.blend import BlendWeight
from crunner_gym.primitives.protocol import PrimitiveFor
from crunner_gym.primitives.reference import Reference, mirror  # noqa: F401  (mirror: re-exported)

RIGHT, LEFT = 0, 1
RHO_MIN = 7.0 / 15.0        # the warp tau is monotone for single-support ratios above this

_new = object.__new__
_FIELDS = ("y", "dy", "ddy", "wrenches", "balancing", "tau", "dtau", "ddtau", "foot_offset")
if tuple(f.name for f in dataclasses.fields(Reference)) != _FIELDS:
    raise ImportError("crunner_gym.gait.pattern.reference is out of date with Reference's fields")


def reference(y: np.ndarray, dy: np.ndarray, ddy: np.ndarray, wrenches: np.ndarray, balancing: tuple[bool, bool],
              tau: np.ndarray | None = None, dtau: np.ndarray | None = None, ddtau: np.ndarray | None = None,
              foot_offset: np.ndarray | None = None) -> Reference:
    """``Reference(y, dy, ddy, wrenches, balancing, tau, dtau, ddtau, foot_offset)``, made per tick.

    Reference is a frozen dataclass: its generated ``__init__`` sets each field through
    ``object.__setattr__`` (about 5 us per object, twice per tick). This makes the same object
    (same class and fields, equal to the one ``Reference(...)`` makes) by filling its
    ``__dict__`` at once; for the generator's and the walker's own, well-formed arrays only
    (anything from outside goes through ``Reference(...)`` and :meth:`Reference.validate`)."""
    r = _new(Reference)
    r.__dict__.update(y=y, dy=dy, ddy=ddy, wrenches=wrenches, balancing=balancing, tau=tau, dtau=dtau, ddtau=ddtau,
                      foot_offset=np.zeros((2, 3)) if foot_offset is None else foot_offset)
    return r


class GaitPhase(NamedTuple):
    """Where in the walk an instant lies."""

    stance: int          # RIGHT or LEFT
    phase: float         # time within the step / step duration, [0, 1)
    step_index: int


class PatternGenerator:
    """Sequences step primitives into a world-frame reference; :meth:`sample` per tick."""

    def __init__(self, primitive_for: PrimitiveFor, anchor_blend_fraction: float = 1.0):
        """``primitive_for(k_m)`` returns the StepPrimitive of step length k (library or learned);
        ``anchor_blend_fraction`` in (0, 1]: the anchor's x moves from the planned to the measured
        stance position over this fraction of the single support (1: with eq. (14)'s blend)."""
        if not 0.0 < anchor_blend_fraction <= 1.0:
            raise ValueError(f"anchor_blend_fraction must lie in (0, 1], got {anchor_blend_fraction}")
        self.primitive_for = primitive_for
        self.anchor_blend_fraction = float(anchor_blend_fraction)
        self._step = None
        self._b = np.zeros(3)        # the blend weight's buffer

    def start(self, t_s: float, k_m: float, stance: int, stance_x_m: float, stance_z_m: float = 0.0) -> None:
        """Begin walking at time ``t_s`` with a step of length ``k_m`` (the previous one too)."""
        self.step_index = 0
        anchor = np.array([stance_x_m, stance_z_m], dtype=float)
        self._begin(t_s, self.primitive_for(k_m), self.primitive_for(k_m), stance, anchor, anchor)
        self._next_k, self._next_ssp = k_m, None

    def request(self, k_m: float, ssp_s: float | None = None) -> None:
        """The step task for the next step (the planner's output, at touchdown): its length
        ``k_m`` and, for a source over durations, its single support ``ssp_s`` [s] (None: the
        source's nominal one, asked as ``primitive_for(k_m)``)."""
        if not np.isfinite(k_m):
            raise ValueError(f"step length must be finite, got {k_m}")
        if ssp_s is not None and not (np.isfinite(ssp_s) and ssp_s > 0.0):
            raise ValueError(f"single support must be a positive duration, got {ssp_s}")
        self._next_k = float(k_m)
        self._next_ssp = None if ssp_s is None else float(ssp_s)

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

    @property
    def next_ssp_s(self) -> float | None:
        """The single support requested for the next step (None: the nominal one)."""
        return self._next_ssp

    def _begin(self, t_s, old, new, stance, anchor_from, anchor_to) -> None:
        same_timing = old.duration_s == new.duration_s and old.t_ssp_s == new.t_ssp_s
        rho = old.t_ssp_s / new.t_ssp_s
        if not same_timing and not rho > RHO_MIN:
            raise ValueError(f"single supports {old.t_ssp_s} s -> {new.t_ssp_s} s: the ratio {rho:.3f} must "
                             f"exceed {RHO_MIN:.4f} for a monotone time warp")
        self._t0, self._old, self._new, self.stance = t_s, old, new, stance
        self._anchor_from, self._anchor_to = anchor_from, anchor_to
        self._beta = BlendWeight(0.0, new.t_ssp_s)
        self._beta_anchor = self._beta if self.anchor_blend_fraction == 1.0 else \
            BlendWeight(0.0, self.anchor_blend_fraction * new.t_ssp_s)
        self._rho = None if same_timing else rho

    def step_over(self, t_s: float) -> bool:
        """The current step is over at ``t_s``: :meth:`advance` begins the next one."""
        return t_s >= self._t0 + self._new.duration_s - 1e-9

    def advance(self, t_s: float, touchdown_xz_m=None) -> bool:
        """Start the next step if the current one is over at ``t_s``. ``touchdown_xz_m``:
        the measured sole point (x, z) of the foot that becomes the stance foot (default:
        where it was planned). Returns True when a new step began."""
        if not self.step_over(t_s):
            return False
        planned = self._anchor_to + [self._new.step_length_m, 0.0]
        landed = planned if touchdown_xz_m is None else np.asarray(touchdown_xz_m, dtype=float)
        if landed.shape != (2,) or not np.all(np.isfinite(landed)):
            raise ValueError(f"touchdown must be a finite (x, z) pair, got {touchdown_xz_m!r}")
        self.step_index += 1
        nxt = self.primitive_for(self._next_k) if self._next_ssp is None else \
            self.primitive_for(self._next_k, self._next_ssp)
        self._begin(self._t0 + self._new.duration_s, self._new, nxt, 1 - self.stance, planned, landed)
        return True

    def gait(self, t_s: float) -> GaitPhase:
        """Stance leg, phase and step index at ``t_s`` [s]."""
        return GaitPhase(self.stance, self._t_step(t_s) / self._new.duration_s, self.step_index)

    def _t_step(self, t_s: float) -> float:
        return min(max(t_s - self._t0, 0.0), self._new.duration_s)

    def sample(self, t_s: float) -> Reference:
        """The world-frame reference at ``t_s`` [s] (right leg first), with the contact state.

        Blend (eq. (14)), re-anchoring and mirroring run compiled on the primitives' packed
        rows (:func:`crunner_gym.fast.tick.pattern_sample`)."""
        t_step = self._t_step(t_s)
        same = self._old is self._new
        n, n_tau = _row(self._new, t_step)
        if same:
            a, a_tau = n, n_tau
        elif self._rho is None:
            a, a_tau = _row(self._old, t_step)
        else:
            a, a_tau = self._warped_old(t_step)
        torques = n_tau and a_tau
        out = np.empty(P_SIZE)
        W = np.empty((2, 3))
        left = self.stance == LEFT
        pattern_sample(a, n, same, self._beta._spl, self._beta_anchor._spl, t_step, self._b, self._anchor_to,
                       self._anchor_from, left, torques, out, W)
        single = t_step < self._new.t_ssp_s
        balancing = (not single, True) if left else (True, not single)     # [right, left]
        if not torques:
            return reference(out[P_Y:P_Y + 9], out[P_DY:P_DY + 9], out[P_DDY:P_DDY + 9], W, balancing)
        return reference(out[P_Y:P_Y + 9], out[P_DY:P_DY + 9], out[P_DDY:P_DDY + 9], W, balancing,
                         dtau=out[P_DTAU:P_DTAU + 6], ddtau=out[P_DDTAU:P_DDTAU + 6])


    def loop_arguments(self) -> tuple | None:
        """The current step as the compiled loop samples it (:func:`crunner_gym.fast.loop.run`'s
        ``t0`` to ``table_dt``: the step's start [s], the new primitive's table, duration, single
        support and length, the old one's table and duration, one primitive, the warp's ratio (NaN:
        the same timing), left stance, the blend's and the anchor's splines, the anchors), or None
        where a primitive has no 1 ms table (a learned generator's)."""
        new, old = self._new, self._old
        new_table, old_table = getattr(new, "table", None), getattr(old, "table", None)
        if new_table is None or old_table is None or new.TABLE_DT_S != old.TABLE_DT_S:
            return None
        return (self._t0, new_table, new.duration_s, new.t_ssp_s, new.step_length_m, old_table, old.duration_s,
                old is new, np.nan if self._rho is None else self._rho, self.stance == LEFT, self._beta._spl,
                self._beta_anchor._spl, self._anchor_to, self._anchor_from, new.TABLE_DT_S)

    def _warped_old(self, t_step: float) -> tuple[np.ndarray, bool]:
        """The old primitive's row at tau(t_step) with its derivatives in t (module docstring)."""
        old = self._old
        tau, rate, rate_dot = time_warp(t_step, self._new.t_ssp_s, self._rho)
        tau = min(tau, old.duration_s)
        table = getattr(old, "table", None)
        if table is not None:
            row, torques = np.empty(ROW), True
            table_row(table, old.TABLE_DT_S, tau, row)
        else:
            row, torques = _row(old, tau)
        chain_rule(row, rate, rate_dot)
        return row, torques


def _row(prim, t_step: float) -> tuple[np.ndarray, bool]:
    """A primitive's packed row at ``t_step`` and whether it carries torques: a
    :class:`~crunner_gym.primitives.primitive.Primitive`'s table row (linear between its rows off
    the 1 ms grid), or any StepPrimitive's sample packed."""
    row = getattr(prim, "row", None)
    if row is not None:
        return row(t_step, interpolate=True), True
    s = prim.sample(t_step)
    torques = s.tau is not None and s.dtau is not None and s.ddtau is not None
    z = np.zeros(6)
    packed = np.concatenate([s.y, s.dy, s.ddy, np.asarray(s.wrenches, dtype=float).reshape(-1),
                             *((s.tau, s.dtau, s.ddtau) if torques else (z, z, z))]).astype(float)
    return packed, torques
