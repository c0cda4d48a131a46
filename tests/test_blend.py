import numpy as np
import pytest

from crunner_gym.gait.blend import BlendWeight, blend


def test_beta_runs_from_one_to_zero_and_is_c2():
    beta = BlendWeight(0.1, 0.5)
    ts = np.linspace(0.0, 0.6, 6001)
    vals = np.array([beta(t) for t in ts])
    assert vals[0, 0] == 1.0 and vals[-1, 0] == 0.0
    assert np.all(np.diff(vals[:, 0]) <= 1e-12)                      # monotone
    h = ts[1] - ts[0]
    # derivatives agree with finite differences, and beta, beta', beta'' have no jumps
    np.testing.assert_allclose(np.gradient(vals[:, 0], h)[5:-5], vals[5:-5, 1], atol=2e-3 * np.max(np.abs(vals[:, 1])))
    np.testing.assert_allclose(np.gradient(vals[:, 1], h)[5:-5], vals[5:-5, 2], atol=2e-2 * np.max(np.abs(vals[:, 2])))
    for t in (0.1, 0.3, 0.5):   # ends and the inner knot: left and right limits agree
        np.testing.assert_allclose(beta(t - 1e-9), beta(t + 1e-9), atol=1e-5)
    with pytest.raises(ValueError, match="t_end_s > t_start_s"):
        BlendWeight(0.5, 0.5)


def test_blended_trajectory_is_c2_and_its_derivatives_are_exact():
    beta = BlendWeight(0.1, 0.5)
    f1 = lambda t: (np.array([np.sin(3 * t), t ** 2]), np.array([3 * np.cos(3 * t), 2 * t]),  # noqa: E731
                    np.array([-9 * np.sin(3 * t), 2.0]))
    f2 = lambda t: (np.array([0.5 + t, np.cos(t)]), np.array([1.0, -np.sin(t)]),  # noqa: E731
                    np.array([0.0, -np.cos(t)]))
    ts = np.linspace(0.0, 0.6, 6001)
    h = ts[1] - ts[0]
    Y = np.array([blend(beta(t), f1(t), f2(t)) for t in ts])   # (n, 3, 2)
    np.testing.assert_allclose(np.gradient(Y[:, 0], h, axis=0)[2:-2], Y[2:-2, 1], atol=1e-3)
    np.testing.assert_allclose(np.gradient(Y[:, 1], h, axis=0)[2:-2], Y[2:-2, 2], atol=2e-2)
    # no jump in y, y-dot, y-ddot at the blend's ends or at its spline knots
    for t in np.linspace(0.1, 0.5, 3):
        left, right = (np.array(blend(beta(s), f1(s), f2(s))) for s in (t - 1e-9, t + 1e-9))
        np.testing.assert_allclose(left, right, atol=1e-5)
    np.testing.assert_allclose(Y[0], np.array(f1(0.0)))
    np.testing.assert_allclose(Y[-1], np.array(f2(0.6)))
