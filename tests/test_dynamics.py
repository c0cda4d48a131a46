"""The planar CasADi dynamics (optimization/dynamics.py) against Pinocchio, to 1e-9."""

import numpy as np
import pinocchio as pin
import pytest

from crunner_gym.robot.mjcf import SOLE_SITES
from crunner_gym.robot.params import load_robot
from crunner_gym.robot.pinocchio_model import build_link_model, frame_id, planar_jacobian
from crunner_gym.control.posture import leg_ik as leg_ik_numpy
from crunner_gym.primitives.dynamics import PlanarModel, leg_ik
from optimization.casadi_model import casadi_functions
from crunner_gym.primitives.jet import Jet

ca = pytest.importorskip("casadi")


@pytest.fixture(scope="module")
def models():
    p = load_robot()
    pm = build_link_model(p)
    return p, pm, PlanarModel.from_pinocchio(pm), casadi_functions(PlanarModel.from_pinocchio(pm))


def _states(n=20, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-1.5, 1.5, 9), rng.uniform(-3, 3, 9), rng.uniform(-10, 10, 9)


def test_inverse_dynamics_matches_rnea(models):
    _, pm, _, fns = models
    data = pm.createData()
    for y, dy, ddy in _states():
        ref = pin.rnea(pm, data, y, dy, ddy)
        O = np.array(fns["inverse_dynamics"](y, dy, ddy)).ravel()
        assert np.max(np.abs(O - ref)) < 1e-9
        M_ref = np.triu(pin.crba(pm, data, y))          # crba fills the upper triangle
        M_ref = M_ref + np.triu(M_ref, 1).T
        assert np.max(np.abs(np.array(fns["mass_matrix"](y)) - M_ref)) < 1e-9


def test_sole_kinematics_and_com_match_pinocchio(models):
    _, pm, _, fns = models
    data = pm.createData()
    for y, _, _ in _states(seed=1):
        pin.forwardKinematics(pm, data, y)
        pin.computeJointJacobians(pm, data, y)
        pin.updateFramePlacements(pm, data)
        for name in SOLE_SITES:
            fid = frame_id(pm, name)
            M = data.oMf[fid]
            ref = [M.translation[0], M.translation[2], np.arctan2(M.rotation[0, 2], M.rotation[0, 0])]
            pose = np.array(fns[name](y)).ravel()
            dphi = (pose[2] - ref[2] + np.pi) % (2 * np.pi) - np.pi
            assert np.max(np.abs(pose[:2] - ref[:2])) < 1e-9 and abs(dphi) < 1e-9
            J = np.array(fns[f"jac_{name}"](y))
            assert np.max(np.abs(J - planar_jacobian(pm, data, fid))) < 1e-9
        c = pin.centerOfMass(pm, data, y)
        assert np.max(np.abs(np.array(fns["com"](y)).ravel() - c[[0, 2]])) < 1e-9


def test_masses_come_from_reduced_model(models):
    p, pm, m, _ = models
    assert abs(m.total_mass - sum(i.mass for i in pm.inertias)) < 1e-12
    assert abs(m.total_mass - p.total_mass_kg) < 1e-9       # rotors locked into their parents


def test_posture_leg_ik_is_the_planar_models(models):
    """The posture's leg IK (robot parameters) equals the planar model's (Pinocchio-read lengths)."""
    p, _, m, _ = models
    hip, ankle = np.array([0.05, 0.80]), np.array([0.2, 0.1])
    ref = leg_ik_numpy(p, hip, 0.1, ankle, foot_angle=0.05)
    j = lambda v: Jet([v])  # noqa: E731
    q = leg_ik(m.segment_lengths(1), (j(hip[0]), j(hip[1])), j(0.1), (j(ankle[0]), j(ankle[1])), j(0.05))
    assert np.max(np.abs([qi.c[0] for qi in q] - ref)) < 1e-12


def test_jet_time_derivatives_are_exact():
    """Taylor arithmetic against closed-form derivatives of f(t) = acos(0.3 + 0.2 t^2 + 0.1 t) / sqrt(2 + sin t)."""
    t = ca.SX.sym("t")
    f = ca.acos(0.3 + 0.2 * t ** 2 + 0.1 * t) / ca.sqrt(2 + ca.sin(t))
    derivs, e = [], f
    for _ in range(5):
        derivs.append(ca.Function("d", [t], [e])(0.4))
        e = ca.jacobian(e, t)
    tj = Jet([0.4, 1.0, 0.0, 0.0, 0.0])
    fj = (0.3 + 0.2 * tj * tj + 0.1 * tj).arccos() / (2 + tj.sin()).sqrt()
    assert np.max(np.abs(np.array(fj.derivatives(), float) - np.array(derivs, float).ravel())) < 1e-10
