"""The N-step capturability bound of the linear inverted pendulum (Koolen et al. 2012,
"Capturability-based analysis and control of legged locomotion, Part 1", sec. IV-V), as a
push impulse: the physical limit beside ``crunner push-eval``'s figures.

Model: a point mass at constant height z_0 (omega = sqrt(g / z_0)), the CoP anywhere in the
stance foot (up to r ahead of / behind the ankle), instantaneous steps of at most l_max taken
no sooner than dt_s apart. The instantaneous capture point xi = x + x-dot / omega obeys
xi-dot = omega (xi - r_CoP). With its offset d from the stance ankle and the CoP at the foot's
edge r (the best it can do against the push), one step time later d' = r + (d - r) e^(omega dt_s),
and a step of l_max takes l_max off; so the largest N-step capturable offset is

    d_0 = r,    d_N = r + (d_N-1 + l_max - r) e^(-omega dt_s)

(the N-step capture regions of the LIPM with a finite foot, Koolen et al. sec. V), increasing
with N to the fixed point d_inf = r + l_max / (e^(omega dt_s) - 1). A push of
impulse J [N s] on the mass m moves xi by J / (m omega); walking at v with the CoM above the
ankle, xi starts v / omega ahead, so the largest recoverable impulses are

    J_forward = m omega (d_N,forward - v / omega),   J_backward = m omega (d_N,backward + v / omega),

forward with the toe (r = toe length) and the longest forward step, backward with the heel and the
longest backward step (|k_lo|). An upper bound for this robot: it ignores the swing time left at
the push, the double support, the motors' limits and the trunk's angular momentum.

The bound over the primitives' region (:func:`region_capture_bound`): the longest step l(T) and
the step time T coupled as the library has them (its frontier: 0.15 m at T = 0.6 s, 0.40 m at
0.93 s), each step of any of them. With e = d - r the recursion is e_N = max_T e^(-omega T)
(e_N-1 + l(T)), e_0 = 0 (a dynamic program over the durations of each step), and its limit the
largest of the single durations' fixed points, r + max_T l(T) / (e^(omega T) - 1) (the fixed point
of a maximum of increasing affine contractions is the maximum of their fixed points). Still an
upper bound, and a tighter one: the shortest step time and the longest step no longer meet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from crunner_gym.robot.params import GRAVITY_M_S2


@dataclass(frozen=True)
class CaptureBound:
    """Largest N-step capturable capture-point offsets [m] and impulses [N s], per direction."""

    n_steps: int
    offset_forward_m: float
    offset_backward_m: float
    impulse_forward_Ns: float
    impulse_backward_Ns: float


def _check(n_steps, omega_1ps: float, step_max_m: float, step_time_s: float, cop_m: float) -> None:
    if not (n_steps >= 0 and omega_1ps > 0 and step_max_m >= 0 and step_time_s > 0 and cop_m >= 0):
        raise ValueError(f"capturability needs n_steps >= 0, omega > 0, step_max_m >= 0, step_time_s > 0, "
                         f"cop_m >= 0; got {n_steps}, {omega_1ps}, {step_max_m}, {step_time_s}, {cop_m}")


def capture_offset_m(n_steps: int, omega_1ps: float, step_max_m: float, step_time_s: float, cop_m: float) -> float:
    """d_N of the module docstring [m] (``n_steps`` an integer >= 0, or math.inf: the limit)."""
    _check(n_steps, omega_1ps, step_max_m, step_time_s, cop_m)
    decay = math.exp(-omega_1ps * step_time_s)
    if math.isinf(n_steps):
        return cop_m + step_max_m * decay / (1.0 - decay)      # the recursion's fixed point
    d = cop_m
    for _ in range(int(n_steps)):
        d = cop_m + (d + step_max_m - cop_m) * decay
    return d


def capture_bound(n_steps, mass_kg: float, com_height_m: float, step_forward_max_m: float,
                  step_backward_max_m: float, step_time_s: float, cop_range_m: tuple[float, float],
                  speed_mps: float = 0.0) -> CaptureBound:
    """The bound of the module docstring: ``cop_range_m`` = (heel, toe) relative to the ankle
    (heel <= 0 <= toe, as :attr:`crunner_gym.robot.params.Foot.cop_range_m`), step lengths as
    magnitudes [m], ``step_time_s`` the shortest time between touchdowns, ``speed_mps`` the
    walking speed at the push."""
    return region_capture_bound(n_steps, mass_kg, com_height_m, [(step_forward_max_m, step_time_s)],
                                [(step_backward_max_m, step_time_s)], cop_range_m, speed_mps)


def region_capture_offset_m(n_steps, omega_1ps: float, steps: list[tuple[float, float]], cop_m: float) -> float:
    """d_N over a region (module docstring): ``steps`` the (longest step [m], step time [s]) pairs
    a step may take; ``n_steps`` an integer >= 0 or math.inf."""
    if not steps:
        raise ValueError("region_capture_offset_m needs at least one (step_max_m, step_time_s) pair")
    if math.isinf(n_steps):
        return max(capture_offset_m(math.inf, omega_1ps, l, T, cop_m) for l, T in steps)
    for l, T in steps:
        _check(n_steps, omega_1ps, l, T, cop_m)
    e = 0.0
    for _ in range(int(n_steps)):
        e = max(math.exp(-omega_1ps * T) * (e + l) for l, T in steps)
    return cop_m + e


def region_capture_bound(n_steps, mass_kg: float, com_height_m: float, forward: list[tuple[float, float]],
                         backward: list[tuple[float, float]], cop_range_m: tuple[float, float],
                         speed_mps: float = 0.0) -> CaptureBound:
    """The bound over the primitives' region: ``forward`` / ``backward`` the (longest step [m], as
    a magnitude, step time [s]) pairs per duration; the rest as :func:`capture_bound`."""
    if not (mass_kg > 0 and com_height_m > 0):
        raise ValueError(f"mass_kg and com_height_m must be > 0, got {mass_kg}, {com_height_m}")
    heel, toe = cop_range_m
    if not heel <= 0.0 <= toe:
        raise ValueError(f"cop_range_m must be (heel <= 0, toe >= 0), got {cop_range_m}")
    omega = math.sqrt(GRAVITY_M_S2 / com_height_m)
    fwd = region_capture_offset_m(n_steps, omega, forward, toe)
    bwd = region_capture_offset_m(n_steps, omega, backward, -heel)
    xi0 = speed_mps / omega
    return CaptureBound(n_steps if math.isinf(n_steps) else int(n_steps), fwd, bwd,
                        max(mass_kg * omega * (fwd - xi0), 0.0), max(mass_kg * omega * (bwd + xi0), 0.0))
