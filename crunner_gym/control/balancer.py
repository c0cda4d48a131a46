"""Passivity-based balancer, eq. (18)-(22), planar (paper sec. VI, after ref. [3]).

Coordinates. The task coordinates are x = [x_CoM, z_CoM, pitch_base]; the
velocities v = [v_x; dq] = T dy with v_x = J_x dy (J_x: CoM Jacobian and the
base pitch row) replace dy = [dx_b, dz_b, dpitch, dq]. In these coordinates
the gravity force is [m g_0; 0] (g_0 = [0, g, 0]), a joint torque acts only
on the dq rows, and a contact Jacobian J_C becomes J_C T^-1 = [J_u, J_l]:

    J_u = J_C,base J_x,u^-1            (foot <- CoM/pitch, joints fixed)
    J_l = J_C,q - J_u J_x,l            (foot <- joints, CoM/pitch fixed).

Control law, eq. (19): the upper rows give the wrench about the CoM that the
balancing feet must produce, eq. (21),

    J_bal,u^T W_bal = m g_0 - W_x - J_int,u^T W_int + W_ff,

which the QP of eq. (20) distributes subject to eq. (6)
(:class:`~crunner_gym.control.wrench_qp.WrenchQP`); the lower rows give the
link torques, eq. (22),

    tau = -J_bal,l^T W_bal - J_int,l^T W_int + tau_ff.

Wrench convention: W_bal is the floor's wrench on each balancing foot,
[f_x, f_z, tau_y] at its sole point (that of :mod:`crunner_gym.control.contact`),
so eq. (6) applies to it directly. The compliances are

    W_x   = K_CoM (x - x_d) + D_CoM (v_x - v_x,d)        (CoM and base pitch)
    W_int = K_F (x_F - x_F,d) + D_F (v_F - v_F,d)        (a foot in interaction mode),

and the feedforward is PD+-like: [W_ff; tau_ff] = T^-T (M(y) ddy_d + C(y, dy_d) dy_d),
i.e. the desired motion's inertial forces in the new coordinates (zero at rest).

The controller's model is the link model (Pinocchio's, as the planar tree of
:class:`~crunner_gym.primitives.dynamics.PlanarModel`, compiled in
:mod:`crunner_gym.fast.planar`); it reads only what the robot measures (y, dy)
plus the reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from crunner_gym.control import stiffness
from crunner_gym.control.params import BalancerConfig, ControllerConfig
from crunner_gym.control.wrench_qp import WrenchQP
from crunner_gym.fast import planar
from crunner_gym.fast import qp as qp_kernels
from crunner_gym.primitives.dynamics import PlanarModel
from crunner_gym.primitives.reference import Reference
from crunner_gym.robot.params import RobotParams
from crunner_gym.robot.pinocchio_model import frame_id

SOLE_FRAMES = ("sole_r", "sole_l")


@dataclass(frozen=True)
class ComplianceGains:
    """K_CoM, D_CoM of W_x and K_F, D_F of W_int (each 3x3, SI units as in eq. (18))."""

    K_com: np.ndarray
    D_com: np.ndarray
    K_foot: np.ndarray
    D_foot: np.ndarray


class BalancerOutput(NamedTuple):
    tau: np.ndarray          # (6,) desired link torques, eq. (22) [N m]
    W_bal: np.ndarray        # (2, 3) commanded wrenches of the balancing feet (zero rows: interaction)
    W_int: np.ndarray        # (2, 3) interaction compliance wrenches (zero rows: balancing)
    W_x: np.ndarray          # (3,) CoM/pitch compliance wrench [N, N, N m]
    com_error: np.ndarray    # (3,) x - x_d [m, m, rad]
    feasible: bool           # False: eq. (21) unattainable under eq. (6); W_bal is the QP fallback
    residual: np.ndarray     # (3,) J_bal,u^T W_bal - (requested CoM wrench) [N, N, N m]


class Balancer:
    """Eq. (18)-(22) for the planar C-Runner; :meth:`compute` once per control tick.

    The kinematics, the inverse dynamics of the desired motion and the task-coordinate change
    run compiled on the planar link model read from ``model``
    (:func:`crunner_gym.fast.planar.balance`), and in the same compiled call the QP between them
    (:class:`~crunner_gym.control.wrench_qp.WrenchQP`'s data and its DAQP workspace through the
    C interface, :func:`crunner_gym.fast.qp.balance_qp`); only the QP's warm-start log and its
    fallback run in Python. State: only the QP's warm-start workspaces.
    """

    def __init__(self, config: ControllerConfig, robot: RobotParams, model: pin.Model):
        self.config: BalancerConfig = config.balancer
        self.model = model
        planar_model = PlanarModel.from_pinocchio(model)
        self._bodies, self._ancestry, self._soles = planar.pack_model(planar_model)
        self.mass_kg = float(sum(inertia.mass for inertia in model.inertias))
        self.gravity_m_s2 = -float(model.gravity.linear[2])                 # g [m/s^2]
        self.weight_N = self.mass_kg * self.gravity_m_s2                    # m g [N]
        self.soles = tuple(frame_id(model, name) for name in SOLE_FRAMES)
        c = config.contact
        self.contact = c.model(robot.foot)
        qp = self.config.qp
        self.qp = WrenchQP(self.contact, qp.wrench_weights, qp.fallback_task_weights, qp.fallback_regularization)
        self._m_g0 = np.array([0.0, self.weight_N, 0.0])                   # m g_0 of eq. (19)
        self._gains: ComplianceGains | None = None
        self._gains_packed = np.zeros((4, 3, 3))
        self._out = np.zeros(planar.O_SIZE)
        self._G = np.zeros((3, 6))          # G of eq. (21), written by the kernel: its first 3 n columns
        self._qp_args: dict[int, tuple] = {}     # per number of balancing feet (qp_arguments)

    def reference_com(self, y: np.ndarray, dy: np.ndarray) -> tuple[float, float, float, float]:
        """CoM x, z [m] and its velocity x, z [m/s] of the link model at (y, dy)."""
        return planar.com_state(self._bodies, self._ancestry, np.asarray(y, dtype=float), np.asarray(dy, dtype=float))

    def capture_lag(self, ysrc: np.ndarray, dysrc: np.ndarray, y_idx: np.ndarray, dy_idx: np.ndarray,
                    ref: Reference, floor_z_m: float, h_min_m: float) -> tuple[float, float]:
        """The reference's capture point at rest less the measured one at y = ysrc[y_idx], dy =
        dysrc[dy_idx], and the reference's (forward) velocity term v_ref / omega [m], omega from
        the measured CoM's height above ``floor_z_m`` (at least ``h_min_m``): link model
        (:func:`crunner_gym.fast.planar.capture_lag`)."""
        return planar.capture_lag(self._bodies, self._ancestry, ysrc, dysrc, y_idx, dy_idx, ref.y, ref.dy,
                                  self.gravity_m_s2, floor_z_m, h_min_m)

    def compute(self, y: np.ndarray, dy: np.ndarray, ref: Reference, gains: ComplianceGains) -> BalancerOutput:
        """Desired link torques for the measured state (y, dy) [SI] and the reference sample."""
        y = np.asarray(y, dtype=float)
        dy = np.asarray(dy, dtype=float)
        if y.shape != (9,) or dy.shape != (9,):
            raise ValueError("y and dy must be vectors of length 9")
        return self.compute_at(y, dy, _ALL, _ALL, ref, gains)

    def compute_at(self, ysrc: np.ndarray, dysrc: np.ndarray, y_idx: np.ndarray, dy_idx: np.ndarray,
                   ref: Reference, gains: ComplianceGains, landing: np.ndarray | None = None) -> BalancerOutput:
        """:meth:`compute` with y = ysrc[y_idx], dy = dysrc[dy_idx] (e.g. the simulation's qpos
        and qvel, no copies). ``landing`` (:data:`crunner_gym.fast.planar.L_SIZE`): the eq. (17)
        landing shift of a swing foot from this tick's kinematics (its x target moves in
        ``ref.foot_offset``; the shift is :meth:`landing_shift` afterwards)."""
        out = np.empty(planar.O_SIZE)
        W_int = np.empty((2, 3))
        W_bal = np.empty((2, 3))
        r = np.empty(3)
        bal = ref.balancing
        qp_args = self.qp_arguments(1 + (bal[0] and bal[1]))
        code = qp_kernels.balance_qp(self._bodies, self._ancestry, self._soles, ysrc, dysrc, y_idx, dy_idx, ref.y,
                                     ref.dy, ref.ddy, bal[0], bal[1], ref.foot_offset, self.packed_gains(gains),
                                     self.weight_N, NO_LANDING if landing is None else landing, ref.wrenches, out,
                                     self._G, W_int, *qp_args, r, W_bal)
        return self.settle(code, bal, out, W_int, W_bal, r)

    def settle(self, code: int, balancing: tuple[bool, bool], out: np.ndarray, W_int: np.ndarray,
               W_bal: np.ndarray, r: np.ndarray) -> BalancerOutput:
        """The output of the balancer's kernel (:func:`crunner_gym.fast.qp.balance_qp`, ``code``
        its result, on :meth:`qp_arguments` and these buffers): the QP's warm-start log, and where
        the exact QP was not feasible its fallback (:meth:`WrenchQP.settle`)."""
        self._out = out
        if code == 0:
            raise ValueError("wrench QP data must be finite")
        n = 1 + (balancing[0] and balancing[1])
        feasible = code & qp_kernels.FEASIBLE
        res = self.qp.settle(n, code & qp_kernels.FRESH, feasible, self._G if n == 2 else self._G[:, :3],
                             out[planar.O_W:planar.O_W + 3], self.qp_arguments(n)[5], r)
        if res is not None:        # the fallback's wrenches
            planar.finish(out, n, res.W, balancing[0], W_bal)
        return BalancerOutput(out[:6], W_bal, W_int, out[planar.O_WX:planar.O_WX + 3],
                              out[planar.O_ERR:planar.O_ERR + 3], bool(feasible), r)

    @property
    def model_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The packed link model (bodies, ancestry, soles) of :func:`crunner_gym.fast.planar.pack_model`."""
        return self._bodies, self._ancestry, self._soles

    @property
    def G(self) -> np.ndarray:
        """G of eq. (21) as the kernel writes it, (3, 6): its first 3 n columns for n balancing feet."""
        return self._G

    def keep_output(self, out: np.ndarray) -> None:
        """The kernel's output of the last tick, where the compiled loop computed it
        (:meth:`landing_shift`, :meth:`foot_error` read it)."""
        self._out = out

    def packed_gains(self, gains: ComplianceGains) -> np.ndarray:
        """``gains`` as the kernels take them, (4, 3, 3): K_CoM, D_CoM, K_F, D_F (packed once per
        gains object)."""
        if gains is not self._gains:
            self._gains = gains
            self._gains_packed = np.stack([gains.K_com, gains.D_com, gains.K_foot, gains.D_foot]).astype(float)
        return self._gains_packed

    def qp_arguments(self, n: int) -> tuple:
        """The QP's buffers and C workspace for ``n`` feet as :func:`crunner_gym.fast.qp.balance_qp`
        takes them, from ``q`` to ``first_mutable`` (kept: not pickled, made again for the
        unpickled QP's new workspaces)."""
        args = self._qp_args.get(n)
        if args is None:
            d = self.qp.buffers(n)
            ws, first_inequality = self.qp.exact_workspace(n)
            args = self._qp_args[n] = (d["q"], d["A"], d["bu"], d["bl"], d["f"], d["wd"], ws.ptrs, ws.x, ws.lam,
                                       ws.res32, first_inequality)
        return args

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_qp_args"] = {}
        return state

    def landing_shift(self) -> float:
        """The landing shift [m] the last :meth:`compute_at` computed (0 without ``landing``)."""
        return float(self._out[planar.O_SHIFT])

    def foot_error(self) -> np.ndarray:
        """The interaction foot's measured sole pose less its reference's, the foot offset not
        counted, [x, z, pitch] [m, m, rad], as the last :meth:`compute_at` found it (zeros with
        both feet balancing)."""
        return self._out[planar.O_FOOT:planar.O_FOOT + 3].copy()


_ALL = np.arange(9, dtype=np.int32)      # the sim's index type (MuJoCo's int32)
NO_LANDING = np.full(planar.L_SIZE, -1.0)      # the kernels' landing argument without a swing foot


def compliance_gains(config: BalancerConfig, model: pin.Model, y: np.ndarray,
                     balancing: tuple[bool, bool], springs: np.ndarray,
                     damping_ratio: float | None = None) -> ComplianceGains:
    """Gains of eq. (18) for the posture ``y`` and the contact state ``balancing``.

    K_CoM: the intrinsic stiffness of eq. (25) (one foot balancing) or (26) (both),
    as the paper proposes, when ``config.com_stiffness == "intrinsic"``; else the
    configured diagonal. D_CoM: the generalized-eigenvalue design on the Cartesian
    mass of eq. (29) with ratio ``damping_ratio`` (None: ``config.com_damping_ratio``).
    Swing foot: diagonal.
    """
    data = model.createData()
    if all(balancing):
        stance = "both"
    elif any(balancing):
        stance = "r" if balancing[0] else "l"
    else:
        raise ValueError("at least one foot must balance")
    xi = config.com_damping_ratio if damping_ratio is None else damping_ratio
    if config.com_stiffness == "intrinsic":
        K, D = stiffness.intrinsic_com_impedance(model, data, y, springs, stance, xi)
    else:
        K = np.diag(config.com_stiffness_diag)
        D = stiffness.modal_damping(K, stiffness.cartesian_mass_com(model, data, y, stance), xi)
    return ComplianceGains(K, D, np.diag(config.foot_stiffness_diag), np.diag(config.foot_damping_diag))
