"""Biarticular spring design, paper eq. (35)-(37).

Find the per-leg joint stiffness K_var (eq. (36): SEA springs plus hip-knee and
knee-ankle biarticular couplings, both legs alike) whose projected single-support
CoM stiffness, eq. (25), comes closest in the Frobenius norm to a desired
decoupled CoM stiffness K_CoM,var (eq. (35): K_x,opt on x, a free (z, pitch)
block), summed over a set of configurations. All variables are bounded as in
(35)-(36); K_var is kept positive definite (a physical spring set).

The constrained Jacobians J_constr,CoM (3x6, eq. (24)) come from
:func:`crunner_gym.control.stiffness.constrained_com_jacobian`; with all six
joints, the swing leg's springs enter in series as in
:func:`crunner_gym.control.stiffness.k_com_ssp` (its default).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.linalg
import scipy.optimize

# eq. (36): K11, K22, K33 (hip, knee, ankle) [N m/rad], K12 (hip-knee), K23 (knee-ankle)
K_VAR_BOUNDS = ((200.0, 800.0), (200.0, 800.0), (200.0, 800.0), (-1000.0, 1000.0), (-1000.0, 1000.0))
# eq. (35): K_z [N/m], K_phi [N m/rad], K_z,phi [N/rad]
K_COM_VAR_BOUNDS = ((2000.0, 8000.0), (200.0, 1000.0), (-1000.0, 1000.0))
_SCALE = 1000.0        # optimization variables in kN m/rad, kN/m
_PD_MARGIN = 1e-3      # leading minors of K_var / 1000^k kept above this


def k_var_matrix(k11: float, k22: float, k33: float, k12: float, k23: float) -> np.ndarray:
    """Per-leg joint stiffness (hip, knee, ankle) with biarticular couplings, eq. (36)."""
    return np.array([[k11, k12, 0.0], [k12, k22, k23], [0.0, k23, k33]])


def k_com_var(k_x_opt_N_per_m: float, k_z: float, k_phi: float, k_zphi: float) -> np.ndarray:
    """Desired CoM stiffness, eq. (35): x decoupled from (z, pitch)."""
    return np.array([[k_x_opt_N_per_m, 0.0, 0.0], [0.0, k_z, k_zphi], [0.0, k_zphi, k_phi]])


def project(J_constr: np.ndarray, k_leg: np.ndarray) -> np.ndarray:
    """Eq. (25) with a non-diagonal joint stiffness: (J K^-1 J^T)^-1, K = blockdiag(k_leg, k_leg)."""
    C = np.linalg.inv(k_leg)
    K_inv = scipy.linalg.block_diag(C, C)
    K = np.linalg.inv(J_constr @ K_inv @ J_constr.T)
    return 0.5 * (K + K.T)


@dataclass(frozen=True)
class BiarticulationFit:
    """Result of :func:`fit_biarticulation`."""

    k_leg: np.ndarray               # K_opt of eq. (37), per leg (hip, knee, ankle) [N m/rad]
    k_com_target: np.ndarray        # K_CoM,var of eq. (35) at the optimum
    k_com: tuple[np.ndarray, ...]   # projected K_CoM,opt,SSP per configuration, eq. (37)
    residual: float                 # sqrt(sum of squared Frobenius gaps) [N/m-like]
    success: bool


def _unpack(z: np.ndarray, k_x: float) -> tuple[np.ndarray, np.ndarray]:
    p = z * _SCALE
    return k_var_matrix(*p[:5]), k_com_var(k_x, *p[5:])


def fit_biarticulation(jacobians: Sequence[np.ndarray], k_x_opt_N_per_m: float,
                       n_starts: int = 8, seed: int = 0) -> BiarticulationFit:
    """Bounded minimization of sum_i ||K_CoM(K_var; J_i) - K_CoM,var||_F over the eight
    parameters of (35)-(36) (SLSQP from ``n_starts`` seeded feasible starts).

    ``jacobians``: J_constr,CoM (3x6) of each configuration considered (the paper uses
    a set of motion primitives' configurations).
    """
    Js = [np.asarray(J, dtype=float) for J in jacobians]
    if not Js or any(J.shape != (3, 6) or not np.all(np.isfinite(J)) for J in Js):
        raise ValueError("jacobians must be a non-empty sequence of finite 3x6 J_constr,CoM matrices")
    if not (np.isfinite(k_x_opt_N_per_m) and k_x_opt_N_per_m > 0.0):
        raise ValueError(f"k_x_opt_N_per_m must be finite and > 0, got {k_x_opt_N_per_m}")
    if n_starts < 1:
        raise ValueError(f"n_starts must be >= 1, got {n_starts}")

    def cost(z):
        k_leg, target = _unpack(z, k_x_opt_N_per_m)
        return sum(np.sum((project(J, k_leg) - target) ** 2) for J in Js) / _SCALE ** 2

    def minors(z):
        k = _unpack(z, k_x_opt_N_per_m)[0] / _SCALE
        return np.array([k[0, 0] * k[1, 1] - k[0, 1] ** 2, np.linalg.det(k)]) - _PD_MARGIN

    bounds = [(lo / _SCALE, hi / _SCALE) for lo, hi in K_VAR_BOUNDS + K_COM_VAR_BOUNDS]
    lo, hi = np.array(bounds).T
    rng = np.random.default_rng(seed)
    best = None
    for i in range(n_starts):
        z0 = 0.5 * (lo + hi) if i == 0 else rng.uniform(lo, hi)
        z0[3:5] *= 0.0 if i == 0 else 0.2          # couplings small enough to start positive definite
        res = scipy.optimize.minimize(cost, z0, method="SLSQP", bounds=bounds,
                                      constraints=[{"type": "ineq", "fun": minors}],
                                      options={"ftol": 1e-12, "maxiter": 3000})
        feasible = np.all(minors(res.x) >= -1e-9)
        if feasible and (best is None or res.fun < best.fun):
            best = res
    if best is None:
        raise RuntimeError("biarticulation fit found no positive-definite solution")
    k_leg, target = _unpack(best.x, k_x_opt_N_per_m)
    return BiarticulationFit(k_leg=k_leg, k_com_target=target, k_com=tuple(project(J, k_leg) for J in Js),
                             residual=float(np.sqrt(best.fun) * _SCALE), success=bool(best.success))
