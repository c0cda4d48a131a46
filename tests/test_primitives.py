"""The walking primitives: the shipped library and one small solve (paper sec. IV).

Tolerances: constraints on the fine grid (10x the solve grid) within the OCP's
``check_tol`` (1e-6 in each constraint's unit: N, N m, rad, rad/s, m);
cyclicity to 1e-8; inverse dynamics against MuJoCo to 1e-6 (N, N m).
"""

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from crunner_gym.cli import main as cli_main
from crunner_gym.robot.sim import CRunnerSim
from crunner_gym.paths import PRIMITIVE_LIBRARY
from crunner_gym.primitives.library import LibraryFormatError, PrimitiveLibrary, read_library
from crunner_gym.primitives.reference import mirror
from optimization.library import generate
from optimization.ocp import GROUPS, InfeasibleStepError, WalkingOCP


RIGID_LIBRARY = PRIMITIVE_LIBRARY.with_name("primitives_rigid.npz")   # the rigid comparison (crunner rigid-compare)


@pytest.fixture(scope="module")
def lib(library):
    return library


@pytest.fixture(scope="module")
def ocp(lib):
    return WalkingOCP(lib.robot_params, lib.ocp_config)


@pytest.fixture(scope="module", params=[PRIMITIVE_LIBRARY, RIGID_LIBRARY], ids=["sea", "rigid"])
def shipped(request):
    """Each shipped library (SEA and rigid) with its OCP (NumPy checks only)."""
    lib = PrimitiveLibrary(request.param)
    return lib, WalkingOCP(lib.robot_params, lib.ocp_config)


def test_library_covers_the_speed_range(lib):
    ks = lib.step_lengths
    assert ks[0] == 0.0 and np.all(np.diff(ks) > 0)
    assert ks[-1] >= 0.35 - 1e-9, f"largest feasible step {ks[-1]} m < 0.35 m"


def test_every_shipped_primitive_satisfies_every_constraint_on_the_fine_grid(shipped):
    lib, ocp = shipped
    tol = lib.ocp_config.grid.check_tol
    assert len(ocp.t_check) - 1 == lib.ocp_config.grid.check_refinement * (len(ocp.t_solve) - 1)
    for i, k in enumerate(lib.step_lengths):
        margins, figs = ocp.check(lib.data["controls"][i])
        assert set(margins) == set(ocp.groups) and set(GROUPS) <= set(margins)   # + the library's shaping
        worst = min(margins.values())
        assert worst >= -tol, f"k={k}: {margins}"
        assert abs(max(0.0, -worst) - lib.data["max_violation"][i]) < 1e-9
        assert abs(figs["cost"] - lib.data["cost"][i]) <= 1e-9 * figs["cost"]


def _mirror_state(s, i, k):
    """Next step's start from this step's end: legs swapped, x shifted back by k."""
    out = {}
    for key in ("y", "dy", "ddy"):
        v = mirror(s[key][i])
        if key == "y":
            v[0] -= k
        out[key] = v
    for key in ("tau", "dtau", "theta", "dtheta", "tau_m"):
        out[key] = np.concatenate([s[key][i][3:], s[key][i][:3]])
    out["wrench"] = s["wrench"][i][::-1]
    return out


def test_cyclic_in_positions_velocities_accelerations_torques_and_motor_side(shipped):
    lib, _ = shipped
    for k in lib.step_lengths:
        prim = lib.primitive(k)
        T = prim.duration_s
        s = prim.evaluate(np.array([0.0, T]))
        end = _mirror_state(s, 1, k)
        for key in ("y", "dy", "ddy", "tau", "dtau", "theta", "dtheta", "tau_m", "wrench"):
            np.testing.assert_allclose(end[key], s[key][0], atol=1e-8, err_msg=f"k={k} {key}")


def test_motor_torque_continuous_at_touchdown_and_knots(lib):
    """No jump at the spline knots (touch-down t_ssp among them): a jump would be O(1 N m),
    a continuous change over 2e-9 s is below 1e-3 (rates < 5e5 per s)."""
    prim = lib.primitive(lib.step_lengths[-1])
    eps = 1e-9
    knots = np.arange(1, int(round(prim.duration_s / 0.05))) * 0.05
    s_lo, s_hi = prim.evaluate(knots - eps), prim.evaluate(knots + eps)
    for key in ("tau", "dtau", "theta", "dtheta", "tau_m", "wrench"):
        assert np.max(np.abs(s_hi[key] - s_lo[key])) < 1e-3, key


def test_inverse_dynamics_equals_mujoco_rigid_body_terms(shipped):
    lib, _ = shipped
    sim = CRunnerSim(lib.robot_params)
    m, d = sim.model, sim.data
    L = sim.link_dof
    M = np.zeros((m.nv, m.nv))
    jac, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    worst = 0.0
    for k in (lib.step_lengths[0], lib.step_lengths[-1]):
        prim = lib.primitive(k)
        s = prim.evaluate(np.linspace(0.0, prim.duration_s, 33))
        for i in range(len(s["t"])):
            # rotors locked to their links (zero relative speed), as in the reduced link model
            sim.set_state(s["y"][i][:3], s["q"][i], s["theta"][i], s["dy"][i][:3], s["dq"][i], np.zeros(6))
            mujoco.mj_fullM(m, d, M)
            lhs = M[np.ix_(L, L)] @ s["ddy"][i] + d.qfrc_bias[L]
            for side, site in enumerate(sim.sole_site):
                mujoco.mj_jacSite(m, d, jac, jacr, site)
                J = np.vstack([jac[0], jac[2], jacr[1]])[:, L]
                lhs = lhs - J.T @ s["wrench"][i][side]
            worst = max(worst, np.max(np.abs(lhs - np.concatenate([np.zeros(3), s["tau"][i]]))))
    assert worst < 1e-6, worst


def test_motor_side_follows_eq_3(shipped):
    """theta = q + K^-1 tau, theta-dot = q-dot + K^-1 tau-dot; K^-1 = 0 for the rigid robot."""
    lib, ocp = shipped
    rigid = lib.ocp_config.actuation == "rigid"
    assert rigid == ("rigid" in lib.path.name)
    compliance = np.zeros(6) if rigid else 1.0 / ocp.robot.stiffness
    prim = lib.primitive(lib.step_lengths[-1])
    s = prim.evaluate(np.linspace(0.0, prim.duration_s, 17))
    np.testing.assert_allclose(s["theta"], s["q"] + s["tau"] * compliance, atol=1e-12)
    np.testing.assert_allclose(s["dtheta"], s["dq"] + s["dtau"] * compliance, atol=1e-10)


def test_sample_protocol_matches_evaluate(lib):
    prim = lib.primitive(lib.step_lengths[1])
    for t in (0.0, 0.123, 0.4567, prim.duration_s):
        a, b = prim.sample(t), prim.evaluate(t)
        np.testing.assert_allclose(a.y, b["y"][0], atol=1e-12)
        np.testing.assert_allclose(a.wrenches, b["wrench"][0], atol=1e-9)


def test_primitive_evaluation_needs_no_casadi():
    code = ("import sys; sys.modules['casadi'] = None\n"
            "from crunner_gym.primitives.library import PrimitiveLibrary\n"
            "lib = PrimitiveLibrary(); p = lib.primitive(lib.step_lengths[-1])\n"
            "print(p.evaluate([0.0, 0.3])['tau_m'].shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "(2, 6)" in out.stdout


def test_cli_lists_and_samples(lib, capsys):
    assert cli_main(["primitives", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert [e["step_length_m"] for e in listing["entries"]] == list(lib.step_lengths)
    assert all({"step_length_m", "cost", "max_violation"} <= set(e) for e in listing["entries"])
    k = float(lib.step_lengths[-1])
    assert cli_main(["primitives", "--sample", str(k), "--dt", "0.01", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert len(s["t"]) == 81 and np.array(s["wrench"]).shape == (81, 2, 3)
    for key in ("q", "dq", "ddq", "tau", "theta", "dtheta", "tau_m"):
        assert np.array(s[key]).shape == (81, 6)


def test_unknown_step_length_and_bad_times_are_clear_errors(lib):
    with pytest.raises(ValueError, match="no primitive with step length"):
        lib.primitive(0.0123)
    with pytest.raises(ValueError, match="sample times"):
        lib.primitive(0.0).evaluate([-0.1])


def test_corrupt_library_files_are_rejected(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(LibraryFormatError, match="not a readable primitive library"):
        read_library(bad)
    with pytest.raises(LibraryFormatError, match="no primitive library .made by .crunner optimize"):
        read_library(tmp_path / "missing.npz")
    meta, data = read_library(PRIMITIVE_LIBRARY)
    meta["version"] = 999
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, metadata=np.array(json.dumps(meta)), **data)
    with pytest.raises(LibraryFormatError, match="version 999"):
        read_library(wrong)
    meta["version"] = 1
    data["cost"] = data["cost"][:-1]
    np.savez(wrong, metadata=np.array(json.dumps(meta)), **data)
    with pytest.raises(LibraryFormatError, match="one row per entry"):
        read_library(wrong)


def test_infeasible_request_raises_typed_error_and_writes_nothing(tmp_path, ocp):
    with pytest.raises(InfeasibleStepError) as err:
        ocp.solve(1.5)
    assert "leg_reach_m" in err.value.violations and "1.500 m infeasible" in str(err.value)
    with pytest.raises(ValueError, match="step length"):
        ocp.solve(float("nan"))
    out = tmp_path / "lib.npz"
    res = generate([1.5], out, workers=1, progress=False)
    assert res["written"] is None and 1.5 in res["infeasible"] and not out.exists()


@pytest.mark.slow
def test_resolving_a_shipped_primitive_reproduces_it(lib, ocp):
    """One small solve: the first grid entry (cold-started in the generation too)."""
    k = float(lib.step_lengths[0])
    sol = ocp.solve(k)
    assert sol.max_violation <= lib.ocp_config.grid.check_tol
    assert abs(sol.cost - lib.data["cost"][0]) <= 0.01 * lib.data["cost"][0]


def test_single_support_closed_form_equals_least_squares_at_alpha_one():
    """walking_step(alpha=None), used by the OCP in single support, against eq. (9) with alpha = 1."""
    from crunner_gym.primitives.jet import Jet
    from crunner_gym.primitives.parameterization import walking_step
    ocp = WalkingOCP()
    t = np.linspace(0.0, ocp.cfg.timing.ssp_s, 25)
    x = ocp.initial_guess(0.2)
    base, swing, _ = ocp.par.jets(ocp.par.full(x, 0.2), t)
    one = Jet([np.ones_like(t), 0 * t, 0 * t])
    a, b = walking_step(ocp.robot, base, swing, None), walking_step(ocp.robot, base, swing, one)
    for i in range(6):
        for order in range(3):
            np.testing.assert_allclose(a["tau"][i].deriv(order), b["tau"][i].deriv(order), atol=1e-7)
    for side in range(2):
        for j in range(3):
            np.testing.assert_allclose(a["W"][side][j].c[0], b["W"][side][j].c[0], atol=1e-7)


def test_projector_ties_hold_for_any_parameters():
    """Eq. (12)-(13) and cyclicity by construction: random free parameters, k = 0.3 m."""
    par = WalkingOCP().par
    rng = np.random.default_rng(3)
    k, T, d = 0.3, par.duration_s, par.degree
    base, swing, alpha = par.split(par.full(rng.normal(size=par.n_free), k))
    sp = par.spline
    for nu in range(d):                                  # base: derivatives 0..d-1 repeat, x shifted
        B0, BT = sp.basis(0.0, nu), sp.basis(T, nu)
        tol = 1e-13 * np.abs(B0).sum() * np.abs(base).max()   # round-off of (d / h)^nu-sized sums
        np.testing.assert_allclose(BT @ base - B0 @ base, [[k if nu == 0 else 0.0, 0.0, 0.0]], atol=tol)
        np.testing.assert_allclose(B0 @ swing, [[-k if nu == 0 else 0.0, 0.0, 0.0]], atol=tol)  # H_start
    t_dsp = np.linspace(par.ssp_s, T, 9)                 # fixed at H_DSP through double support
    np.testing.assert_allclose(sp.basis(t_dsp, 0) @ swing, np.tile([k, 0.0, 0.0], (9, 1)), atol=1e-12)
    np.testing.assert_allclose(sp.basis(t_dsp, 1) @ swing, 0.0, atol=1e-9)
    a = par.alpha_spline
    for nu, (start, end) in enumerate([(1.0, 0.0), (0.0, 0.0), (0.0, 0.0)]):
        assert abs((a.basis(par.ssp_s, nu) @ alpha)[0] - start) < 1e-9
        assert abs((a.basis(T, nu) @ alpha)[0] - end) < 1e-9


@pytest.mark.slow
def test_rigid_compare_replays_both_libraries(capsys):
    """`crunner rigid-compare` end to end, briefly (the 6-12 s figures are in the closing note)."""
    assert cli_main(["rigid-compare", "--rigid-library", str(RIGID_LIBRARY), "--duration", "0.3", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["sea"]["actuation"] == "sea" and res["rigid"]["actuation"] == "rigid"
    assert all(r["walked"] for r in res["sea"]["runs"])        # 0.3 s: every SEA primitive stays up


def test_break_refinement_bisects_the_jump_from_both_neighbours(tmp_path, monkeypatch):
    """generate(refine_breaks=2) with the solver replaced by a two-branch family: each round
    solves the midpoint of the jump warm-started from either side and keeps the cheaper."""
    import optimization.library as library
    from crunner_gym.primitives.ocp_config import DEFAULT_OCP_YAML

    ocp = library.make_ocp(library.load_yaml(library.DEFAULT_ROBOT_YAML), library.load_yaml(DEFAULT_OCP_YAML))
    n_free, n_full = ocp.par.n_free, ocp.par.n_full
    calls = []

    def fake_run(runner, chains, results, failures):
        for label, ks, x0 in chains:
            calls.append((label, list(ks), None if x0 is None else float(x0[0])))
            for k in ks:
                branch = 0.0 if x0 is None else x0[0] > 5.0           # a warm start stays on its branch
                upper = k > 0.33 if x0 is None else branch
                x = np.full(n_free, k + (10.0 if upper else 0.0))
                cost = 1.0 + k + (0.01 if upper == (k < 0.33) else 0.0)   # the other branch: dearer
                sol = {"step_length_m": k, "x": x, "controls": np.zeros(n_full), "cost": cost,
                       "max_violation": 0.0, "margins": {g: 0.0 for g in GROUPS},
                       "peaks": {p: 0.5 for p in ("tau", "tau_m", "dtheta")}, "iterations": 1,
                       "solve_time_s": 0.0, "backoff": 0.98}
                if k not in results or cost < results[k][1]["cost"]:
                    results[k] = (label, sol)
        return []

    monkeypatch.setattr(library, "run_chains", fake_run)
    out = library.generate(np.round(np.arange(0.0, 0.451, 0.05), 6), tmp_path / "lib.npz", progress=False,
                           bidirectional=True, refine_breaks=2)
    refined = [(label, ks) for label, ks, _ in calls if label.startswith("refine")]
    assert refined == [("refine-up", [0.325]), ("refine-down", [0.325]),
                       ("refine-up", [0.3375]), ("refine-down", [0.3375])]
    assert out["sweep"]["0.32500"] == "refine-up" and out["sweep"]["0.33750"] == "refine-down"
    assert read_library(tmp_path / "lib.npz")[1]["step_length_m"].size == 12


def test_optimize_refuses_workers_without_one_way_and_negative_refinement():
    with pytest.raises(SystemExit, match="--one-way"):
        cli_main(["optimize", "--workers", "2", "--json"])
    with pytest.raises(SystemExit, match="--refine-breaks >= 0"):
        cli_main(["optimize", "--refine-breaks", "-1", "--json"])


def test_the_shipped_data_is_where_crunner_gym_paths_says():
    from crunner_gym import paths

    assert paths.PRIMITIVE_LIBRARY.is_file() and len(list(paths.PRIMITIVE_LIBRARY_2D.glob("ssp_*.npz"))) >= 2
    for folder in (paths.GENERATORS / "gp", paths.GENERATORS / "nn",
                   *(paths.GENERATORS_2D / kind for kind in ("linear", "gp", "nn"))):
        assert (folder / "meta.json").is_file() and (folder / "arrays.npz").is_file(), folder
    assert paths.HELDOUT.is_file() and paths.HELDOUT_2D.is_file() and paths.POLICY.is_dir()
    assert (paths.CONFIG_DIR / "ocp.yaml").is_file()
