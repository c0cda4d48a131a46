"""The link-side Pinocchio model, built from the very MJCF the simulation uses.

The rotor hinges are locked (``buildReducedModel``): their tiny masses ride on
the parent links, exactly as they do in MuJoCo's link-side mass matrix. The
tendons (SEA springs) are ignored by Pinocchio's MJCF parser, which is what a
link-side model wants. Configuration order: y = [x, z, pitch, q(6)] (eq. (1)),
q in :data:`LINK_JOINTS` order.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

from crunner_gym.robot.mjcf import BASE_JOINTS, LINK_JOINTS, ROTOR_JOINTS, build_mjcf
from crunner_gym.robot.params import RobotParams


def build_link_model(p: RobotParams) -> pin.Model:
    """Pinocchio model of the link side (9 DoF: base x, z, pitch and six joints)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "crunner.xml"
        path.write_text(build_mjcf(p))
        full = pin.buildModelFromMJCF(str(path))  # the parser takes a path, not a string
    locked = [full.getJointId(name) for name in ROTOR_JOINTS]
    model = pin.buildReducedModel(full, locked, pin.neutral(full))
    names = [n for n in model.names[1:]]
    expected = ["Composite_" + BASE_JOINTS[0], *LINK_JOINTS]
    if names != expected or model.nv != 9:
        raise RuntimeError(f"unexpected Pinocchio joint order {names}, expected {expected}")
    return model


def frame_id(model: pin.Model, name: str) -> int:
    """Id of a named frame (MJCF bodies and sites become Pinocchio frames)."""
    fid = model.getFrameId(name)
    if fid >= model.nframes:
        raise KeyError(f"no frame named {name!r} in the Pinocchio model")
    return fid


def planar_jacobian(model: pin.Model, data: pin.Data, fid: int) -> np.ndarray:
    """3x9 Jacobian [v_x, v_z, omega_y] of a frame, world-aligned axes at the frame origin.

    Call after ``pin.computeJointJacobians`` and ``pin.updateFramePlacements``.
    """
    J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return J[[0, 2, 4], :]
