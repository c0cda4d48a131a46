"""The planar model of :mod:`crunner_gym.primitives.dynamics` as named ``casadi.Function`` objects
(the same Jet formulas on casadi SX values), for the OCP and for tests against Pinocchio."""

from __future__ import annotations

import casadi as ca

from crunner_gym.primitives.dynamics import (NDOF, PlanarModel, constant_jets, com, inverse_dynamics, kinematics,
                                             sole_pose)
from crunner_gym.primitives.jet import Jet
from crunner_gym.robot.mjcf import SOLE_SITES


def casadi_functions(m: PlanarModel) -> dict:
    """Named casadi.Functions (SX) of the planar model:

    ``sole_r``, ``sole_l``: y -> [x, z, pitch] of the sole point; ``jac_sole_r``, ``jac_sole_l``:
    y -> 3x9 Jacobian [v_x, v_z, omega_y]; ``com``: y -> [x, z];
    ``inverse_dynamics``: (y, dy, ddy) -> O = M ddy + C dy + g (eq. (2));
    ``mass_matrix``: y -> M."""
    y, dy, ddy = (ca.SX.sym(n, NDOF) for n in ("y", "dy", "ddy"))
    yj = [Jet([y[i], dy[i], 0.5 * ddy[i]]) for i in range(NDOF)]
    kin0 = kinematics(m, constant_jets(y))
    out = {}
    for side, name in enumerate(SOLE_SITES):
        pose = ca.vertcat(*[p.c[0] for p in sole_pose(m, kin0, side)])
        out[name] = ca.Function(name, [y], [pose], ["y"], ["pose"])
        out[f"jac_{name}"] = ca.Function(f"jac_{name}", [y], [ca.jacobian(pose, y)], ["y"], ["J"])
    out["com"] = ca.Function("com", [y], [ca.vertcat(*[c.c[0] for c in com(m, kin0)])], ["y"], ["com"])
    O = ca.vertcat(*[o.c[0] for o in inverse_dynamics(m, kinematics(m, yj))])
    out["inverse_dynamics"] = ca.Function("inverse_dynamics", [y, dy, ddy], [O], ["y", "dy", "ddy"], ["O"])
    out["mass_matrix"] = ca.Function("mass_matrix", [y], [ca.jacobian(O, ddy)], ["y"], ["M"])
    return out
