"""Force distribution of the balancer: the QP of eq. (20)-(21) subject to eq. (6).

The balancing feet's wrenches W = [W_1; ...; W_n] (floor on foot, each
[f_x, f_z, tau_y] at its sole point, see :mod:`crunner_gym.control.contact`)
must produce a desired wrench w about the CoM, eq. (21):

    G W = w,     G = [J_bal,u,1^T ... J_bal,u,n^T]   (3 x 3n)

and, among those, be closest to the planned wrenches W^d, eq. (20):

    min (W - W^d)^T Q (W - W^d)   s.t.   G W = w,   A_i W_i <= b_i   (eq. (6)).

When no W satisfies both (the balancer asks for more than the contacts can
give), the defined fallback is the admissible W whose resulting wrench is
closest to w in the task-weighted norm,

    min (G W - w)^T S (G W - w) + eps (W - W^d)^T Q (W - W^d)   s.t.   A_i W_i <= b_i,

and the result says ``feasible = False``. The fallback always satisfies eq.
(6): should DAQP fail on it (far outside balance its Hessian is ill-conditioned),
a cold solve with a regularized Hessian follows, and last the plainest
admissible wrench (planned normal force, CoP mid-foot, no friction).

Solved with DAQP through persistent workspaces (one pair per number of
balancing feet), so that each tick updates the data in place and the active
set of the last solve warm-starts the next; through DAQP's C interface
(:mod:`crunner_gym.fast.daqp_c`: the same C calls as the ``daqp`` wheel's ``Model``, so
the same bits), which the balancer's kernel calls directly
(:func:`crunner_gym.fast.qp.balance_qp`). The exact problem's Hessian Q never changes: its
workspace keeps the factor of its setup (an update without H; the same bits as one that passes
Q again).

Pickling and copying. A DAQP workspace cannot be pickled, and its warm start
(the working set, in the order its constraints entered) cannot be read out; yet
the next solve's last bits depend on it. So each workspace keeps the problems it
solved since its state was last that of a fresh one (a solve that ended with no
inequality active: only the equality rows, which every update re-activates in
index order), and an unpickled or copied :class:`WrenchQP` sets up fresh
workspaces and solves those problems again: it continues bit for bit as the
original. The log stays short (tens to hundreds of solves while walking; the
fallback's grows with the ticks that needed it) and costs nothing numerically.
"""

from __future__ import annotations

from typing import NamedTuple

import daqp
import numpy as np

from crunner_gym.control.contact import ContactModel
from crunner_gym.fast import daqp_c
from crunner_gym.fast import qp as kernels

_EQ, _INEQ = 5, 0           # DAQP constraint senses
_DAQP_OPTIMAL = 1           # exit flag of a solved problem (no soft constraints are used)


class WrenchQPResult(NamedTuple):
    W: np.ndarray          # (n, 3) foot wrenches [N, N, N m], each satisfying eq. (6)
    feasible: bool         # False: eq. (21) could not be met with eq. (6); W is the fallback
    residual: np.ndarray   # (3,) G W - w [N, N, N m]; ~0 when feasible


class WrenchQPError(RuntimeError):
    """DAQP could not even set up the problem (raised at construction, never per tick)."""


_IMMUTABLE = 4              # DAQP sense bit of a constraint that never leaves the working set


class _Workspace:
    """A DAQP problem set up once for a fixed problem size, through DAQP's C interface
    (:class:`crunner_gym.fast.daqp_c.Workspace`, ``c``), on the owner's arrays.

    ``log`` holds what the owner built the problems from (flattened) since the model's state
    was last that of a freshly set-up one (``fresh``: the last solve ended with no inequality
    active); the owner appends to it and replays it into a fresh workspace to copy this one
    exactly (see the module docstring)."""

    def __init__(self, H: np.ndarray, f: np.ndarray, A: np.ndarray, bu: np.ndarray,
                 bl: np.ndarray, sense: np.ndarray):
        try:
            self.c = daqp_c.Workspace(H, f, A, bu, bl, sense)
        except daqp_c.SetupError as exc:
            raise WrenchQPError(str(exc)) from None
        mutable = (np.asarray(sense) & _IMMUTABLE) == 0
        k = int(np.argmax(mutable)) if mutable.any() else len(mutable)
        if not mutable[k:].all():
            raise WrenchQPError("the inequality rows must follow the equality rows")
        self.first_mutable = k          # the inequality rows: k on
        self.fresh = True
        self.log: list[np.ndarray] = []

    def solve(self, mask: int = daqp_c.UPDATE_DATA) -> tuple[np.ndarray, int]:
        """Solve again after the owner changed the data in place (``mask``: which,
        :mod:`crunner_gym.fast.daqp_c`); the solution (a copy) and DAQP's exit flag."""
        flag = self.c.solve(mask)
        self.settle(flag == _DAQP_OPTIMAL and kernels.none_active(self.c.lam, self.first_mutable))
        return self.c.x.copy(), flag

    def settle(self, fresh: bool) -> None:
        """Record whether the last solve left the workspace as a fresh one's (its log cleared)."""
        self.fresh = bool(fresh)
        if self.fresh:
            self.log.clear()


class WrenchQP:
    """Eq. (20)-(21) with eq. (6), for one or two balancing feet.

    ``contact`` is the control level's contact model (full foot, ``f_min``);
    ``q_diag`` the diagonal of Q per foot [1/N^2, 1/N^2, 1/(N m)^2];
    ``task_weights`` the diagonal of S of the fallback, ``eps`` its
    regularization weight.
    """

    def __init__(self, contact: ContactModel, q_diag: tuple[float, float, float],
                 task_weights: tuple[float, float, float], eps: float):
        if min(q_diag) <= 0.0 or min(task_weights) <= 0.0 or eps <= 0.0:
            raise ValueError("q_diag, task_weights and eps must be positive")
        self.contact = contact
        self._q = np.asarray(q_diag, dtype=float)
        self._s = np.diag(np.asarray(task_weights, dtype=float))
        self._eps = float(eps)
        self._A1, self._b1 = contact.A, contact.b
        self._exact: dict[int, _Workspace] = {}
        self._fallback: dict[int, _Workspace] = {}
        self._data: dict[int, dict[str, np.ndarray]] = {}

    def _buffers(self, n: int) -> dict[str, np.ndarray]:
        """Preallocated problem data for ``n`` feet (built once per n)."""
        if n not in self._data:
            nc = self._A1.shape[0]
            Ain = np.zeros((n * nc, 3 * n))
            for i in range(n):
                Ain[i * nc:(i + 1) * nc, 3 * i:3 * i + 3] = self._A1
            bin_ = np.tile(self._b1, n)
            Q = np.diag(np.tile(self._q, n))
            self._data[n] = {
                "Q": Q, "q": np.tile(self._q, n), "f": np.zeros(3 * n), "Ain": Ain, "bin": bin_,
                "A": np.vstack([np.zeros((3, 3 * n)), Ain]),            # [G; A_ineq]
                "bu": np.concatenate([np.zeros(3), bin_]),
                "bl": np.concatenate([np.zeros(3), np.full(n * nc, -1e30)]),
                "H_fb": np.zeros((3 * n, 3 * n)), "f_fb": np.zeros(3 * n),
                "bl_fb": np.full(n * nc, -1e30),
                "wd": np.zeros(3 * n),
            }
            d = self._data[n]
            sense = np.concatenate([np.full(3, _EQ), np.full(n * nc, _INEQ)]).astype(np.int32)
            d["A"][:3, :3] = np.eye(3)      # placeholder G for the setup; solve() updates it
            self._exact[n] = _Workspace(Q, d["f"], d["A"], d["bu"], d["bl"], sense)
            fallback = self._fallback[n] = _Workspace(Q, np.zeros(3 * n), Ain, bin_, d["bl_fb"],
                                                      np.full(n * nc, _INEQ, dtype=np.int32))
            fallback.c.point_at(H=d["H_fb"], f=d["f_fb"])      # set up on Q, solved on its own Hessian
        return self._data[n]

    def solve(self, G: np.ndarray, w: np.ndarray, W_des: np.ndarray) -> WrenchQPResult:
        """Foot wrenches for the CoM wrench ``w`` (3,) through ``G`` (3, 3n), closest to
        ``W_des`` (n, 3). Never returns NaN: infeasible requests give the fallback."""
        G = np.asarray(G, dtype=float)
        w = np.asarray(w, dtype=float)
        W_des = np.asarray(W_des, dtype=float)
        n = W_des.shape[0] if W_des.ndim == 2 else -1
        if W_des.shape != (n, 3) or n not in (1, 2) or G.shape != (3, 3 * n) or w.shape != (3,):
            raise ValueError(f"expected G (3, 3n), w (3,), W_des (n, 3) with n in (1, 2); "
                             f"got {G.shape}, {w.shape}, {W_des.shape}")
        return self.solve_checked(n, G, w, W_des)

    def solve_checked(self, n: int, G: np.ndarray, w: np.ndarray, W_des: np.ndarray) -> WrenchQPResult:
        """:meth:`solve` for ``n`` feet on float arrays of the right shapes (the balancer's),
        without the argument checks (non-finite data are still a ValueError)."""
        d = self.buffers(n)
        wd = W_des.reshape(-1)
        if not kernels.exact_data(G, w, wd, d["q"], d["A"], d["bu"], d["bl"], d["f"]):
            raise ValueError("wrench QP data must be finite")
        return self.solve_built(n, G, w, wd)

    def buffers(self, n: int) -> dict[str, np.ndarray]:
        """The problem data for ``n`` feet that :meth:`solve_built` solves: ``q`` (the diagonal of
        Q), ``A`` ([G; A_ineq]), ``bu``, ``bl``, ``f`` as :func:`crunner_gym.fast.qp.exact_data`
        builds them, and ``wd`` (3 n,), a buffer for the planned wrenches."""
        d = self._data.get(n)
        return self._buffers(n) if d is None else d

    def solve_built(self, n: int, G: np.ndarray, w: np.ndarray, wd: np.ndarray) -> WrenchQPResult:
        """:meth:`solve_checked` on the data already built into :meth:`buffers` from ``G``, ``w``
        and the planned wrenches ``wd`` (3 n,) (e.g. by :func:`crunner_gym.fast.qp.exact_data`)."""
        ws = self._exact[n]
        flag = ws.c.solve()
        r = np.empty(3)
        solved = flag == _DAQP_OPTIMAL
        fresh = solved and kernels.none_active(ws.c.lam, ws.first_mutable)
        feasible = kernels.residual(G, ws.c.x, w, r) and solved
        res = self.settle(n, fresh, feasible, G, w, wd, r)
        return WrenchQPResult(ws.c.x.reshape(n, 3).copy(), True, r) if res is None else res

    def exact_workspace(self, n: int) -> tuple[daqp_c.Workspace, int]:
        """The C workspace of the exact problem for ``n`` feet, on :meth:`buffers`' data, and the
        index of its first inequality row (for a kernel that solves it,
        :func:`crunner_gym.fast.qp.balance_qp`; then :meth:`settle`)."""
        self.buffers(n)
        ws = self._exact[n]
        return ws.c, ws.first_mutable

    def settle(self, n: int, fresh: bool, feasible: bool, G: np.ndarray, w: np.ndarray, wd: np.ndarray,
               r: np.ndarray) -> WrenchQPResult | None:
        """After the exact problem was solved in :meth:`exact_workspace` (``fresh``: no
        inequality active; ``feasible``: solved, finite x, ``r`` = G x - w): its warm-start log,
        and where it was not feasible the fallback (``r`` rewritten for it), returned; None for
        a feasible solve (its x is the workspace's)."""
        ws = self._exact[n]
        ws.settle(fresh)
        inputs = None if fresh else self._log(ws, None, G, w, wd)
        if feasible:
            return None
        d = self._data[n]
        x, flag, f_fb = self._solve_fallback(n, d, G, w, wd)
        if not self._fallback[n].fresh:
            self._log(self._fallback[n], inputs, G, w, wd)
        if flag != _DAQP_OPTIMAL or not np.isfinite(x).all():
            # far outside balance the fallback's Hessian is ill-conditioned (G^T S G is rank 3 of
            # 3n, eps small) and the warm-started solve can report infeasibility: a cold solve
            # with a well-conditioned Hessian, and if even that fails, the plainest admissible
            # wrench (the planned normal force at the middle of the CoP range, no friction)
            H = d["H_fb"] + 1e-3 * np.trace(d["H_fb"]) / (3 * n) * np.eye(3 * n)
            x, _, flag, _ = daqp.solve(H, f_fb, d["Ain"], d["bin"], d["bl_fb"],
                                       np.full(len(d["bin"]), _INEQ, dtype=np.int32))
            if flag != _DAQP_OPTIMAL or not np.isfinite(x).all():
                x = self.plain_admissible(wd.reshape(n, 3)).reshape(-1)
        kernels.residual(G, x, w, r)
        return WrenchQPResult(x.reshape(n, 3), False, r)

    def extend_log(self, n: int, cleared: bool, rows: np.ndarray, fresh: bool) -> None:
        """The exact problem's warm-start log for ``n`` feet after solves that :meth:`settle` did
        not see (the compiled loop's, all feasible): cleared where one of them was fresh, then
        ``rows`` (what the non-fresh ones since were built from, as :meth:`settle` logs it)
        appended; ``fresh``: the last solve's."""
        ws = self._exact[n]
        if cleared:
            ws.log.clear()
        ws.log.extend(row.copy() for row in rows)
        ws.fresh = fresh

    @staticmethod
    def _log(ws: _Workspace, inputs: np.ndarray | None, G: np.ndarray, w: np.ndarray, wd: np.ndarray) -> np.ndarray:
        """Append what this solve was built from to ``ws``'s log (packed once per solve)."""
        if inputs is None:
            inputs = np.concatenate([G.ravel(), w, wd])
        ws.log.append(inputs)
        return inputs

    def _solve_exact(self, n: int, d: dict, G: np.ndarray, w: np.ndarray,
                     wd: np.ndarray) -> tuple[np.ndarray, int]:
        """Eq. (20)-(21) with eq. (6) in the warm-started workspace for ``n`` feet."""
        kernels.exact_data(G, w, wd, d["q"], d["A"], d["bu"], d["bl"], d["f"])
        return self._exact[n].solve()

    def _solve_fallback(self, n: int, d: dict, G: np.ndarray, w: np.ndarray,
                        wd: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
        """The fallback problem in its warm-started workspace; also returns its linear term."""
        Q = d["Q"]
        GS = G.T @ self._s
        np.add(GS @ G, self._eps * Q, out=d["H_fb"])
        f_fb = d["f_fb"]
        f_fb[:] = -(GS @ w) - self._eps * (Q @ wd)
        x, flag = self._fallback[n].solve(daqp_c.UPDATE_ALL)
        return x, flag, f_fb.copy()

    # ---- pickling and copying: fresh workspaces, their logged solves replayed ---------------
    def __getstate__(self) -> dict:
        state = {k: v for k, v in self.__dict__.items() if k not in ("_exact", "_fallback", "_data")}
        state["_logs"] = {n: (list(self._exact[n].log), list(self._fallback[n].log))
                          for n in self._data}
        return state

    def __setstate__(self, state: dict) -> None:
        logs = state.pop("_logs")
        self.__dict__.update(state)
        self._exact, self._fallback, self._data = {}, {}, {}
        for n, (exact_log, fallback_log) in logs.items():
            d = self._buffers(n)
            for ws, log, replay in ((self._exact[n], exact_log, self._solve_exact),
                                    (self._fallback[n], fallback_log, self._solve_fallback)):
                for inputs in log:
                    replay(n, d, inputs[:9 * n].reshape(3, 3 * n), inputs[9 * n:9 * n + 3], inputs[9 * n + 3:])
                    if not ws.fresh:
                        ws.log.append(inputs)

    def plain_admissible(self, W_des: np.ndarray) -> np.ndarray:
        """[0, f_z, -p_mid f_z] per foot, f_z the planned normal force (at least f_min): satisfies eq. (6)."""
        c = self.contact
        f_z = np.maximum(W_des[:, 1], max(c.f_min_N, 1e-9))
        p_mid = 0.5 * (c.cop_min_m + c.cop_max_m)
        return np.stack([np.zeros_like(f_z), f_z, -p_mid * f_z], axis=1)
