"""Evaluate shipped walking primitives with NumPy only (no casadi): the online side's view.

A primitive is one cyclic step of duration T = t_ssp + t_dsp for a step length
k (:mod:`crunner_gym.primitives.step`): single support on the right foot, then double
support, ending at right-foot lift-off. Frame: the right sole point below the
ankle at the origin, flat. The next step is the same primitive with the legs
swapped (q_r <-> q_l, wrenches swapped) and shifted by k in x.

:meth:`Primitive.evaluate` returns, at times t in [0, T] [s]: y, dy, ddy (9: base
x, z, pitch and q), q, dq, ddq, tau (link torque, eq. (2)/(9)), dtau, ddtau, theta, dtheta
(motor side, eq. (3)), tau_m (motor torque, eq. (10)) and the per-foot wrench
W = [f_x, f_z, tau_y] (right, left; floor on foot, world axes, moment about +y at
the sole point below the ankle). Exact: the same formulas as the OCP, with
Taylor arithmetic in time (:mod:`crunner_gym.primitives.jet`).

:meth:`Primitive.sample` serves :class:`crunner_gym.primitives.StepPrimitive`
(one instant, a :class:`~crunner_gym.primitives.reference.Reference`); it tabulates the step once on a 1 ms grid and
answers from the table on grid instants, evaluating exactly elsewhere.
"""

from __future__ import annotations

import numpy as np

from crunner_gym.primitives.reference import Reference
from crunner_gym.primitives.step import SeaBiped, StepParameterization, walking_step


class Primitive:
    """One solved step (see the module docstring)."""

    TABLE_DT_S = 0.001

    def __init__(self, step_length_m: float, controls: np.ndarray, par: StepParameterization,
                 robot: SeaBiped, figures: dict):
        self.step_length_m, self.controls, self.par, self.robot = float(step_length_m), controls, par, robot
        self.figures = figures
        self.duration_s, self.t_ssp_s = par.duration_s, par.ssp_s
        self._table = None

    def sample(self, t_s: float) -> Reference:
        """The step at one instant ``t_s`` [s], in its own frame (the StepPrimitive protocol)."""
        if self._table is None:
            n = int(round(self.duration_s / self.TABLE_DT_S))
            self._table = self.evaluate(np.linspace(0.0, self.duration_s, n + 1))
        i = t_s / self.TABLE_DT_S
        j = int(round(i))
        s, idx = (self._table, j) if abs(i - j) < 1e-6 and 0 <= j < len(self._table["t"]) else (self.evaluate(t_s), 0)
        return Reference(s["y"][idx].copy(), s["dy"][idx].copy(), s["ddy"][idx].copy(), s["wrench"][idx].copy(),
                         tau=s["tau"][idx].copy(), dtau=s["dtau"][idx].copy(), ddtau=s["ddtau"][idx].copy())

    def evaluate(self, t) -> dict:
        """All quantities at times ``t`` [s] (scalar or array within [0, T]); arrays (len(t), ...)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.ndim != 1 or not np.all(np.isfinite(t)) or t.min() < 0.0 or t.max() > self.duration_s + 1e-12:
            raise ValueError(f"sample times must lie in [0, {self.duration_s}] s")
        out = walking_step(self.robot, *self.par.jets(self.controls, t))
        y = np.array([[v.deriv(k) for v in out["y"]] for k in range(3)], dtype=float).transpose(0, 2, 1)
        W = np.array([[w.c[0] for w in Wf] for Wf in out["W"]], dtype=float).transpose(2, 0, 1)
        tr = lambda v: np.array(v, dtype=float).T  # noqa: E731
        tau, tau_m, ddq = tr([v.c[0] for v in out["tau"]]), tr(out["tau_m"]), y[2][:, 3:]
        ddtau = self.robot.stiffness * ((tau_m - tau) / self.robot.motor_inertia - ddq)   # eq. (10) solved for tau-ddot
        return {"t": t, "y": y[0], "dy": y[1], "ddy": y[2], "q": y[0][:, 3:], "dq": y[1][:, 3:],
                "ddq": ddq, "tau": tau, "dtau": tr([v.deriv(1) for v in out["tau"]]), "ddtau": ddtau,
                "theta": tr(out["theta"]), "dtheta": tr(out["dtheta"]), "tau_m": tau_m, "wrench": W}
