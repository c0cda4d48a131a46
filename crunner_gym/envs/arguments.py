"""Checks of the env arguments: each returns the checked value or raises a ``TypeError`` /
``ValueError`` that names the argument and what it allows."""

from __future__ import annotations

import math
import numbers
from typing import Any

TIME_TOL_S = 1e-9           # simulated time accumulates 1 ms ticks: equal within this


def number(name: str, value: Any) -> float:
    """A finite real number (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def positive(name: str, value: Any, unit: str = "") -> float:
    v = number(name, value)
    if not v > 0.0:
        raise ValueError(f"{name} must be > 0{unit} (allowed: (0, inf)), got {v}")
    return v


def nonnegative(name: str, value: Any) -> float:
    v = number(name, value)
    if not v >= 0.0:
        raise ValueError(f"{name} must be >= 0 (allowed: [0, inf)), got {v}")
    return v


def instance(name: str, value: Any, types: tuple, what: str) -> Any:
    """``value`` if None or one of ``types``, else a TypeError saying ``what`` it must be."""
    if value is not None and not isinstance(value, types):
        raise TypeError(f"{name} must be {what} or None, got {type(value).__name__} {value!r}")
    return value


def pixels(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer number of pixels, got {type(value).__name__} {value!r}")
    return int(value)


def whole_ticks(name: str, rate_hz: Any, timestep_s: float) -> int:
    """The physics ticks per period of ``rate_hz`` [Hz]: it must divide the physics rate
    1 / ``timestep_s`` into whole ticks."""
    rate_hz = positive(name, rate_hz, " Hz")
    ticks = round(1.0 / (rate_hz * timestep_s))
    if ticks < 1 or abs(ticks * rate_hz * timestep_s - 1.0) > 1e-9:
        physics_hz = 1.0 / timestep_s
        raise ValueError(f"{name} must be in (0, {physics_hz:.6g}] Hz and divide the physics rate "
                         f"{physics_hz:.6g} Hz into whole ticks (e.g. 10, 20, 25, 50, 100), got {rate_hz}")
    return int(ticks)
