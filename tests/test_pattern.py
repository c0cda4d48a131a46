"""Pattern generator on an analytic test primitive (smooth in t and in k)."""

import numpy as np
import pytest

from crunner_gym.gait.pattern import LEFT, RIGHT, PatternGenerator
from crunner_gym.primitives.reference import Reference, mirror


class AnalyticStep:
    """A smooth cyclic stand-in with the primitive interface: the swing leg runs half a
    period (one step) ahead of the stance leg, so the mirrored end equals the start."""

    t_ssp_s, duration_s = 0.6, 0.8

    def __init__(self, k):
        self.step_length_m = k

    def sample(self, t):
        T, k = self.duration_s, self.step_length_m
        w, ph = np.pi / T, np.arange(3)
        a = np.r_[w * t + ph, w * (t + T) + ph]            # stance leg, swing leg one step ahead
        W2 = 2 * w                                          # base z: one period per step
        y = np.r_[-k / 2 + k * t / T, 0.8 + 0.01 * np.sin(W2 * t), 0.1, k * np.cos(a)]
        dy = np.r_[k / T, 0.01 * W2 * np.cos(W2 * t), 0.0, -k * w * np.sin(a)]
        ddy = np.r_[0.0, -0.01 * W2 ** 2 * np.sin(W2 * t), 0.0, -k * w * w * np.cos(a)]
        W = np.array([[0, 600.0 + k, 0], [0, 50.0 * k, 0]])
        return Reference(y, dy, ddy, W)


def _run(pg, t_end, dt=1e-3, touchdown=None, gait=False):
    """The references (and with ``gait`` the gait phases) every ``dt`` up to ``t_end``."""
    refs, phases, t = [], [], 0.0
    while t < t_end:
        pg.advance(t, touchdown)
        refs.append(pg.sample(t))
        phases.append(pg.gait(t))
        t += dt
    return (refs, phases) if gait else refs


def test_constant_steps_advance_the_anchor_and_alternate_legs():
    pg = PatternGenerator(AnalyticStep)
    pg.start(0.0, 0.2, RIGHT, 0.0)
    refs, phases = _run(pg, 2.4, gait=True)
    assert [g.stance for g in phases[:2400:800]] == [RIGHT, LEFT, RIGHT]
    assert refs[1000].y[0] == pytest.approx(0.2 + AnalyticStep(0.2).sample(0.2).y[0])
    assert refs[100].balancing == (True, False) and refs[700].balancing == (True, True)
    assert refs[900].balancing == (False, True)          # left stance, right swinging
    np.testing.assert_allclose(refs[900].y[3:6], AnalyticStep(0.2).sample(0.1).y[6:9])   # legs mirrored


def test_step_length_change_is_c2_and_lands_on_the_new_primitive():
    pg = PatternGenerator(AnalyticStep)
    pg.start(0.0, 0.1, RIGHT, 0.0)
    pg.request(0.3)
    refs, phases = _run(pg, 1.6, dt=1e-4, gait=True)
    Y = np.array([r.y for r in refs])
    dY = np.array([r.dy for r in refs])
    ddY = np.array([r.ddy for r in refs])
    h = 1e-4
    np.testing.assert_allclose(np.gradient(Y, h, axis=0)[5:-5], dY[5:-5], atol=2e-3)
    np.testing.assert_allclose(np.gradient(dY, h, axis=0)[5:-5], ddY[5:-5], atol=5e-2)
    # no jumps at the step switch (t = 0.8 s), neither in y nor in its derivatives
    i = 8000
    for arr in (Y, dY, ddY):
        assert np.max(np.abs(arr[i] - arr[i - 1])) < 0.01 * max(1.0, np.max(np.abs(arr)))
    # by the end of the blend (t = 0.8 + 0.6 s) it is the new primitive, mirrored, at the new anchor
    r, g = refs[int(1.45 / h)], phases[int(1.45 / h)]
    assert g.step_index == 1 and g.phase * 0.8 > 0.6
    new = AnalyticStep(0.3).sample(g.phase * 0.8)
    np.testing.assert_allclose(r.y, mirror(new.y) + np.r_[0.1, np.zeros(8)], atol=1e-9)


def test_touchdown_offset_moves_the_anchor_smoothly():
    pg = PatternGenerator(AnalyticStep)
    pg.start(0.0, 0.2, RIGHT, 0.0)
    refs = _run(pg, 1.6, touchdown=(0.25, 0.05))   # landed 5 cm further and 5 cm higher than planned
    x = np.array([r.y[0] for r in refs])
    z = np.array([r.y[1] for r in refs])
    assert np.max(np.abs(np.diff(x))) < 2e-3 and np.max(np.abs(np.diff(z))) < 2e-3
    assert x[1500] == pytest.approx(0.25 + AnalyticStep(0.2).sample(0.7).y[0])
    assert z[1500] == pytest.approx(0.05 + AnalyticStep(0.2).sample(0.7).y[1])
    assert pg.anchor_x_m == 0.25 and pg.anchor_z_m == 0.05
    with pytest.raises(ValueError, match="finite"):
        pg.request(np.nan)


def test_a_shorter_anchor_blend_moves_x_sooner_and_stays_c2_while_z_keeps_the_step_blend():
    default, fast = PatternGenerator(AnalyticStep), PatternGenerator(AnalyticStep, anchor_blend_fraction=0.25)
    for pg in (default, fast):
        pg.start(0.0, 0.2, RIGHT, 0.0)
    h = 1e-4
    slow_refs, fast_refs = (_run(pg, 1.6, dt=h, touchdown=(0.25, 0.05)) for pg in (default, fast))
    X, dX, ddX = (np.array([getattr(r, f)[0] for r in fast_refs]) for f in ("y", "dy", "ddy"))
    np.testing.assert_allclose(np.gradient(X, h)[5:-5], dX[5:-5], atol=2e-3)       # derivatives consistent
    np.testing.assert_allclose(np.gradient(dX, h)[5:-5], ddX[5:-5], atol=0.5)
    i = 8000                                                                       # the step switch
    assert abs(X[i] - X[i - 1]) < 1e-3 and abs(dX[i] - dX[i - 1]) < 1e-2
    # the anchor's 5 cm are in x after a quarter of the single support (0.15 s), halfway by default
    at = int((0.8 + 0.15) / h)
    planned = 0.2 + AnalyticStep(0.2).sample(0.15).y[0]
    assert X[at] == pytest.approx(planned + 0.05, abs=1e-9)
    assert slow_refs[at].y[0] - planned < 0.04
    # z is anchored with the step's blend either way
    assert fast_refs[at].y[1] == pytest.approx(slow_refs[at].y[1], abs=1e-12)
    for bad in (0.0, 1.5, -0.1):
        with pytest.raises(ValueError, match="anchor_blend_fraction"):
            PatternGenerator(AnalyticStep, anchor_blend_fraction=bad)


class ProtocolOnly:
    """A library primitive seen through the StepPrimitive protocol alone (no ``evaluate``)."""

    def __init__(self, primitive):
        self._p = primitive
        self.step_length_m, self.t_ssp_s, self.duration_s = primitive.step_length_m, primitive.t_ssp_s, \
            primitive.duration_s

    def sample(self, t_s):
        return self._p.sample(t_s)


@pytest.mark.slow
def test_a_stand_in_with_the_protocol_alone_drives_the_walking_system(library):
    from crunner_gym.primitives.source import PrimitiveSource
    from crunner_gym.rollout import Rollout
    from crunner_gym.system import WalkingSystem

    real = PrimitiveSource(library)
    runs = []
    for source in (real, lambda k: ProtocolOnly(real(k))):
        system = WalkingSystem(source=source)
        rollout = Rollout.of(system)
        rollout.reset()
        rollout.run(until_s=2.0)
        runs.append(system.sim.data.qpos.copy())
    assert not rollout.fell
    # the same walk; not to the bit: a fresh wrapper per request is not the cached primitive, so the
    # pattern generator blends a primitive with itself instead of taking it whole
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-12)
