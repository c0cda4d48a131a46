"""The optional gait shaping of the walking OCP and ``crunner
gait-variants``: the shipped library is the default OCP of configs/ocp.yaml (the +-10 deg pitch
band and the link-torque margin); with the block off it is the paper's OCP, which the leaning
library made before the block (``variants/leaning_full.npz``) loads as; a trunk pitch band is
honoured on the fine grid; the command's JSON contract."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from crunner_gym.benchmark import PushProtocol, push_trial, trial_env
from crunner_gym.cli import main
from crunner_gym.config import ConfigError, from_mapping, load_yaml
from crunner_gym.errors import InputError
from crunner_gym.experiments.gait_variants import library_figures
from crunner_gym.paths import PRIMITIVE_LIBRARY, PRIMITIVE_LIBRARY_2D
from crunner_gym.primitives.library import PrimitiveLibrary
from crunner_gym.primitives.ocp_config import DEFAULT_OCP_YAML, OcpConfig, Shaping, load_ocp_config, parameterization
from crunner_gym.profiles import V4

PITCH_BAND_RAD = 0.1745      # the shipped gait's band (10 deg)


@pytest.fixture(scope="module")
def leaning() -> PrimitiveLibrary:
    """The library of the paper's OCP (no shaping), the default until 2026-12-20."""
    return PrimitiveLibrary(PRIMITIVE_LIBRARY.parent / "variants" / "leaning_full.npz")


def test_the_shipped_library_is_the_default_ocp(library, leaning):
    cfg = from_mapping(OcpConfig, library.meta["ocp"], "ocp")
    assert cfg == load_ocp_config()                # configs/ocp.yaml makes the shipped library
    assert cfg.shaping == Shaping(pitch_max_rad=PITCH_BAND_RAD) and cfg.margins.link_torque_fraction == 0.95
    par, shipped = parameterization(cfg), library.par
    assert (par.n_free, par.n_full) == (library.meta["n_free"], library.meta["n_full"])
    assert np.array_equal(par.S, shipped.S) and np.array_equal(par.shift, shipped.shift)
    assert np.array_equal(par.const, shipped.const)
    # the same parameters give the same step as stored
    i = int(np.argmin(np.abs(library.step_lengths - 0.15)))
    assert np.allclose(par.full(library.data["x"][i], library.step_lengths[i]), library.data["controls"][i])
    # a library made before the shaping block and the margin loads as the paper's OCP (all off)
    stored = leaning.meta["ocp"]
    assert "shaping" not in stored and "link_torque_fraction" not in stored["margins"]
    old = leaning.ocp_config
    assert old.shaping == Shaping() and not old.shaping.active and old.margins.link_torque_fraction == 1.0
    assert all(v == 0.0 for k, v in dataclasses.asdict(old.shaping).items() if k != "link_work_smoothing_W")
    # the rest of the OCP is the same (the wall-time cap aside)
    assert dataclasses.replace(old, shaping=cfg.shaping, margins=cfg.margins, ipopt=cfg.ipopt) == cfg


def test_the_paper_ocp_has_exactly_the_paper_constraints(leaning, library):
    pytest.importorskip("casadi")
    from optimization.ocp import GROUPS, WalkingOCP

    ocp = WalkingOCP(leaning.robot_params, leaning.ocp_config)
    assert ocp.groups == GROUPS
    lo, hi = ocp.solve_bounds(1.0)
    assert lo.shape == (36, len(ocp.t_solve))     # 6 + 6 + 6 + 6 + 5 + 5 + 2 rows per grid point
    b = ocp.true_bounds
    assert np.isinf([b.pitch_max_rad, b.com_z_half_range_m, b.f_z_total_max_N]).all()
    assert b.tau_max == leaning.robot_params.actuators.link_torque_max_Nm
    # the default: the same groups and the pitch band; the link torque planned to 95 % of its limit
    default = WalkingOCP(library.robot_params, library.ocp_config)
    assert default.groups == GROUPS + ("pitch_rad",)
    assert default.true_bounds.pitch_max_rad == PITCH_BAND_RAD
    assert default.true_bounds.tau_max == pytest.approx(0.95 * b.tau_max)


def test_shaping_bounds_are_checked_on_the_fine_grid(leaning):
    pytest.importorskip("casadi")
    from optimization.ocp import GROUPS, WalkingOCP

    library = leaning

    i = int(np.argmin(np.abs(library.step_lengths - 0.15)))
    controls = library.data["controls"][i]
    base, figs = WalkingOCP(library.robot_params, library.ocp_config).check(controls)
    cfg = dataclasses.replace(library.ocp_config, shaping=Shaping(pitch_max_rad=np.radians(10.0), com_z_range_m=0.02,
                                                                  normal_force_max_bw=1.3))
    ocp = WalkingOCP(library.robot_params, cfg)
    assert ocp.groups == GROUPS + ("pitch_rad", "com_z_m", "f_z_total_N")
    margins, figs2 = ocp.check(controls)
    assert {g: margins[g] for g in GROUPS} == base and figs2["cost"] == figs["cost"]
    e = library.primitive(library.step_lengths[i]).evaluate(ocp.t_check)
    weight = library.robot.model.total_mass * 9.81
    # the leaning gait leans 13-26 deg, its CoM moves 7 cm and the stance foot carries 1.9 m g
    assert margins["pitch_rad"] == pytest.approx(np.radians(10.0) - np.max(np.abs(e["y"][:, 2])), abs=1e-9)
    assert margins["pitch_rad"] < -0.2 and margins["com_z_m"] < -0.02
    assert margins["f_z_total_N"] == pytest.approx(1.3 * weight - e["wrench"][:, :, 1].sum(axis=1).max(), rel=1e-6)
    with pytest.raises(ConfigError):
        from_mapping(OcpConfig, {**load_yaml(DEFAULT_OCP_YAML), "shaping": {"normal_force_max_bw": 0.5}}, "ocp")


def test_the_normal_force_lower_bound_is_a_constraint_row_and_its_values_are_checked(leaning):
    pytest.importorskip("casadi")
    from optimization.ocp import GROUPS, WalkingOCP, constraint_bounds

    i = int(np.argmin(np.abs(leaning.step_lengths - 0.15)))
    cfg = dataclasses.replace(leaning.ocp_config, shaping=Shaping(normal_force_min_bw=0.3))
    ocp = WalkingOCP(leaning.robot_params, cfg)
    assert ocp.groups == GROUPS + ("f_z_total_N",)
    weight = leaning.robot.model.total_mass * 9.81
    lo, hi = constraint_bounds(ocp.true_bounds, cfg, ocp.t_check)["f_z_total_N"]
    assert np.all(lo == pytest.approx(0.3 * weight)) and np.all(np.isinf(hi))
    assert ocp.solve_bounds(0.98)[0][-1].min() == pytest.approx(0.3 * weight / 0.98)     # the solve's backoff raises it
    margins, _ = ocp.check(leaning.data["controls"][i])
    e = leaning.primitive(leaning.step_lengths[i]).evaluate(ocp.t_check)
    # the paper's optimum unloads the feet to ~0.1 m g in single support: the bound cuts it
    assert margins["f_z_total_N"] == pytest.approx(e["wrench"][:, :, 1].sum(axis=1).min() - 0.3 * weight, rel=1e-6)
    assert margins["f_z_total_N"] < 0.0
    assert Shaping(normal_force_min_bw=0.3).active and not Shaping().active
    with pytest.raises(ConfigError, match="normal_force_min_bw"):
        from_mapping(OcpConfig, {**load_yaml(DEFAULT_OCP_YAML), "shaping": {"normal_force_min_bw": 1.0}}, "ocp")


def test_ocp_set_overrides_dotted_keys():
    from crunner_gym.experiments.optimize import ocp_overrides

    base = load_yaml(DEFAULT_OCP_YAML)
    out = ocp_overrides(["shaping.pitch_max_rad=0", "guess.hip_height_m=0.82"], base)
    assert set(out) == {"shaping", "guess"}
    assert out["shaping"] == {**base["shaping"], "pitch_max_rad": 0}
    assert out["guess"]["hip_height_m"] == 0.82 and out["guess"]["lift_m"] == base["guess"]["lift_m"]
    assert base["shaping"]["pitch_max_rad"] == PITCH_BAND_RAD      # the base mapping is not changed
    from_mapping(OcpConfig, {**base, **out}, "ocp")
    with pytest.raises(InputError, match="KEY=VALUE"):
        ocp_overrides(["no_equals_sign"], base)
    with pytest.raises(InputError, match="not a block"):
        ocp_overrides(["shaping.pitch_max_rad.x=1"], base)


@pytest.mark.slow
def test_pitch_bound_is_active_in_a_solved_variant(leaning):
    pytest.importorskip("casadi")
    from optimization.ocp import WalkingOCP

    library = leaning

    bound = np.radians(10.0)
    cfg = dataclasses.replace(library.ocp_config, shaping=Shaping(pitch_max_rad=bound))
    ocp = WalkingOCP(library.robot_params, cfg)
    sol = ocp.solve(0.15)
    margins, figs = ocp.check(sol.controls)
    tol = cfg.grid.check_tol
    assert min(margins.values()) >= -tol, margins
    e = library.primitive_from_parameters(0.15, sol.x).evaluate(ocp.t_check)
    pitch = np.abs(e["y"][:, 2])
    assert pitch.max() <= bound + tol
    assert pitch.max() >= 0.95 * bound * sol.backoff      # the band is active: the free optimum leans 25 deg
    assert sol.cost > 0.999 * library.data["cost"][int(np.argmin(np.abs(library.step_lengths - 0.15)))]


def test_gait_variants_json_contract(capsys, library):
    assert main(["gait-variants", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["walked"] is False and len(res["libraries"]) == 1
    lib = res["libraries"][0]
    assert lib["n_entries"] == len(library.step_lengths) == len(lib["entries"])
    assert lib["feasible_step_m"] == [0.0, pytest.approx(float(library.step_lengths[-1]))]
    assert lib["shaping"] == dataclasses.asdict(Shaping(pitch_max_rad=PITCH_BAND_RAD))
    i = int(np.argmin(np.abs(library.step_lengths - 0.15)))
    assert lib["cost_at"] == pytest.approx(float(library.data["cost"][i]))
    keys = {"step_length_m", "cost", "peak_abs_pitch_deg", "com_z_excursion_m", "peak_f_z_bw", "peak_f_z_total_bw",
            "link_work_J", "link_work_per_joint_J", "mech_work_J", "cot_link_planned", "knee_min_deg"}
    for row, k, cost in zip(lib["entries"], library.step_lengths, library.data["cost"]):
        assert keys <= set(row) and row["step_length_m"] == pytest.approx(float(k))
        assert row["cost"] == pytest.approx(float(cost))
        assert 0.0 < row["com_z_excursion_m"] < 0.3 and 1.0 < row["peak_f_z_bw"] < 3.0
        assert row["link_work_J"] == pytest.approx(sum(row["link_work_per_joint_J"]))
        assert (row["cot_link_planned"] is None) == (k == 0.0)
    row = lib["entries"][i]
    tol_deg = np.degrees(library.ocp_config.grid.check_tol)
    assert 9.0 < row["peak_abs_pitch_deg"] <= 10.0 + tol_deg   # the shipped gait: at its 10 deg band at 0.15 m
    assert lib["peak_abs_pitch_deg"] == pytest.approx(max(r["peak_abs_pitch_deg"] for r in lib["entries"]))


@pytest.mark.parametrize("name, bound_bw", [("fzmin03", 0.3), ("fzmin05", 0.5)])
def test_the_normal_force_variants_hold_their_lower_bound_where_the_baseline_unloads(name, bound_bw):
    variants = Path(__file__).resolve().parent.parent / "optimization" / "data" / "variants"
    base, lib = (library_figures(variants / f"{n}.npz") for n in ("pitch10_margin", name))
    assert lib["shaping"]["normal_force_min_bw"] == bound_bw and base["shaping"]["normal_force_min_bw"] == 0.0
    assert [e["step_length_m"] for e in lib["entries"]] == [e["step_length_m"] for e in base["entries"]]
    # on the 1 ms grid every entry keeps the planned load (the solve's backoff keeps it a little above)
    assert min(e["min_f_z_total_bw"] for e in lib["entries"]) >= bound_bw - 1e-3
    assert min(e["min_f_z_total_bw"] for e in base["entries"]) < 0.1      # the paper's optimum all but unloads
    assert lib["cost_at"] > base["cost_at"]


@pytest.mark.slow
def test_the_full_normal_force_library_keeps_its_bound_and_lets_the_mpc_hold_a_touchdown_push():
    """``variants/fzmin03_full.npz``, the shipped library's procedure with f_z >= 0.3 m g: the
    shipped range of step lengths (0 - 0.375 m, 18 entries), every entry at its bound on the
    1 ms grid, and +25 N s pushed at the touchdown (phase 0.75 of the protocol's first pushed
    step), which the MPC on the shipped library does not hold, held on it (on profile v4, where
    the library was measured: with the default's held double support both hold it)."""
    path = PRIMITIVE_LIBRARY.parent / "variants" / "fzmin03_full.npz"
    lib, shipped = library_figures(path), library_figures(PRIMITIVE_LIBRARY)
    assert lib["shaping"]["normal_force_min_bw"] == 0.3 and shipped["shaping"]["normal_force_min_bw"] == 0.0
    ks, ks_shipped = ([e["step_length_m"] for e in x["entries"]] for x in (lib, shipped))
    assert (ks[0], ks[-1], len(ks)) == (ks_shipped[0], ks_shipped[-1], len(ks_shipped)) == (0.0, 0.375, 18)
    assert min(e["min_f_z_total_bw"] for e in lib["entries"]) >= 0.3 - 1e-3
    held = {}
    for library in (None, str(path)):
        env_id, kwargs = trial_env("mpc", PushProtocol(library=library, profile=V4))
        held[library] = push_trial(env_id, kwargs, 25.0, 0.75, 0, 0.1)["recovered"]
    assert held == {None: False, str(path): True}


@pytest.mark.slow
def test_the_2d_normal_force_library_keeps_its_bound_at_every_duration():
    """``variants/timing_fzmin03/``, ``crunner optimize --durations`` with f_z >= 0.3 m g: the
    shipped 2-D library's durations, every entry of every file at its bound on the 1 ms grid,
    each file's steps symmetric about 0 (the backward ones the forward ones reversed)."""
    folder = PRIMITIVE_LIBRARY.parent / "variants" / "timing_fzmin03"
    files = sorted(folder.glob("ssp_*.npz"))
    assert [f.name for f in files] == sorted(f.name for f in PRIMITIVE_LIBRARY_2D.glob("ssp_*.npz"))
    for f in files:
        lib = library_figures(f)
        ks = np.array([e["step_length_m"] for e in lib["entries"]])
        assert lib["shaping"]["normal_force_min_bw"] == 0.3
        assert min(e["min_f_z_total_bw"] for e in lib["entries"]) >= 0.3 - 1e-3, f.name
        np.testing.assert_allclose(np.sort(ks), np.sort(-ks), atol=1e-9)
