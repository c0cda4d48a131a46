"""SEA motor position cascade, eq. (30)-(31).

A desired link torque tau_d becomes a desired motor position through the
spring, eq. (31):

    theta_d = K^-1 tau_d + q,        dtheta_d = K^-1 dtau_d + dq,

which an outer position loop and an inner PI velocity loop track, eq. (30):

    dtheta_c = K_P (theta_d - theta) + dtheta_d                  (velocity command)
    tau_m    = K_V,P (dtheta_c - dtheta) + K_V,I int (dtheta_c - dtheta) dt
               + B ddtheta_d + tau_d.

Saturations (eq. (7)): the velocity command is clipped to +-dtheta_max and the
motor torque to +-tau_m,max; the integrator stops while the torque is clipped
in the direction it would grow (conditional integration, no wind-up).

With the link held and no derivative feedforward, the error e = theta_d - theta
(so tau_d - tau = K e) obeys

    B e'' + K_V,P e' + (K_V,P K_P + K_V,I + K) e + K_V,I K_P int e dt = 0,

so the paper's gains (K_P = 66.83 1/s, K_V,P = 95.31 N m s/rad, K_V,I = 25.92
N m/rad, B = 1.62 kg m^2) give a torque loop of about 10 Hz with damping ratio
~0.45 (10-90 % rise ~20 ms; tests/test_sea.py checks it).
"""

from __future__ import annotations

import numpy as np

from crunner_gym.control.params import SeaGains
from crunner_gym.fast import tick as kernels


class SeaCascade:
    """Eq. (30)-(31) for n joints at a fixed control period ``dt_s``.

    ``stiffness`` K [N m/rad] and ``motor_inertia`` B [kg m^2] are per joint;
    ``torque_max_Nm`` and ``speed_max_rad_s`` the drive limits of eq. (7).
    The only state is the velocity-loop integral; :meth:`reset` clears it.
    """

    def __init__(self, gains: SeaGains, stiffness: np.ndarray, motor_inertia: np.ndarray,
                 torque_max_Nm: float, speed_max_rad_s: float, dt_s: float):
        self.gains = gains
        self.K = np.asarray(stiffness, dtype=float)
        self.B = np.asarray(motor_inertia, dtype=float)
        if self.K.shape != self.B.shape or self.K.ndim != 1 or np.any(self.K <= 0) or np.any(self.B <= 0):
            raise ValueError("stiffness and motor_inertia must be positive vectors of one length")
        for name, v in (("torque_max_Nm", torque_max_Nm), ("speed_max_rad_s", speed_max_rad_s), ("dt_s", dt_s)):
            if not (np.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        self.torque_max = float(torque_max_Nm)
        self.speed_max = float(speed_max_rad_s)
        self.dt = float(dt_s)
        self.integral = np.zeros_like(self.K)    # int (dtheta_c - dtheta) dt [rad]
        self.velocity_command = np.zeros_like(self.K)   # last dtheta_c [rad/s], for logging
        self._idx = np.arange(len(self.K), dtype=np.int32)   # the sim's index type (MuJoCo's int32)
        self._zero = np.zeros_like(self.K)

    def reset(self) -> None:
        self.integral[:] = 0.0

    def compute(self, tau_d: np.ndarray, q: np.ndarray, dq: np.ndarray, theta: np.ndarray,
                dtheta: np.ndarray, dtau_d: np.ndarray | None = None,
                ddtau_d: np.ndarray | None = None, ddq_d: np.ndarray | None = None) -> np.ndarray:
        """Motor torque tau_m [N m] for the desired link torque ``tau_d`` [N m].

        ``dtau_d``, ``ddtau_d`` [N m/s, N m/s^2] are the desired torque's derivatives
        if the caller knows them (a planned trajectory's; default 0); ``ddq_d`` [rad/s^2]
        the desired link acceleration (default 0): ddtheta_d = ddq_d + K^-1 ddtau_d.
        """
        n = len(self.K)
        idx = self._idx
        return self.compute_at(_vector(tau_d, n), *(_vector(v, n) for v in (q, dq, theta, dtheta)), idx, idx, idx, idx,
                               *(None if v is None else _vector(v, n) for v in (dtau_d, ddtau_d, ddq_d)))

    def compute_at(self, tau_d: np.ndarray, q_: np.ndarray, dq_: np.ndarray, theta_: np.ndarray,
                   dtheta_: np.ndarray, q_idx: np.ndarray, dq_idx: np.ndarray, theta_idx: np.ndarray,
                   dtheta_idx: np.ndarray, dtau_d: np.ndarray | None = None, ddtau_d: np.ndarray | None = None,
                   ddq_d: np.ndarray | None = None) -> np.ndarray:
        """:meth:`compute` with q, dq, theta, dtheta read at the given indices of ``q_``, ``dq_``,
        ``theta_``, ``dtheta_`` (e.g. the simulation's qpos and qvel, no copies); the kernel
        :func:`crunner_gym.fast.tick.sea_cascade`. Unchecked: float vectors of the joints'
        length (and index arrays within their sources), as :meth:`compute` and the inner loop
        pass them."""
        g = self.gains
        z = self._zero
        out = np.empty(len(z))
        kernels.sea_cascade(self.K, self.B, g.K_P, g.K_VP, g.K_VI, self.speed_max, self.torque_max, self.dt, tau_d,
                            q_, dq_, theta_, dtheta_, q_idx, dq_idx, theta_idx, dtheta_idx,
                            z if dtau_d is None else dtau_d, z if ddtau_d is None else ddtau_d,
                            z if ddq_d is None else ddq_d, dtau_d is not None, ddtau_d is not None,
                            ddq_d is not None, self.integral, self.velocity_command, out)
        return out


def _vector(v, n: int) -> np.ndarray:
    """A float vector of length ``n`` (the kernel reads n entries)."""
    v = np.asarray(v, dtype=float)
    if v.shape != (n,):
        raise ValueError(f"expected a vector of {n} values, got shape {v.shape}")
    return v
