"""The force-distribution QP of eq. (20)-(21) under eq. (6), against quadprog."""

import numpy as np
import pytest
import quadprog

from crunner_gym.control.contact import ContactModel
from crunner_gym.control.wrench_qp import WrenchQP

CONTACT = ContactModel(mu=0.8, cop_min_m=-0.06, cop_max_m=0.18, f_min_N=10.0)
Q_DIAG = (1e-4, 1e-4, 1e-2)
S_DIAG = (1.0, 1.0, 100.0)
EPS = 1e-6


def _qp():
    return WrenchQP(CONTACT, Q_DIAG, S_DIAG, EPS)


def _instance(rng, n):
    """A CoM-wrench map of n feet ~0.8 m below the CoM and a request around the weight."""
    G = np.zeros((3, 3 * n))
    for i in range(n):
        rx, rz = rng.uniform(-0.25, 0.25), rng.uniform(-0.9, -0.7)      # sole point - CoM [m]
        G[:, 3 * i:3 * i + 3] = [[1, 0, 0], [0, 1, 0], [rz, -rx, 1]]
    w = np.array([rng.normal(0, 60), rng.uniform(200, 900), rng.normal(0, 40)])
    W_des = np.tile([0.0, w[1] / n, 0.0], (n, 1)) + rng.normal(0, 5, (n, 3))
    return G, w, W_des


def _quadprog(G, w, W_des, exact):
    """Independent solution: the exact problem (None if infeasible) or the fallback."""
    n = W_des.shape[0]
    Q = np.diag(np.tile(Q_DIAG, n))
    A_in = np.kron(np.eye(n), CONTACT.A)
    b_in = np.tile(CONTACT.b, n)
    if exact:
        C, b, meq = np.vstack([G, -A_in]).T, np.concatenate([w, -b_in]), 3
        H, a = Q, Q @ W_des.ravel()
    else:
        S = np.diag(S_DIAG)
        C, b, meq = -A_in.T, -b_in, 0
        H = G.T @ S @ G + EPS * Q
        a = G.T @ S @ w + EPS * Q @ W_des.ravel()
    try:
        return quadprog.solve_qp(H, a, C, b, meq)[0]
    except ValueError:   # quadprog: "constraints are inconsistent, no solution"
        return None


@pytest.mark.parametrize("n", [1, 2])
def test_matches_quadprog_and_satisfies_eq6(n):
    rng = np.random.default_rng(12 + n)
    qp = _qp()
    n_feasible = n_infeasible = 0
    for _ in range(400):
        G, w, W_des = _instance(rng, n)
        res = qp.solve(G, w, W_des)
        ref = _quadprog(G, w, W_des, exact=True)
        assert res.feasible == (ref is not None)
        if ref is None:
            ref = _quadprog(G, w, W_des, exact=False)
            n_infeasible += 1
        else:
            n_feasible += 1
            np.testing.assert_allclose(res.residual, 0.0, atol=1e-6)
        np.testing.assert_allclose(res.W.ravel(), ref, rtol=1e-6, atol=1e-5)
        assert np.all(np.isfinite(res.W))
        for Wi in res.W:
            assert CONTACT.violation(Wi) <= 1e-7
    assert n_feasible > 50 and n_infeasible > 20      # both branches exercised


def test_infeasible_request_gives_flagged_fallback():
    qp = _qp()
    G = np.array([[1, 0, 0], [0, 1, 0], [-0.8, 0.0, 1]], dtype=float)   # one foot below the CoM
    # a pitch moment only a CoP 0.5 m ahead of the ankle could give, and a pulling foot
    for w in ([0.0, 657.0, -0.5 * 657.0], [0.0, -100.0, 0.0], [900.0, 300.0, 0.0]):
        res = qp.solve(G, np.array(w), np.array([[0.0, 657.0, 0.0]]))
        assert not res.feasible
        assert np.all(np.isfinite(res.W)) and np.all(np.isfinite(res.residual))
        assert CONTACT.satisfied(res.W[0], tol=1e-7)
        assert np.linalg.norm(res.residual) > 1.0
    # the pulling request ends at the minimum normal force, nothing else
    res = qp.solve(G, np.array([0.0, -100.0, 0.0]), np.array([[0.0, 657.0, 0.0]]))
    np.testing.assert_allclose(res.W[0], [0.0, CONTACT.f_min_N, 0.0], atol=1e-4)


def test_warm_workspace_reused_across_sizes():
    """Alternating one and two feet (SSP / DSP) keeps giving the independent solution."""
    rng = np.random.default_rng(3)
    qp = _qp()
    for k in range(60):
        n = 1 + k % 2
        G, w, W_des = _instance(rng, n)
        res = qp.solve(G, w, W_des)
        ref = _quadprog(G, w, W_des, exact=res.feasible)
        np.testing.assert_allclose(res.W.ravel(), ref, rtol=1e-6, atol=1e-5)


@pytest.mark.parametrize("G,w,W_des,msg", [
    (np.eye(3), np.zeros(3), np.zeros((2, 3)), "expected G"),
    (np.eye(3), np.zeros(2), np.zeros((1, 3)), "expected G"),
    (np.zeros((3, 9)), np.zeros(3), np.zeros((3, 3)), "expected G"),
    (np.eye(3), np.array([0.0, np.nan, 0.0]), np.zeros((1, 3)), "finite"),
])
def test_bad_input_raises(G, w, W_des, msg):
    with pytest.raises(ValueError, match=msg):
        _qp().solve(G, w, W_des)


def test_bad_weights_raise():
    with pytest.raises(ValueError, match="positive"):
        WrenchQP(CONTACT, (1e-4, 0.0, 1e-2), S_DIAG, EPS)


def test_requests_far_outside_balance_never_raise():
    """Demands of several body weights (a robot falling) end in a flagged, admissible wrench."""
    qp, rng = _qp(), np.random.default_rng(7)
    for _ in range(300):
        n = int(rng.integers(1, 3))
        G, _, W_des = _instance(rng, n)
        w = rng.normal(0.0, 3000.0, 3)
        res = qp.solve(G, w, W_des)
        assert np.all(np.isfinite(res.W))
        assert all(CONTACT.satisfied(Wi, tol=1e-6) for Wi in res.W)


def test_plainest_admissible_wrench_satisfies_eq6():
    W = _qp().plain_admissible(np.array([[30.0, -50.0, 9.0], [0.0, 400.0, -80.0]]))
    assert all(CONTACT.satisfied(Wi) for Wi in W)
    np.testing.assert_allclose(W[:, 1], [CONTACT.f_min_N, 400.0])


@pytest.mark.parametrize("n", [1, 2])
def test_c_interface_matches_the_daqp_wheel_bit_for_bit(n):
    """DAQP through its C interface (crunner_gym.fast.daqp_c, the kernels' path) against the
    wheel's daqp.Model on one warm-started sequence of 2000 seeded force QPs (in and out of
    eq. (6)'s reach, so the working set changes): x, the multipliers and the exit flag equal."""
    import daqp

    from crunner_gym.fast import daqp_c

    rng = np.random.default_rng(7)
    nc = CONTACT.A.shape[0]
    A_in = np.kron(np.eye(n), CONTACT.A)
    b_in = np.tile(CONTACT.b, n)
    Q = np.diag(np.tile(Q_DIAG, n))
    sense = np.concatenate([np.full(3, 5), np.zeros(n * nc)]).astype(np.int32)
    problems = []
    for _ in range(2):
        A = np.vstack([np.eye(3, 3 * n), A_in])
        bu, bl = np.concatenate([np.zeros(3), b_in]), np.concatenate([np.zeros(3), np.full(n * nc, -1e30)])
        problems.append((A, bu, bl, np.zeros(3 * n)))
    wheel = daqp.Model()
    wheel.setup(Q, *problems[0][3:], *problems[0][:3], sense)
    c = daqp_c.Workspace(Q.copy(), problems[1][3], *problems[1][:3], sense.copy())
    solved = changed = 0
    for k in range(2000):
        G, w, W_des = _instance(rng, n)
        w = w * (1.0 if k % 3 else 3.0)          # every third beyond the contacts: infeasible
        for A, bu, bl, f in problems:
            A[:3], bu[:3], bl[:3], f[:] = G, w, w, -np.tile(Q_DIAG, n) * W_des.ravel()
        A, bu, bl, f = problems[0]
        wheel.update(f=f, A=A, bupper=bu, blower=bl)
        x, _, flag, info = wheel.solve()
        assert c.solve() == flag
        np.testing.assert_array_equal(c.x, x)
        np.testing.assert_array_equal(c.lam, info["lam"])
        solved += flag == 1
        changed += flag != 1 or bool(np.any(info["lam"][3:] != 0.0))     # an inequality in the working set
    assert solved > 100 and changed > 100, (solved, changed)      # the warm start was exercised both ways


def test_pickled_and_copied_qp_continue_bit_for_bit():
    """A WrenchQP pickled or deep-copied mid-sequence (its warm starts not those of fresh
    workspaces: the logged solves are replayed into new C workspaces) gives the original's
    answers on the problems that follow, exactly, for one and two feet, exact and fallback."""
    import copy
    import pickle

    rng = np.random.default_rng(3)
    qp = _qp()
    seq = [(n, *_instance(rng, n)) for n in rng.integers(1, 3, 400)]
    for k, (n, G, w, W_des) in enumerate(seq[:200]):
        qp.solve(G, w * (3.0 if k % 7 == 0 else 1.0), W_des)
    assert any(ws.log for ws in (*qp._exact.values(), *qp._fallback.values()))   # a replay is needed
    twins = (pickle.loads(pickle.dumps(qp)), copy.deepcopy(qp))
    for k, (n, G, w, W_des) in enumerate(seq[200:]):
        w = w * (3.0 if k % 5 == 0 else 1.0)
        res = qp.solve(G, w, W_des)
        for twin in twins:
            other = twin.solve(G, w, W_des)
            np.testing.assert_array_equal(other.W, res.W)
            assert other.feasible == res.feasible


def test_c_workspace_refuses_to_be_copied():
    """A C workspace's struct points into its own buffers: a copy would solve on freed memory."""
    import copy
    import pickle

    from crunner_gym.fast import daqp_c

    ws = daqp_c.Workspace(np.eye(1), np.zeros(1), np.ones((1, 1)), np.ones(1), np.full(1, -1e30),
                          np.zeros(1, dtype=np.int32))
    assert ws.solve() == daqp_c.OPTIMAL and ws.x[0] == 0.0
    for clone in (copy.copy, copy.deepcopy, lambda w: pickle.loads(pickle.dumps(w))):
        with pytest.raises(TypeError, match="cannot be pickled"):
            clone(ws)
