"""Evaluate shipped walking primitives with NumPy only (no casadi): the online side's view.

A primitive is one cyclic step of duration T = t_ssp + t_dsp for a step length
k (:mod:`crunner_gym.primitives.parameterization`): single support on the right foot, then double
support, ending at right-foot lift-off. Frame: the right sole point below the
ankle at the origin, flat. The next step is the same primitive with the legs
swapped (q_r <-> q_l, wrenches swapped) and shifted by k in x.

:meth:`Primitive.evaluate` returns, at times t in [0, T] [s]: y, dy, ddy (9: base
x, z, pitch and q), q, dq, ddq, tau (link torque, eq. (2)/(9)), dtau, ddtau, theta, dtheta
(motor side, eq. (3)), tau_m (motor torque, eq. (10)) and the per-foot wrench
W = [f_x, f_z, tau_y] (right, left; floor on foot, world axes, moment about +y at
the sole point below the ankle). Exact: the same formulas as the OCP
(:func:`crunner_gym.primitives.parameterization.walking_step`, Taylor arithmetic in time,
:mod:`crunner_gym.primitives.jet`), compiled per sample (:mod:`crunner_gym.fast.tabulate`).

:meth:`Primitive.sample` serves :class:`crunner_gym.primitives.StepPrimitive`
(one instant, a :class:`~crunner_gym.primitives.reference.Reference`); it tabulates the step once on a 1 ms grid
(:attr:`Primitive.table`, packed rows the pattern generator's kernel reads) and answers from the table on grid
instants, evaluating exactly elsewhere.
"""

from __future__ import annotations

import numpy as np

from crunner_gym.fast import tabulate
from crunner_gym.fast.planar import pack_model
from crunner_gym.fast.tick import R_DDTAU, R_DDY, R_DTAU, R_DY, R_TAU, R_W, R_Y
from crunner_gym.primitives.reference import Reference
from crunner_gym.primitives.parameterization import SeaBiped, StepParameterization


def pack(s: dict, i: int = 0) -> np.ndarray:
    """One packed row (:data:`crunner_gym.fast.tick.ROW` layout) of an :meth:`Primitive.evaluate` result."""
    return np.concatenate([s["y"][i], s["dy"][i], s["ddy"][i], s["wrench"][i].reshape(-1), s["tau"][i],
                           s["dtau"][i], s["ddtau"][i]])


class Primitive:
    """One solved step (see the module docstring)."""

    TABLE_DT_S = 0.001

    def __init__(self, step_length_m: float, controls: np.ndarray, par: StepParameterization,
                 robot: SeaBiped, figures: dict):
        self.step_length_m, self.controls, self.par, self.robot = float(step_length_m), controls, par, robot
        self.figures = figures
        self.duration_s, self.t_ssp_s = par.duration_s, par.ssp_s
        self._packed = None
        self._inertia = np.ascontiguousarray(robot.motor_inertia, dtype=float)

    @property
    def table(self) -> np.ndarray:
        """The step on the 1 ms grid, one packed row per instant (:data:`crunner_gym.fast.tick.ROW`
        layout: y, dy, ddy, wrenches, tau, dtau, ddtau), tabulated on first use."""
        if self._packed is None:
            n = int(round(self.duration_s / self.TABLE_DT_S))
            s = self.evaluate(np.linspace(0.0, self.duration_s, n + 1))
            self._packed = np.ascontiguousarray(np.concatenate(
                [s["y"], s["dy"], s["ddy"], s["wrench"].reshape(-1, 6), s["tau"], s["dtau"], s["ddtau"]], axis=1))
        return self._packed

    def row(self, t_s: float, interpolate: bool = False) -> np.ndarray:
        """The packed row at ``t_s`` [s]: the table's on grid instants; between them evaluated
        exactly, or with ``interpolate`` linear between the neighbouring table rows
        (:func:`crunner_gym.fast.tabulate.table_row`: ~3 us against ~1 ms; the error is dt^2 / 8
        times the second derivative, e.g. at most 1.3e-5 in y over the 0.14 m step): the pattern
        generator's, whose clock leaves the grid while a double support is held."""
        table = self.table
        out = np.empty(table.shape[1])
        if tabulate.table_sample(table, self.TABLE_DT_S, float(t_s), interpolate, out):
            return out
        return pack(self.evaluate(t_s))

    def sample(self, t_s: float) -> Reference:
        """The step at one instant ``t_s`` [s], in its own frame (the StepPrimitive protocol)."""
        r = self.row(t_s).copy()
        return Reference(r[R_Y:R_Y + 9], r[R_DY:R_DY + 9], r[R_DDY:R_DDY + 9], r[R_W:R_W + 6].reshape(2, 3),
                         tau=r[R_TAU:R_TAU + 6], dtau=r[R_DTAU:R_DTAU + 6], ddtau=r[R_DDTAU:R_DDTAU + 6])

    def evaluate(self, t) -> dict:
        """All quantities at times ``t`` [s] (scalar or array within [0, T]); arrays (len(t), ...).

        :func:`crunner_gym.primitives.parameterization.walking_step`'s formulas per sample time, compiled
        (:func:`crunner_gym.fast.tabulate.samples`)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.ndim != 1 or not np.all(np.isfinite(t)) or t.min() < 0.0 or t.max() > self.duration_s + 1e-12:
            raise ValueError(f"sample times must lie in [0, {self.duration_s}] s")
        base, swing, alpha = self.par.coefficients(self.controls, t)
        bodies, soles, legs, gravity, compliance = _robot_arrays(self.robot)
        P = len(t)
        y = np.empty((3, P, 9))
        tau, dtau, tau_m, theta, dtheta = (np.empty((P, 6)) for _ in range(5))
        W = np.empty((P, 2, 3))
        tabulate.samples(bodies, soles, legs, gravity, base, swing, alpha, compliance, self._inertia, y, tau, dtau,
                         tau_m, theta, dtheta, W)
        ddq = y[2][:, 3:]
        ddtau = self.robot.stiffness * ((tau_m - tau) / self.robot.motor_inertia - ddq)   # eq. (10) solved for tau-ddot
        return {"t": t, "y": y[0], "dy": y[1], "ddy": y[2], "q": y[0][:, 3:], "dq": y[1][:, 3:],
                "ddq": ddq, "tau": tau, "dtau": dtau, "ddtau": ddtau,
                "theta": theta, "dtheta": dtheta, "tau_m": tau_m, "wrench": W}


_ROBOTS: dict[int, tuple] = {}


def _robot_arrays(robot: SeaBiped) -> tuple:
    """The planar model of ``robot`` packed for the tabulation kernel (kept per robot object)."""
    hit = _ROBOTS.get(id(robot))
    if hit is None or hit[0] is not robot:
        m = robot.model
        bodies, _, soles = pack_model(m)
        legs = np.array([m.segment_lengths(side) for side in (0, 1)], dtype=float)
        compliance = np.array([0.0 if robot.rigid else 1.0 / robot.stiffness[i] for i in range(6)])
        hit = (robot, (bodies, soles, legs, float(m.gravity), compliance))
        if len(_ROBOTS) > 16:
            _ROBOTS.clear()
        _ROBOTS[id(robot)] = hit
    return hit[1]
