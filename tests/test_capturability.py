"""The N-step capturability bound (Koolen et al. 2012); the benchmark's report of it is
tests/test_benchmark.py's."""

import math

import pytest

from crunner_gym.planning.capturability import (capture_bound, capture_offset_m, region_capture_bound,
                                                region_capture_offset_m)
from crunner_gym.robot.params import GRAVITY_M_S2


def test_capture_offsets_grow_to_the_fixed_point():
    omega, l_max, dt, r = 3.4, 0.4, 0.6, 0.1
    d = [capture_offset_m(n, omega, l_max, dt, r) for n in range(6)]
    assert d[0] == r                                                        # 0-step: the foot itself
    assert d[1] == pytest.approx(r + l_max * math.exp(-omega * dt))         # one step of l_max after dt
    assert all(b > a for a, b in zip(d, d[1:]))
    assert capture_offset_m(math.inf, omega, l_max, dt, r) == pytest.approx(r + l_max / math.expm1(omega * dt))
    assert d[-1] < capture_offset_m(math.inf, omega, l_max, dt, r)
    with pytest.raises(ValueError, match="capturability"):
        capture_offset_m(1, omega, l_max, 0.0, r)


def test_capture_bound_as_impulse():
    m, z = 67.0, 0.85
    omega = math.sqrt(GRAVITY_M_S2 / z)
    b = capture_bound(math.inf, m, z, 0.4, 0.3, 0.6, (-0.06, 0.18), speed_mps=0.0)
    assert b.impulse_forward_Ns == pytest.approx(m * omega * capture_offset_m(math.inf, omega, 0.4, 0.6, 0.18))
    assert b.impulse_backward_Ns == pytest.approx(m * omega * capture_offset_m(math.inf, omega, 0.3, 0.6, 0.06))
    walking = capture_bound(math.inf, m, z, 0.4, 0.3, 0.6, (-0.06, 0.18), speed_mps=0.2)
    # walking forward leaves less room forward and more backward, by m v each
    assert walking.impulse_forward_Ns == pytest.approx(b.impulse_forward_Ns - m * 0.2)
    assert walking.impulse_backward_Ns == pytest.approx(b.impulse_backward_Ns + m * 0.2)
    faster = capture_bound(math.inf, m, z, 0.4, 0.3, 0.4, (-0.06, 0.18))
    assert faster.impulse_forward_Ns > b.impulse_forward_Ns                # shorter steps: more capturable
    with pytest.raises(ValueError, match="cop_range_m"):
        capture_bound(1, m, z, 0.4, 0.3, 0.6, (0.06, 0.18))


def test_the_region_bound_couples_step_length_and_time():
    """Over a region each step picks its duration: one pair is the plain bound, several give at
    least each one's bound (N steps: the best sequence, which may mix them; the limit: the best
    single duration's fixed point), and a region of short-short / long-slow steps stays below
    the plain bound of its longest step at its shortest time."""
    omega, r = 3.5, 0.18
    pairs = [(0.15, 0.6), (0.35, 0.8), (0.40, 0.93)]
    for n in (0, 1, 2, 5, math.inf):
        assert region_capture_offset_m(n, omega, pairs[:1], r) == pytest.approx(capture_offset_m(n, omega, 0.15, 0.6, r))
        each = [capture_offset_m(n, omega, l, T, r) for l, T in pairs]
        assert region_capture_offset_m(n, omega, pairs, r) >= max(each) - 1e-15
        assert region_capture_offset_m(n, omega, pairs, r) < capture_offset_m(n, omega, 0.40, 0.6, r) or n == 0
    inf = region_capture_offset_m(math.inf, omega, pairs, r)
    assert inf == pytest.approx(max(capture_offset_m(math.inf, omega, l, T, r) for l, T in pairs))
    d = [region_capture_offset_m(n, omega, pairs, r) for n in range(8)]
    assert all(b > a for a, b in zip(d, d[1:])) and d[-1] < inf
    m, z = 67.0, 0.81
    one = region_capture_bound(2, m, z, [(0.3, 0.7)], [(0.2, 0.7)], (-0.06, 0.18), speed_mps=0.175)
    assert one == capture_bound(2, m, z, 0.3, 0.2, 0.7, (-0.06, 0.18), speed_mps=0.175)
    with pytest.raises(ValueError, match="at least one"):
        region_capture_offset_m(1, omega, [], r)
    with pytest.raises(ValueError, match="capturability"):
        region_capture_offset_m(1, omega, [(0.1, -0.5)], r)
