"""Horizontal pushes on the trunk, applied through MuJoCo's ``xfrc_applied``.

A push is a constant horizontal force on the trunk's centre of mass for a
duration, starting at a given time or at a given gait phase of a given step.
Its impulse is force x duration [N s]; positive pushes point forward (+x).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _number(name: str, value) -> float:
    """``value`` as a finite float, else ValueError (TypeError for a non-number) naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {value!r}")
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return float(value)


def _positive(name: str, value) -> float:
    """``value`` as a finite float > 0, else ValueError naming ``name``."""
    if not _number(name, value) > 0.0:
        raise ValueError(f"{name} must be > 0, got {value}")
    return float(value)


@dataclass(frozen=True)
class Push:
    force_N: float            # horizontal, + forward
    duration_s: float
    start_s: float            # simulated time the push begins

    def __post_init__(self) -> None:
        _number("push force_N", self.force_N)
        _positive("push duration_s", self.duration_s)
        if not _number("push start_s", self.start_s) >= 0.0:
            raise ValueError(f"push start_s must be >= 0, got {self.start_s}")

    @classmethod
    def from_impulse(cls, impulse_Ns: float, duration_s: float, start_s: float) -> "Push":
        """The push of ``impulse_Ns`` [N s] spread evenly over ``duration_s`` (> 0) [s] from ``start_s`` [s]."""
        return cls(_number("push impulse_Ns", impulse_Ns) / _positive("push duration_s", duration_s),
                   duration_s, start_s)

    @property
    def impulse_Ns(self) -> float:
        return self.force_N * self.duration_s

    def force_at(self, t_s: float) -> float:
        return self.force_N if self.start_s <= t_s < self.start_s + self.duration_s else 0.0


@dataclass(frozen=True)
class RandomPushes:
    """Random pushes: one every ``interval_s`` on average (exponential gaps, the first one
    ``start_after_s`` + a gap into the episode), impulse uniform in +-[impulse_min_Ns,
    impulse_max_Ns], fixed duration; at most ``max_pushes`` per episode (None: no limit)."""

    interval_s: float = 3.0
    impulse_min_Ns: float = 5.0
    impulse_max_Ns: float = 20.0
    duration_s: float = 0.1
    start_after_s: float = 2.0
    max_pushes: int | None = None

    def __post_init__(self) -> None:
        _positive("random pushes interval_s", self.interval_s)
        _positive("random pushes duration_s", self.duration_s)
        if not _number("random pushes start_after_s", self.start_after_s) >= 0.0:
            raise ValueError(f"random pushes start_after_s must be >= 0, got {self.start_after_s}")
        if not 0.0 <= _number("random pushes impulse_min_Ns", self.impulse_min_Ns) <= _number(
                "random pushes impulse_max_Ns", self.impulse_max_Ns):
            raise ValueError(f"random pushes need 0 <= impulse_min_Ns <= impulse_max_Ns, got {self.impulse_min_Ns} "
                             f"and {self.impulse_max_Ns}")
        if self.max_pushes is not None and (isinstance(self.max_pushes, bool) or not isinstance(self.max_pushes, int)
                                            or self.max_pushes < 1):
            raise ValueError(f"random pushes need max_pushes None or an integer >= 1, got {self.max_pushes!r}")

    def sample(self, rng: np.random.Generator, horizon_s: float) -> list[Push]:
        pushes, t = [], self.start_after_s
        while True:
            t += rng.exponential(self.interval_s)
            if t >= horizon_s or len(pushes) == self.max_pushes:
                return pushes
            impulse = rng.uniform(self.impulse_min_Ns, self.impulse_max_Ns) * rng.choice((-1.0, 1.0))
            pushes.append(Push.from_impulse(impulse, self.duration_s, t))
            t += self.duration_s


def _pushes(pushes) -> list[Push]:
    """``pushes`` as a list, TypeError unless each is a :class:`Push`."""
    pushes = list(pushes)
    wrong = [p for p in pushes if not isinstance(p, Push)]
    if wrong:
        raise TypeError(f"pushes must be crunner_gym.pushes.Push objects, got {wrong[0]!r}")
    return pushes


class PushSchedule:
    """The pushes of one episode on one body, through ``xfrc_applied``.

    It adds its own force to what is there and takes back only what it added, so a force
    that someone else writes into ``data.xfrc_applied`` (a user of the env, a wrapper) acts
    as they wrote it."""

    def __init__(self, body_id: int, pushes: list[Push] | tuple[Push, ...] = ()):
        self.body_id = body_id
        self.pushes = sorted(_pushes(pushes), key=lambda p: p.start_s)
        self.applied_N = 0.0      # the force this schedule has in xfrc_applied now [N]

    def add(self, push: Push) -> None:
        self.pushes = sorted([*self.pushes, *_pushes([push])], key=lambda p: p.start_s)

    def force_at(self, t_s: float) -> float:
        return float(sum(p.force_at(t_s) for p in self.pushes))

    def apply(self, data, t_s: float) -> float:
        """Make this schedule's share of the body's horizontal force the push at ``t_s`` [s];
        returns it [N]."""
        f = self.force_at(t_s)
        if f != self.applied_N:
            data.xfrc_applied[self.body_id, 0] += f - self.applied_N
            self.applied_N = f
        return f

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """The pushes as the compiled loop applies them (:func:`crunner_gym.fast.loop.run`'s
        ``push_start`` to ``push_body``): start [s], duration [s], force [N], in this order, and
        the body."""
        return (np.array([p.start_s for p in self.pushes], dtype=float),
                np.array([p.duration_s for p in self.pushes], dtype=float),
                np.array([p.force_N for p in self.pushes], dtype=float), self.body_id)
