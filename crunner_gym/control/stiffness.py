"""Intrinsic Cartesian stiffness of the SEA biped and impedance design, paper sec. VI.

Everything here is evaluated on the Pinocchio link model
(:func:`crunner_gym.robot.pinocchio_model.build_link_model`) at a configuration
y = [x, z, pitch, q(6)] (eq. (1)), q in ``LINK_JOINTS`` order (right leg hip,
knee, ankle, then left). Functions take ``(model, data, y, ...)`` and return
plain NumPy arrays; ``data`` is a scratch buffer (``model.createData()``).

Task coordinates x = [CoM_x, CoM_z, pitch] [m, m, rad]: the v_x of eq. (18)
stacks the CoM velocity and the base (trunk) pitch rate. Feet are the sole
frames ``sole_r`` / ``sole_l`` (the point below the ankle), [x, z, pitch].

Spring convention (a design decision, see ``swing_springs``): the springs are
the six SEA springs K (eq. (3)) with the rotors locked. In single support the
paper's J_constr,CoM maps all six joint rates to v_x (eq. (24)); the swing-leg
springs therefore enter eq. (25) in series: a CoM force also deflects the
hanging swing leg, whose mass moves the CoM. This is what the robot does with
its motors held, and it is the variant closer to the paper's eq. (32) for the
estimated geometry (ROBOT-ESTIMATE.md). ``swing_springs=False`` treats the
swing leg as rigid (only the three stance springs): the per-leg stiffness that
eq. (26) adds in double support, where both legs carry the trunk in parallel.

Stiffness units: K[0:2, 0:2] N/m, K[0:2, 2] N/rad (= N m/m for K[2, 0:2]),
K[2, 2] N m/rad. Mass units: kg, kg m, kg m^2 likewise.

API: :func:`task_jacobian`, :func:`foot_jacobian`, :func:`constrained_com_jacobian`
(23)-(24), :func:`constrained_swing_foot_jacobian` (27); :func:`k_com_ssp` (25),
:func:`k_com_dsp` (26) and the exact :func:`k_com_dsp_closed_chain`,
:func:`k_swing_foot` (28); :func:`cartesian_mass_com`,
:func:`cartesian_mass_swing_foot` (29); :func:`modal_damping`;
:func:`intrinsic_com_impedance` (the intrinsic stiffness as the controller's
K_CoM, with its damping; about 160 us a call); :func:`w_max` (34), :func:`k_x_opt`,
:func:`k_x_opt_numeric` (33)-(34); :func:`typical_configuration`, :func:`com_height`,
:func:`joint_springs`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import scipy.optimize

from crunner_gym.robot.params import GRAVITY_M_S2, RobotParams
from crunner_gym.robot.pinocchio_model import frame_id, planar_jacobian

SIDES = ("r", "l")
STANCE = ("r", "l", "both")

# The paper's intrinsic K_CoM in single support, eq. (32) (for comparison with :func:`k_com_ssp`)
K_COM_SSP_PAPER = [[2220.0, -2925.0, -794.0], [-2925.0, 34205.0, -890.0], [-794.0, -890.0, 565.0]]

# Typical single-support posture (ROBOT-ESTIMATE.md), degrees, params.py signs:
# pitch + forward, hip + extension, knee + flexion, ankle + toe down.
TYPICAL_POSTURE_DEG = {
    "pitch": 8.8,            # trunk lean forward
    "stance_hip": -38.5,     # hip flexion 38.5
    "stance_knee": 45.4,
    "stance_ankle": -15.7,   # shank 15.7 forward of vertical, foot flat
    "swing_hip": 5.5,        # thigh 14.3 behind vertical = 8.8 pitch + 5.5 hip extension
    "swing_knee": 25.6,
    "swing_ankle": -39.9,    # swing foot held flat: -(14.3 + 25.6)
}


def joint_springs(params: RobotParams) -> np.ndarray:
    """The six SEA spring constants K [N m/rad] in ``LINK_JOINTS`` order."""
    return np.tile(params.actuators.stiffness_Nm_per_rad.as_tuple(), 2)


def typical_configuration(params: RobotParams, stance: str = "r") -> np.ndarray:
    """y = [x, z, pitch, q(6)] of the typical single-support posture (ROBOT-ESTIMATE.md).

    The stance foot is flat with its sole point (below the ankle) at the origin;
    the swing foot is held flat. For the estimated geometry the hip sits at
    (-0.095, 0.821) m and the CoM near (-0.060, 0.853) m.
    """
    _check_side(stance)
    a = {k: np.deg2rad(v) for k, v in TYPICAL_POSTURE_DEG.items()}
    stance_q = [a["stance_hip"], a["stance_knee"], a["stance_ankle"]]
    swing_q = [a["swing_hip"], a["swing_knee"], a["swing_ankle"]]
    q = stance_q + swing_q if stance == "r" else swing_q + stance_q
    # a segment at absolute angle t points along (-sin t, -cos t) from its proximal joint
    thigh = a["pitch"] + a["stance_hip"]
    shank = thigh + a["stance_knee"]
    up = lambda t, length: length * np.array([np.sin(t), np.cos(t)])  # noqa: E731  distal -> proximal
    hip = np.array([0.0, params.foot.ankle_height_m]) + up(shank, params.shank.length_m) \
        + up(thigh, params.thigh.length_m)
    return np.array([hip[0], hip[1], a["pitch"], *q])


# ---- kinematics -----------------------------------------------------------------------------

def _check_y(model: pin.Model, y: np.ndarray) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    if y.shape != (model.nq,) or not np.all(np.isfinite(y)):
        raise ValueError(f"y must be {model.nq} finite numbers [x, z, pitch, q(6)], got {y!r}")
    return y


def _check_side(side: str, allowed: tuple[str, ...] = SIDES) -> None:
    if side not in allowed:
        raise ValueError(f"stance/side must be one of {allowed}, got {side!r}")


def _jacobians(model: pin.Model, data: pin.Data, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Task Jacobian (3x9) of [CoM_x, CoM_z, pitch] and the two sole Jacobians (2, 3, 9)."""
    y = _check_y(model, y)
    pin.computeJointJacobians(model, data, y)
    pin.updateFramePlacements(model, data)
    feet = np.stack([planar_jacobian(model, data, frame_id(model, f"sole_{s}")) for s in SIDES])
    J_task = np.zeros((3, model.nv))
    J_task[:2] = pin.jacobianCenterOfMass(model, data, y)[[0, 2]]
    J_task[2, 2] = 1.0                       # the base (trunk) pitch is y[2]
    return J_task, feet


def task_jacobian(model: pin.Model, data: pin.Data, y: np.ndarray) -> np.ndarray:
    """3x9 Jacobian of x = [CoM_x, CoM_z, pitch] w.r.t. y."""
    return _jacobians(model, data, y)[0]


def foot_jacobian(model: pin.Model, data: pin.Data, y: np.ndarray, side: str) -> np.ndarray:
    """3x9 Jacobian of the sole frame ``sole_<side>`` [v_x, v_z, omega_y] w.r.t. y."""
    _check_side(side)
    return _jacobians(model, data, y)[1][SIDES.index(side)]


def in_task_coordinates(J_task: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A 3x9 Jacobian (w.r.t. y) rewritten w.r.t. (v_x, q_dot) of eq. (18): [J_u, J_l].

    With v_x = J_tb y_dot_base + J_tq q_dot: y_dot_base = J_tb^-1 (v_x - J_tq q_dot).
    """
    J_u = np.linalg.solve(J_task[:, :3].T, J[:, :3].T).T       # J_b J_tb^-1
    return J_u, J[:, 3:] - J_u @ J_task[:, 3:]


def _constr_com(J_task: np.ndarray, J_foot: np.ndarray) -> np.ndarray:
    """Eq. (24): -J_foot,u^-1 J_foot,l."""
    J_u, J_l = in_task_coordinates(J_task, J_foot)
    return -np.linalg.solve(J_u, J_l)


def constrained_com_jacobian(model: pin.Model, data: pin.Data, y: np.ndarray, stance: str) -> np.ndarray:
    """J_constr,CoM (3x6) of eq. (24): v_x = -J_foot,u^-1 J_foot,l q_dot with the
    ``stance`` foot fixed, eq. (23)."""
    _check_side(stance)
    J_task, feet = _jacobians(model, data, y)
    return _constr_com(J_task, feet[SIDES.index(stance)])


def constrained_swing_foot_jacobian(model: pin.Model, data: pin.Data, y: np.ndarray,
                                    stance: str) -> np.ndarray:
    """J_constr,SF (3x6) of eq. (27): the swing sole's [v_x, v_z, omega_y] per q_dot with
    the ``stance`` foot fixed, = [J_SF,u J_SF,l] [J_constr,CoM; I] (the paper's
    transposes in (27) are a typesetting slip: this is the product that maps q_dot)."""
    _check_side(stance)
    J_task, feet = _jacobians(model, data, y)
    i = SIDES.index(stance)
    S_u, S_l = in_task_coordinates(J_task, feet[1 - i])
    return S_u @ _constr_com(J_task, feet[i]) + S_l


# ---- stiffness --------------------------------------------------------------------------

def _check_springs(springs: np.ndarray) -> np.ndarray:
    springs = np.asarray(springs, dtype=float)
    if springs.shape != (6,) or not np.all(springs > 0.0) or not np.all(np.isfinite(springs)):
        raise ValueError(f"springs must be six finite positive stiffnesses [N m/rad], got {springs!r}")
    return springs


def _project(J: np.ndarray, springs: np.ndarray) -> np.ndarray:
    """(J K^-1 J^T)^-1 with K = diag(springs), symmetrized."""
    K = np.linalg.inv((J / springs) @ J.T)
    return 0.5 * (K + K.T)


def _k_com(J_task: np.ndarray, feet: np.ndarray, springs: np.ndarray, stance: str,
           swing_springs: bool) -> np.ndarray:
    J = _constr_com(J_task, feet[SIDES.index(stance)])
    if not swing_springs:
        cols = slice(0, 3) if stance == "r" else slice(3, 6)
        J, springs = J[:, cols], springs[cols]
    return _project(J, springs)


def _k_com_dsp(J_task: np.ndarray, feet: np.ndarray, springs: np.ndarray) -> np.ndarray:
    return sum(_k_com(J_task, feet, springs, s, swing_springs=False) for s in SIDES)


def k_com_ssp(model: pin.Model, data: pin.Data, y: np.ndarray, springs: np.ndarray,
              stance: str = "r", swing_springs: bool = True) -> np.ndarray:
    """Intrinsic single-support CoM stiffness (3x3), eq. (25):
    K_CoM = (J_constr,CoM K^-1 J_constr,CoM^T)^-1, rotors locked, gravity ignored.

    ``swing_springs``: include the swing leg's three springs in K (default, see the
    module docstring); False treats the swing leg as rigid (stance springs only).
    """
    _check_side(stance)
    return _k_com(*_jacobians(model, data, y), _check_springs(springs), stance, swing_springs)


def k_com_dsp(model: pin.Model, data: pin.Data, y: np.ndarray, springs: np.ndarray) -> np.ndarray:
    """Double-support CoM stiffness, eq. (26): K_CoM,R + K_CoM,L, each leg's own three
    springs in series with the trunk (the other leg rigid). The paper's approximation:
    the exact closed-chain stiffness differs, since with both feet fixed the other leg's
    joints move too (and with them the CoM)."""
    return _k_com_dsp(*_jacobians(model, data, y), _check_springs(springs))


def _k_com_closed_chain(J_task: np.ndarray, feet: np.ndarray, springs: np.ndarray) -> np.ndarray:
    """Both feet fixed, the motion parametrized by x itself: y_dot = N v_x with
    [J_foot,R; J_foot,L; J_task] N = [0; 0; I]; the springs' energy gives N_q^T K N_q."""
    N_q = np.linalg.inv(np.vstack([feet[0], feet[1], J_task]))[3:, 6:]
    K = (N_q.T * springs) @ N_q
    return 0.5 * (K + K.T)


def k_com_dsp_closed_chain(model: pin.Model, data: pin.Data, y: np.ndarray, springs: np.ndarray) -> np.ndarray:
    """The exact intrinsic double-support CoM stiffness (3x3) with both feet fixed (the
    closed kinematic loop of Fig. 3), all six springs; eq. (26) approximates it (for the
    estimated geometry in double support (26) is 19-53 % smaller, element by element)."""
    return _k_com_closed_chain(*_jacobians(model, data, y), _check_springs(springs))


def k_swing_foot(model: pin.Model, data: pin.Data, y: np.ndarray, springs: np.ndarray,
                 stance: str = "r") -> np.ndarray:
    """Intrinsic swing-foot stiffness (3x3, [x, z, pitch] of the swing sole), eq. (28):
    (J_constr,SF K^-1 J_constr,SF^T)^-1, all six springs (stance and swing leg in series)."""
    return _project(constrained_swing_foot_jacobian(model, data, y, stance), _check_springs(springs))


# ---- Cartesian mass, damping ---------------------------------------------------------------

def _mass_matrix(model: pin.Model, data: pin.Data, y: np.ndarray) -> np.ndarray:
    M = pin.crba(model, data, _check_y(model, y))
    return np.triu(M) + np.triu(M, 1).T


def _constrained_cartesian_mass(M: np.ndarray, J_target: np.ndarray, J_fixed: np.ndarray) -> np.ndarray:
    """(J P M^-1 J^T)^-1 with the feet J_fixed held: P M^-1 = M^-1 - M^-1 J_f^T (J_f M^-1 J_f^T)^-1 J_f M^-1."""
    J = np.vstack([J_target, J_fixed])
    A = J @ np.linalg.solve(M, J.T)                # [[J M^-1 J^T, J M^-1 J_f^T], [.., J_f M^-1 J_f^T]]
    n = J_target.shape[0]
    L = np.linalg.inv(A[:n, :n] - A[:n, n:] @ np.linalg.solve(A[n:, n:], A[n:, :n]))
    return 0.5 * (L + L.T)


def _m_cart_com(M: np.ndarray, J_task: np.ndarray, feet: np.ndarray, stance: str) -> np.ndarray:
    fixed = feet.reshape(6, -1) if stance == "both" else feet[SIDES.index(stance)]
    return _constrained_cartesian_mass(M, J_task, fixed)


def cartesian_mass_com(model: pin.Model, data: pin.Data, y: np.ndarray, stance: str = "r") -> np.ndarray:
    """Cartesian mass (3x3) of [CoM_x, CoM_z, pitch] with the ``stance`` foot (or ``"both"``)
    fixed, eq. (29): M_cart = (J_constr M_q^-1 J_constr^T)^-1, M_q the link inertia
    restricted to the constrained motion (in single support identical to (29) with
    J_constr,CoM of eq. (24) and M_q over the six joints)."""
    _check_side(stance, STANCE)
    return _m_cart_com(_mass_matrix(model, data, y), *_jacobians(model, data, y), stance)


def cartesian_mass_swing_foot(model: pin.Model, data: pin.Data, y: np.ndarray, stance: str = "r") -> np.ndarray:
    """Cartesian mass (3x3) of the swing sole [x, z, pitch], eq. (29) with J_constr,SF."""
    _check_side(stance)
    _, feet = _jacobians(model, data, y)
    i = SIDES.index(stance)
    return _constrained_cartesian_mass(_mass_matrix(model, data, y), feet[1 - i], feet[i])


def modal_damping(K: np.ndarray, M: np.ndarray, xi: float | np.ndarray = 0.3) -> np.ndarray:
    """Damping matrix D giving damping ratio ``xi`` on every mode of M x'' + D x' + K x = 0.

    Generalized eigenvalue method (paper sec. VI, after eq. (29)): K Phi = M Phi Lambda
    with Phi^T M Phi = I; D = M Phi diag(2 xi sqrt(lambda_i)) Phi^T M. Solved through
    M = C C^T: Phi = C^-T V with V the eigenvectors of C^-1 K C^-T, so M Phi = C V.
    ``xi`` a scalar or one ratio per mode (ascending natural frequency). K, M symmetric
    positive definite.
    """
    K, M = np.asarray(K, dtype=float), np.asarray(M, dtype=float)
    n = K.shape[0]
    for name, A in (("K", K), ("M", M)):
        if A.shape != (n, n) or np.max(np.abs(A - A.T)) > 1e-9 * np.max(np.abs(A)):
            raise ValueError(f"{name} must be a symmetric {n}x{n} matrix")
    xi = np.broadcast_to(np.asarray(xi, dtype=float), (n,))
    if np.any(xi < 0.0) or not np.all(np.isfinite(xi)):
        raise ValueError(f"damping ratio xi must be finite and >= 0, got {xi}")
    try:
        C = np.linalg.cholesky(M)
    except np.linalg.LinAlgError as exc:
        raise ValueError("M must be positive definite") from exc
    C_inv = np.linalg.inv(C)
    lam, V = np.linalg.eigh(C_inv @ K @ C_inv.T)
    if np.any(lam <= 0.0):
        raise ValueError(f"K must be positive definite (generalized eigenvalues {lam})")
    MPhi = C @ V
    D = (MPhi * (2.0 * xi * np.sqrt(lam))) @ MPhi.T
    return 0.5 * (D + D.T)


def intrinsic_com_impedance(model: pin.Model, data: pin.Data, y: np.ndarray, springs: np.ndarray,
                            stance: str, xi: float = 0.3,
                            closed_chain: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The intrinsic stiffness as the controller's CoM compliance (paper sec. VI):
    (K_CoM, D_CoM) for ``stance`` in ``"r"``, ``"l"`` (eq. (25)) or ``"both"`` (eq. (26),
    or with ``closed_chain`` the exact :func:`k_com_dsp_closed_chain`), D_CoM by
    :func:`modal_damping` on the Cartesian mass (29) with ratio ``xi``."""
    _check_side(stance, STANCE)
    springs = _check_springs(springs)
    J_task, feet = _jacobians(model, data, y)
    if stance != "both":
        K = _k_com(J_task, feet, springs, stance, True)
    else:
        K = (_k_com_closed_chain if closed_chain else _k_com_dsp)(J_task, feet, springs)
    return K, modal_damping(K, _m_cart_com(_mass_matrix(model, data, y), J_task, feet, stance), xi)


# ---- optimal horizontal stiffness, eq. (33)-(34) -------------------------------------------

def _check_positive(**values: float) -> None:
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0.0):
            raise ValueError(f"{name} must be finite and > 0, got {v}")


def w_max(k_x_N_per_m: float, mass_kg: float, com_height_m: float, s_rem_m: float) -> float:
    """Energy [J] a horizontal push must bring to tip the robot over, eq. (34):
    K_x/2 [m g s_rem / (h K_x + m g)]^2 (the CoM force at tipping is eq. (33) reduced
    by the CoM's own travel F/K_x)."""
    _check_positive(k_x_N_per_m=k_x_N_per_m, mass_kg=mass_kg, com_height_m=com_height_m, s_rem_m=s_rem_m)
    mg = mass_kg * GRAVITY_M_S2
    return 0.5 * k_x_N_per_m * (mg * s_rem_m / (com_height_m * k_x_N_per_m + mg)) ** 2


def k_x_opt(mass_kg: float, com_height_m: float) -> float:
    """K_x,opt [N/m] maximizing W_max, from dW_max/dK_x = 0: m g / h (independent of s_rem)."""
    _check_positive(mass_kg=mass_kg, com_height_m=com_height_m)
    return mass_kg * GRAVITY_M_S2 / com_height_m


def k_x_opt_numeric(mass_kg: float, com_height_m: float, s_rem_m: float) -> float:
    """K_x,opt [N/m] by maximizing eq. (34) numerically over 1 N/m .. 1e6 N/m (log scale)."""
    res = scipy.optimize.minimize_scalar(
        lambda log_k: -w_max(10.0 ** log_k, mass_kg, com_height_m, s_rem_m),
        bounds=(0.0, 6.0), method="bounded", options={"xatol": 1e-10})
    if not res.success:
        raise RuntimeError(f"W_max maximization failed: {res.message}")
    return float(10.0 ** res.x)


def com_height(model: pin.Model, data: pin.Data, y: np.ndarray) -> float:
    """CoM height [m] above z = 0 (the floor) at y."""
    return float(pin.centerOfMass(model, data, _check_y(model, y))[2])
