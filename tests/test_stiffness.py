"""Stiffness design, eq. (23)-(29), (33)-(34): Jacobians by finite differences, the
intrinsic stiffness against MuJoCo statics, the damping design, K_x,opt."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg

from crunner_gym.control import stiffness as st
from crunner_gym.robot.params import load_robot
from crunner_gym.robot.pinocchio_model import build_link_model, frame_id
from crunner_gym.control.posture import double_support_pose
from crunner_gym.robot.sim import CRunnerSim


@pytest.fixture(scope="module")
def params():
    return load_robot()


@pytest.fixture(scope="module")
def link(params):
    model = build_link_model(params)
    return model, model.createData()


@pytest.fixture(scope="module")
def springs(params):
    return st.joint_springs(params)


def _configurations(params):
    """The typical posture (both stances) and seeded perturbations of it."""
    rng = np.random.default_rng(3)
    out = []
    for stance in ("r", "l"):
        y = st.typical_configuration(params, stance)
        out.append((stance, y))
        out.append((stance, y + np.concatenate([[0.0, 0.0], rng.uniform(-0.15, 0.15, 7)])))
    return out


# ---- kinematics ----------------------------------------------------------------------------

def test_typical_configuration_matches_estimate(params, link):
    model, data = link
    y = st.typical_configuration(params)
    np.testing.assert_allclose(y[:2], [-0.095, 0.821], atol=2e-3)           # hip, ROBOT-ESTIMATE.md
    pin.framesForwardKinematics(model, data, y)
    np.testing.assert_allclose(data.oMf[frame_id(model, "sole_r")].translation[[0, 2]], 0.0, atol=1e-12)
    np.testing.assert_allclose(data.oMf[frame_id(model, "knee_r")].translation[[0, 2]], [0.108, 0.465], atol=2e-3)
    np.testing.assert_allclose(data.oMf[frame_id(model, "ankle_l")].translation[[0, 2]], [-0.453, 0.117], atol=2e-3)
    np.testing.assert_allclose(pin.centerOfMass(model, data, y)[[0, 2]], [-0.060, 0.853], atol=3e-3)


def _pose(model, data, y, name):
    """[x, z, pitch] of frame ``name`` ([CoM_x, CoM_z, base pitch] for ``"task"``)."""
    if name == "task":
        c = pin.centerOfMass(model, data, y)
        return np.array([c[0], c[2], y[2]])
    pin.framesForwardKinematics(model, data, y)
    M = data.oMf[frame_id(model, name)]
    return np.array([M.translation[0], M.translation[2], np.arctan2(M.rotation[0, 2], M.rotation[0, 0])])


def _fd(f, x, h=1e-6):
    return np.column_stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(len(x))])


@pytest.mark.parametrize("i", range(4))
def test_jacobians_match_finite_differences(params, link, i):
    model, data = link
    stance, y = _configurations(params)[i]
    np.testing.assert_allclose(st.task_jacobian(model, data, y),
                               _fd(lambda v: _pose(model, data, v, "task"), y), atol=1e-7)
    for side in ("r", "l"):
        np.testing.assert_allclose(st.foot_jacobian(model, data, y, side),
                                   _fd(lambda v: _pose(model, data, v, f"sole_{side}"), y), atol=1e-7)


def _with_foot_fixed(model, data, y0, stance):
    """y(q): the base that keeps the ``stance`` sole where it is at y0, for joints q
    (the base joints are a planar rigid transform: solved in closed form)."""
    target = _pose(model, data, y0, f"sole_{stance}")

    def y_of_q(q):
        x, z, psi = _pose(model, data, np.concatenate([[0.0, 0.0, 0.0], q]), f"sole_{stance}")
        phi = target[2] - psi
        c, s = np.cos(phi), np.sin(phi)
        base = [target[0] - (c * x + s * z), target[1] - (-s * x + c * z), phi]
        return np.concatenate([base, q])
    return y_of_q


@pytest.mark.parametrize("i", range(4))
def test_constrained_jacobians_match_finite_differences(params, link, i):
    """Eq. (24) and (27) against moving one joint while solving for the base that keeps
    the stance foot in place, eq. (23)."""
    model, data = link
    stance, y = _configurations(params)[i]
    y_of_q = _with_foot_fixed(model, data, y, stance)
    swing = "l" if stance == "r" else "r"
    fd_com = _fd(lambda q: _pose(model, data, y_of_q(q), "task"), y[3:], h=1e-5)
    fd_sf = _fd(lambda q: _pose(model, data, y_of_q(q), f"sole_{swing}"), y[3:], h=1e-5)
    np.testing.assert_allclose(st.constrained_com_jacobian(model, data, y, stance), fd_com, atol=1e-6)
    np.testing.assert_allclose(st.constrained_swing_foot_jacobian(model, data, y, stance), fd_sf, atol=1e-6)


# ---- stiffness against MuJoCo statics --------------------------------------------------------

class _Rig:
    """The MuJoCo robot with the ``welded`` feet welded to the world at posture y, gravity and
    contacts off, rotors (and optionally the swing leg's joints) locked by a huge armature.
    Static equilibria under a generalized force are found by Newton's method on MuJoCo's
    own forward dynamics (qacc = 0 on the free dofs, qvel = 0). Displacements are measured
    in the frame of the first welded sole, so the welds' residual softness (a rigid-body
    motion when one foot is welded) drops out; with both feet welded the welds are made
    stiff (2 ms, impedance 0.99)."""

    LOCKED_ARMATURE = 1e9   # [kg m^2]: a locked rotor does not move on this time scale

    def __init__(self, y, welded=("r",), lock_swing_leg=False):
        sim = CRunnerSim()
        sim.set_state(y[:3], y[3:])
        welds = ""
        for side in welded:
            foot = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, f"foot_link_{side}")
            relpose = " ".join(f"{v:.17g}" for v in [*sim.data.xpos[foot], *sim.data.xquat[foot]])
            welds += f'<weld body1="world" body2="foot_link_{side}" relpose="{relpose}"/>'
        xml = sim.xml.replace("</mujoco>", f"<equality>{welds}</equality></mujoco>")
        self.m = m = mujoco.MjModel.from_xml_string(xml)
        self.d = mujoco.MjData(m)
        m.opt.gravity[:] = 0.0
        m.opt.tolerance = 0.0   # the solver's tolerance scales with the (now huge) mean inertia: always iterate
        m.opt.disableflags |= (mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
                               | mujoco.mjtDisableBit.mjDSBL_REFSAFE)
        if len(welded) > 1:
            m.eq_solref[:] = [2e-3, 1.0]
            m.eq_solimp[:, :2] = 0.99
        side = "rl".index(welded[0])
        swing_dofs = sim.joint_dof[3:] if side == 0 else sim.joint_dof[:3]
        locked = list(sim.rotor_dof) + (list(swing_dofs) if lock_swing_leg else [])
        m.dof_armature[locked] = self.LOCKED_ARMATURE
        self.free = np.array([i for i in sim.link_dof if i not in locked])
        self.qpos0 = sim.data.qpos.copy()
        self.sim, self.stance_site = sim, sim.sole_site[side]
        self.swing_site = sim.sole_site[1 - side]
        self.trunk, self.pitch_dof = sim.trunk_body, sim.base_dof[2]

    def _qacc(self, qpos, qfrc):
        d = self.d
        d.qpos[:], d.qvel[:], d.qfrc_applied[:] = qpos, 0.0, qfrc
        mujoco.mj_forward(self.m, d)
        return d.qacc[self.free].copy()

    def equilibrium(self, qfrc):
        qpos = self.qpos0.copy()
        for _ in range(30):
            r = self._qacc(qpos, qfrc)
            if np.max(np.abs(r)) < 1e-9:     # [1/s^2]: a force error of ~1e-7 N against 1 N applied
                return qpos
            h = 1e-8
            J = np.column_stack([(self._qacc(qpos + h * np.eye(len(qpos))[i], qfrc) - r) / h for i in self.free])
            qpos[self.free] -= np.linalg.lstsq(J, r, rcond=None)[0]
        raise RuntimeError("static equilibrium not found")

    def _relative(self, qpos, site, point):
        """[x, z, pitch] of a point and angle in the stance sole frame."""
        self._qacc(qpos, 0.0)
        d = self.d
        R = d.site_xmat[self.stance_site].reshape(3, 3)
        rel = R.T @ (point(d) - d.site_xpos[self.stance_site])
        foot_pitch = np.arctan2(R[0, 2], R[0, 0])
        if site is None:                       # the task: CoM and trunk pitch
            angle = d.qpos[self.pitch_dof]
        else:
            Rs = d.site_xmat[site].reshape(3, 3)
            angle = np.arctan2(Rs[0, 2], Rs[0, 0])
        return np.array([rel[0], rel[2], angle - foot_pitch])

    def task(self, qpos):
        return self._relative(qpos, None, lambda d: d.subtree_com[self.trunk])

    def swing_foot(self, qpos):
        return self._relative(qpos, self.swing_site, lambda d: d.site_xpos[self.swing_site])

    def task_force(self, W):
        """Generalized force of a CoM force [f_x, f_z] and trunk moment about +y."""
        self._qacc(self.qpos0, 0.0)
        jac = np.zeros((3, self.m.nv))
        mujoco.mj_jacSubtreeCom(self.m, self.d, jac, self.trunk)
        J = np.vstack([jac[0], jac[2], np.eye(self.m.nv)[self.pitch_dof]])
        return J.T @ W

    def swing_foot_force(self, W):
        self._qacc(self.qpos0, 0.0)
        jac, jacr = np.zeros((3, self.m.nv)), np.zeros((3, self.m.nv))
        mujoco.mj_jacSite(self.m, self.d, jac, jacr, self.swing_site)
        return np.vstack([jac[0], jac[2], jacr[1]]).T @ W

    def measured_stiffness(self, force, displacement, scale=(1.0, 1.0, 0.1)):
        """K = C^-1, C column i from central differences of the equilibrium under +-W_i."""
        C = np.zeros((3, 3))
        for i, s in enumerate(scale):
            W = s * np.eye(3)[i]     # small: 1 N, 1 N, 0.1 N m
            plus, minus = (displacement(self.equilibrium(force(sign * W))) for sign in (1.0, -1.0))
            C[:, i] = (plus - minus) / (2 * s)
        return np.linalg.inv(C)


def _assert_stiffness_close(K_model, K_measured, rtol=0.05):
    """Every element within rtol of its measured value (all elements here are far from 0)."""
    rel = np.abs(K_model - K_measured) / np.abs(K_measured)
    assert np.all(rel < rtol), f"relative errors\n{rel}\nmodel\n{K_model}\nmeasured\n{K_measured}"


@pytest.mark.parametrize("swing_springs", [True, False])
def test_k_com_ssp_matches_mujoco_statics(params, link, springs, swing_springs):
    model, data = link
    y = st.typical_configuration(params)
    rig = _Rig(y, ("r",), lock_swing_leg=not swing_springs)
    K_measured = rig.measured_stiffness(rig.task_force, rig.task)
    K_model = st.k_com_ssp(model, data, y, springs, "r", swing_springs=swing_springs)
    _assert_stiffness_close(K_model, K_measured)


def test_k_swing_foot_matches_mujoco_statics(params, link, springs):
    model, data = link
    y = st.typical_configuration(params, "l")
    rig = _Rig(y, ("l",))
    K_measured = rig.measured_stiffness(rig.swing_foot_force, rig.swing_foot)
    _assert_stiffness_close(st.k_swing_foot(model, data, y, springs, "l"), K_measured)


def test_k_com_is_symmetric_positive_definite_and_mirrors(params, link, springs):
    model, data = link
    K_r = st.k_com_ssp(model, data, st.typical_configuration(params, "r"), springs, "r")
    K_l = st.k_com_ssp(model, data, st.typical_configuration(params, "l"), springs, "l")
    np.testing.assert_allclose(K_r, K_l, rtol=1e-9)
    np.testing.assert_allclose(K_r, K_r.T)
    assert np.all(np.linalg.eigvalsh(K_r) > 0)
    # the pitch compliance is the three stance springs in series (ROBOT-ESTIMATE.md)
    assert np.linalg.inv(K_r)[2, 2] == pytest.approx(np.sum(1 / springs[:3]), rel=1e-9)


def _double_support(params):
    base, q = double_support_pose(CRunnerSim(params), feet_x=(0.12, -0.12), hip_height_m=0.80)
    return np.concatenate([base, q])


def test_k_com_dsp_is_the_sum_of_the_legs(params, link, springs):
    model, data = link
    y = _double_support(params)
    K = st.k_com_dsp(model, data, y, springs)
    expected = sum(st.k_com_ssp(model, data, y, springs, s, swing_springs=False) for s in "rl")
    np.testing.assert_allclose(K, expected)


def test_k_com_closed_chain_matches_mujoco_statics(params, link, springs):
    """Both feet welded: the exact double-support stiffness (eq. (26) is its approximation)."""
    model, data = link
    y = _double_support(params)
    rig = _Rig(y, ("r", "l"))
    K_measured = rig.measured_stiffness(rig.task_force, rig.task)
    _assert_stiffness_close(st.k_com_dsp_closed_chain(model, data, y, springs), K_measured)


# ---- Cartesian mass and damping ---------------------------------------------------------------

def test_cartesian_mass_single_support_is_eq_29(params, link):
    """The constrained-inertia form equals (J_constr M_q^-1 J_constr^T)^-1 of eq. (29), M_q
    the link inertia expressed in the six joint rates with the stance foot fixed."""
    model, data = link
    for stance, y in _configurations(params):
        J = st.constrained_com_jacobian(model, data, y, stance)
        J_f = st.foot_jacobian(model, data, y, stance)
        T = np.vstack([-np.linalg.solve(J_f[:, :3], J_f[:, 3:]), np.eye(6)])   # y_dot = T q_dot
        M = pin.crba(model, data, y)
        M = np.triu(M) + np.triu(M, 1).T
        M_q = T.T @ M @ T
        expected = np.linalg.inv(J @ np.linalg.solve(M_q, J.T))
        np.testing.assert_allclose(st.cartesian_mass_com(model, data, y, stance), expected, rtol=1e-8)


def _damping_ratios(K, D, M):
    n = K.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    lam = scipy.linalg.eigvals(A)
    lam = lam[lam.imag > 0]                      # one of each complex pair
    return np.sort(-lam.real / np.abs(lam)), np.sort(np.abs(lam))


@pytest.mark.parametrize("stance,closed_chain", [("r", False), ("both", False), ("both", True)])
def test_modal_damping_gives_requested_ratio(params, link, springs, stance, closed_chain):
    model, data = link
    if stance == "both":
        y = _double_support(params)
    else:
        y = st.typical_configuration(params)
    K, D = st.intrinsic_com_impedance(model, data, y, springs, stance, xi=0.3, closed_chain=closed_chain)
    M = st.cartesian_mass_com(model, data, y, stance)
    zeta, omega = _damping_ratios(K, D, M)
    assert len(zeta) == 3
    np.testing.assert_allclose(zeta, 0.3, atol=1e-9)
    # the undamped natural frequencies are those of the generalized eigenproblem
    np.testing.assert_allclose(omega, np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True)), rtol=1e-9)


def test_modal_damping_per_mode_and_bad_input():
    rng = np.random.default_rng(5)
    A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    K, M = A @ A.T + 3 * np.eye(3), B @ B.T + np.eye(3)
    xi = np.array([0.1, 0.3, 0.7])
    D = st.modal_damping(K, M, xi)
    omega = np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True))
    zeta, wn = _damping_ratios(K, D, M)
    # damped frequencies omega sqrt(1 - xi^2) ascending match the modes in order
    np.testing.assert_allclose(zeta, np.sort(xi), atol=1e-9)
    np.testing.assert_allclose(wn, omega, rtol=1e-9)
    with pytest.raises(ValueError, match="K must be positive definite"):
        st.modal_damping(-K, M)
    with pytest.raises(ValueError, match="symmetric"):
        st.modal_damping(K + np.triu(np.ones((3, 3)), 1), M)
    with pytest.raises(ValueError, match="xi"):
        st.modal_damping(K, M, -0.1)


# ---- K_x,opt ---------------------------------------------------------------------------------

@pytest.mark.parametrize("s_rem", [0.03, 0.1, 0.18])
def test_k_x_opt_analytic_equals_numeric(s_rem):
    mass, h = 67.0, 0.853
    analytic = st.k_x_opt(mass, h)
    assert analytic == pytest.approx(mass * 9.81 / h)
    assert st.k_x_opt_numeric(mass, h, s_rem) == pytest.approx(analytic, rel=1e-6)
    w = st.w_max(analytic, mass, h, s_rem)
    assert w > st.w_max(0.8 * analytic, mass, h, s_rem) and w > st.w_max(1.25 * analytic, mass, h, s_rem)


def test_k_x_opt_of_the_typical_posture(params, link):
    model, data = link
    h = st.com_height(model, data, st.typical_configuration(params))
    k = st.k_x_opt(params.total_mass_kg, h)
    assert 650.0 < k < 850.0        # the paper: "approximately 700 N/m"


def test_bad_input_names_the_problem(params, link, springs):
    model, data = link
    y = st.typical_configuration(params)
    with pytest.raises(ValueError, match="y must be 9"):
        st.task_jacobian(model, data, y[:8])
    with pytest.raises(ValueError, match="stance"):
        st.k_com_ssp(model, data, y, springs, "x")
    with pytest.raises(ValueError, match="springs"):
        st.k_com_ssp(model, data, y, -springs)
    with pytest.raises(ValueError, match="com_height_m"):
        st.k_x_opt(67.0, 0.0)


# ---- biarticulation fit, eq. (35)-(37) --------------------------------------------------------

def test_biarticulation_fit_is_bounded_pd_and_beats_samples(params, link):
    from optimization.biarticulation import (K_COM_VAR_BOUNDS, K_VAR_BOUNDS, fit_biarticulation, k_com_var,
                                             k_var_matrix, project)
    model, data = link
    y = st.typical_configuration(params)
    J = st.constrained_com_jacobian(model, data, y, "r")
    k_x = st.k_x_opt(params.total_mass_kg, st.com_height(model, data, y))
    fit = fit_biarticulation([J], k_x)
    k = fit.k_leg
    p = [k[0, 0], k[1, 1], k[2, 2], k[0, 1], k[1, 2]]
    t = fit.k_com_target
    for v, (lo, hi) in zip(p + [t[1, 1], t[2, 2], t[1, 2]], K_VAR_BOUNDS + K_COM_VAR_BOUNDS):
        assert lo - 1e-6 <= v <= hi + 1e-6
    assert t[0, 0] == k_x and t[0, 1] == t[0, 2] == 0.0
    assert np.all(np.linalg.eigvalsh(k) > 0)
    np.testing.assert_allclose(fit.k_com[0], project(J, k))
    assert fit.residual == pytest.approx(np.linalg.norm(fit.k_com[0] - t))
    # no seeded feasible sample (nor the paper's K_opt with the best target) does better
    rng = np.random.default_rng(11)
    (lo, hi) = np.array(K_VAR_BOUNDS + K_COM_VAR_BOUNDS).T
    samples = [rng.uniform(lo, hi) for _ in range(300)] + [np.array([200, 200, 234, 141, 133, 2000, 282, 237.0])]
    for s in samples:
        k_s = k_var_matrix(*s[:5])
        if np.all(np.linalg.eigvalsh(k_s) > 0):
            assert np.linalg.norm(project(J, k_s) - k_com_var(k_x, *s[5:])) >= fit.residual
    # with plain SEA springs (no couplings) the projection is eq. (25) with swing springs
    diag = k_var_matrix(451.0, 560.0, 423.0, 0.0, 0.0)
    np.testing.assert_allclose(project(J, diag), st.k_com_ssp(model, data, y, st.joint_springs(params)), rtol=1e-9)


def test_biarticulation_bad_input():
    from optimization.biarticulation import fit_biarticulation
    with pytest.raises(ValueError, match="jacobians"):
        fit_biarticulation([np.zeros((3, 3))], 700.0)
    with pytest.raises(ValueError, match="k_x_opt_N_per_m"):
        fit_biarticulation([np.ones((3, 6))], -1.0)
