"""Static equilibrium of the link side: joint torques that hold a posture.

Eq. (2) at rest: g(y) = [0; tau] + sum_i J_C,i^T W_C,i. With feet in contact
the system is underdetermined (DSP: 9 equations, 6 + 6 unknowns); the
minimum-norm solution of the weighted least squares picks equal-effort
torques and wrenches, as eq. (9) does with alpha = 1/2 for symmetric poses.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from crunner_gym.robot.pinocchio_model import frame_id, planar_jacobian


def static_torques(model: pin.Model, data: pin.Data, y: np.ndarray,
                   contacts: tuple[bool, bool] = (True, True)) -> tuple[np.ndarray, np.ndarray]:
    """Joint torques tau (6,) [N m] and foot wrenches W (2, 3) [N, N, N m] holding ``y`` at rest.

    ``contacts`` says which feet (right, left) carry load. Raises ValueError if none does.
    """
    if not any(contacts):
        raise ValueError("static equilibrium needs at least one foot in contact")
    g = pin.computeGeneralizedGravity(model, data, y)
    pin.computeJointJacobians(model, data, y)
    pin.updateFramePlacements(model, data)
    cols = [np.vstack([np.zeros((3, 6)), np.eye(6)])]            # [0; tau]
    for side, on in zip("rl", contacts):
        if on:
            cols.append(planar_jacobian(model, data, frame_id(model, f"sole_{side}")).T)
    A = np.hstack(cols)
    sol = np.linalg.lstsq(A, g, rcond=None)[0]
    W = np.zeros((2, 3))
    k = 6
    for side, on in enumerate(contacts):
        if on:
            W[side] = sol[k:k + 3]
            k += 3
    return sol[:6], W


def preload_standing(sim, hip_height_m: float = 0.80, pitch: float = 0.1,
                     feet_x: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Put ``sim`` (a CRunnerSim) at rest in a double-support posture with the springs
    preloaded to its static torques (theta = q + K^-1 tau). Returns (q, tau_static)."""
    from crunner_gym.robot.pinocchio_model import build_link_model
    from crunner_gym.control.posture import double_support_pose

    base, q = double_support_pose(sim, feet_x=feet_x, hip_height_m=hip_height_m, pitch=pitch)
    model = build_link_model(sim.params)
    tau, _ = static_torques(model, model.createData(), np.concatenate([base, q]))
    sim.set_state(base, q, theta=q + tau / sim.stiffness)
    return q, tau
