"""The shipped learned generators (learning/data) on the shipped library (paper sec. IV, ref. [4]).

Tolerances: training points reproduced within each model's stated ``train_tol_std``
(largest error in units of each parameter's standard deviation over the library);
save/load and retraining with the fixed seed reproduce predictions exactly / to 1e-9.
"""

import json

import numpy as np
import pytest

from crunner_gym.cli import main
from crunner_gym.primitives.generators import choose_n_components
from learning.dataset import PrimitiveDataset
from crunner_gym.paths import GENERATORS as DATA_DIR
from learning.evaluation import MIN_HELDOUT, heldout_step_lengths, load_heldout
from crunner_gym.primitives.generators import OutOfRangeError, load_generator
from crunner_gym.primitives.source import PrimitiveSource

LEARNED = ("gp", "nn")
OFF_GRID_M = np.array([0.0125, 0.175, 0.3625])


@pytest.fixture(scope="module")
def lib(library):
    return library


@pytest.fixture(scope="module")
def data(lib):
    return PrimitiveDataset.from_library(lib)


@pytest.mark.parametrize("kind", LEARNED)
def test_shipped_generator_reproduces_the_library_within_its_tolerance(kind, data):
    gen = load_generator(DATA_DIR / kind)
    assert gen.info["library_fingerprint"] == data.fingerprint, "trained on another library: run `crunner learn`"
    assert gen.n_components == choose_n_components(data.x)
    np.testing.assert_array_equal(gen.X_train[:, 0], data.step_length_m)
    np.testing.assert_array_equal(gen.breaks_m, data.breaks_m)      # one model per branch of the optima
    err = np.abs(gen.predict(data.step_length_m) - data.x) / data.x.std(axis=0)
    assert err.max() <= gen.train_tol_std, f"{kind}: {err.max():.2e} std"


@pytest.mark.parametrize("kind", LEARNED)
def test_save_load_round_trip_is_exact(kind, tmp_path):
    gen = load_generator(DATA_DIR / kind)
    again = load_generator(gen.save(tmp_path / kind))
    np.testing.assert_array_equal(again.predict(OFF_GRID_M), gen.predict(OFF_GRID_M))
    assert again.info == gen.info and again.k_range() == gen.k_range()


def test_out_of_range_step_length_is_a_clear_error_and_the_source_clamps(lib):
    gen = load_generator(DATA_DIR / "gp")
    lo, hi = gen.k_range()
    with pytest.raises(OutOfRangeError, match=r"outside the trained range \[0.0000, 0.3750\] m"):
        gen.predict(hi + 0.01)
    source = PrimitiveSource(lib, generator=DATA_DIR / "gp")       # a saved folder serves directly
    prim = source(hi + 0.01)
    assert source.clamped == 1 and prim.step_length_m == pytest.approx(hi)
    mid = source(0.2123)
    assert mid.step_length_m == pytest.approx(0.212)                  # 1 mm resolution
    assert source.clamped == 1


def test_a_generator_of_another_library_is_refused(lib, tmp_path):
    gen = load_generator(DATA_DIR / "gp")
    gen.save(tmp_path / "gp", info={"library_fingerprint": "0000000000000000"})
    with pytest.raises(ValueError, match="trained on library 0000000000000000"):
        PrimitiveSource(lib, generator=tmp_path / "gp")


def test_violation_fractions_are_zero_on_the_shipped_optima(lib):
    from learning.evaluation import violation_fractions
    from optimization.ocp import WalkingOCP

    ocp = WalkingOCP(lib.robot_params, lib.ocp_config)
    for controls in lib.data["controls"]:
        fractions = violation_fractions(ocp, controls)
        assert set(fractions) == set(ocp.check(controls)[0])
        assert max(fractions.values()) < 1e-6


@pytest.mark.slow
def test_learn_retrains_the_shipped_generators(tmp_path, capsys):
    assert main(["learn", "--models", str(tmp_path), "--no-progress", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    for kind in LEARNED:
        assert res[kind]["train_max_err_std"] <= res[kind]["train_tol_std"]
        shipped, retrained = load_generator(DATA_DIR / kind), load_generator(tmp_path / kind)
        # the GP's fit is exact arithmetic; the network's 3000 Adam epochs amplify the float
        # differences between CPUs (AVX2 / AVX-512 kernels): on another CPU than the one that
        # trained it the retrained network was 0.04 std of the parameters away (same seed)
        atol = 1e-9 if kind == "gp" else 0.1 * shipped.P_train.std(axis=0)
        err = np.abs(retrained.predict(OFF_GRID_M) - shipped.predict(OFF_GRID_M))
        assert np.all(err <= atol), (kind, float(np.max(err - atol)))


@pytest.mark.slow
def test_evaluate_on_the_cached_heldout_set_prints_the_contract(lib, data, capsys):
    heldout = load_heldout(data)
    assert not np.isin(np.round(heldout["step_length_m"], 9), np.round(lib.step_lengths, 9)).any()
    assert main(["learn", "--evaluate", "--no-progress", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    for model in ("gp", "nn", "interp"):
        r = res[model]
        assert set(r) >= {"param_rmse", "joint_rmse_rad", "cost_increase_pct", "max_violation_pct",
                          "predict_ms", "size_bytes"}
        assert np.isfinite([r["param_rmse"], r["joint_rmse_rad"], r["cost_increase_pct"],
                            r["max_violation_pct"]]).all()
        assert r["size_bytes"] > 0 and r["predict_ms"] > 0
    np.testing.assert_allclose(res["heldout_step_length_m"], heldout["step_length_m"])
    # the README's claim, the acceptance: on the >= 20 re-optimized held-out steps the GP's
    # worst cost increase is <= 2 % and its worst constraint violation <= 5 % of a limit
    assert len(heldout["step_length_m"]) >= 20
    assert res["gp"]["cost_increase_pct"] <= 2.0 and res["gp"]["max_violation_pct"] <= 5.0


@pytest.mark.slow
def test_the_correction_drives_a_violated_contact_row_to_its_bound(data):
    """The network's held-out step at 0.26875 m violates a contact row of eq. (6) by ~65 % of its
    limit; the SQP correction's soft rows bring it within the 5 % bar at a cost within 2 % of
    the re-optimized optimum (at the cost's own scale the quadratic program traded that row
    for cost and stopped at ~35 %)."""
    from learning.correction import Correction, correct
    from learning.evaluation import violation_fractions

    heldout = load_heldout(data)
    i = int(np.argmin(np.abs(heldout["step_length_m"] - 0.26875)))
    k = float(heldout["step_length_m"][i])
    ocp = data.ocp(float(heldout["ssp_s"][i]))

    def figures(x):
        controls = ocp.par.full(x, k)
        return (100 * max(violation_fractions(ocp, controls).values()),
                100 * (ocp.check(controls)[1]["cost"] / heldout["cost"][i] - 1))

    x0 = load_generator(DATA_DIR / "nn").predict(k)
    fixed = correct(ocp, k, x0, data.x.std(axis=0), Correction())
    before, after = figures(x0), figures(fixed.x)
    assert before[0] > 50.0
    assert after[0] <= 5.0 and abs(after[1]) <= 2.0


@pytest.mark.slow
def test_leave_one_out_of_the_library_by_interpolation(lib, data):
    """Model selection without a held-out set: the interior entries, each predicted by linear
    interpolation (between the library's breaks) from the others."""
    from learning.evaluation import leave_one_out
    from learning.generators import make_generator

    res = leave_one_out(lambda: make_generator("linear", n_components=data.n_components()), data)
    ks = res["per_step"]["step_length_m"]
    assert lib.step_lengths[0] not in ks and lib.step_lengths[-1] not in ks and len(ks) >= len(lib.step_lengths) - 4
    assert abs(res["cost_increase_pct_median"]) < 0.5           # a left-out optimum is nearly recovered
    assert np.all(np.isfinite(res["per_step"]["max_violation_pct"]))


def test_heldout_step_lengths_are_midpoints_and_at_least_twenty(lib):
    grid = np.arange(21) * 0.025                       # 21 entries: the 20 midpoints
    np.testing.assert_allclose(heldout_step_lengths(grid), grid[:-1] + 0.0125)
    ks = lib.step_lengths                               # 18 entries: 17 intervals, 3 of them quartered
    h = heldout_step_lengths(ks)
    assert len(ks) < MIN_HELDOUT + 1 and len(h) == MIN_HELDOUT and np.all(np.diff(h) > 0)
    inside = np.searchsorted(ks, h)
    assert np.all((inside > 0) & (inside < len(ks))) and not np.isin(h, ks).any()
    assert np.bincount(inside, minlength=len(ks))[1:].min() >= 1     # every interval keeps a point
    np.testing.assert_allclose(heldout_step_lengths([0.0, 0.1]), [0.025, 0.075])



class _HeldOutStandIn:
    """The OCP with its solve replaced: every step feasible, x = x0 + k, cost 1 + k^2 except
    from a warm start below 0.2 m (cost 9), solve time 0.5 s."""

    def __init__(self, n_full):
        self.n_full = n_full

    def solve(self, k, x0=None):
        from optimization.ocp import StepSolution

        cost = 9.0 if float(np.asarray(x0)[-1]) < 0.2 else 1.0 + k * k
        return StepSolution(k, np.asarray(x0) + k, np.zeros(self.n_full), cost, 3, 0.5, "Solve_Succeeded", 0.0,
                            {}, {}, 1.0)


def test_heldout_solve_keeps_the_cheaper_warm_start_and_writes_a_loadable_cache(lib, data, tmp_path, monkeypatch):
    """Over one duration: each held-out step length from both library neighbours, the cheaper
    optimum kept (the lower neighbour's on a tie), in the cache format that loads back."""
    import optimization.library as optimization_library
    from crunner_gym.sweep import SweepOptions
    from learning.evaluation import heldout_targets, save_heldout, solve_heldout

    # the last parameter stands for the warm start's step length (visible in the stand-in's cost)
    x = np.c_[data.x[:, :-1], data.step_length_m]
    data = type(data)(**{**data.__dict__, "x": x})
    monkeypatch.setattr(optimization_library, "make_ocp", lambda r, o: _HeldOutStandIn(lib.par.n_full))
    targets = heldout_targets(data)
    assert len(targets) == 2 * len(heldout_step_lengths(data.step_length_m))
    out = solve_heldout(data, progress=False, sweep=SweepOptions(workers=1, progress=False))
    assert not out["failed"] and not out["infeasible"]
    np.testing.assert_allclose(out["step_length_m"], heldout_step_lengths(data.step_length_m))
    below = data.step_length_m[np.searchsorted(data.step_length_m, out["step_length_m"]) - 1]
    above = data.step_length_m[np.searchsorted(data.step_length_m, out["step_length_m"])]
    # the upper neighbour where only it starts at 0.2 m or more (cheaper); on a tie the lower one's
    upper_wins = (below < 0.2) & (above >= 0.2)
    assert upper_wins.any() and not upper_wins.all()
    np.testing.assert_allclose(out["warm_start"], np.where(upper_wins, above, below))
    np.testing.assert_allclose(out["x"][:, -1], out["warm_start"] + out["step_length_m"])
    path = save_heldout(out, data, tmp_path / "heldout.npz")
    np.testing.assert_array_equal(load_heldout(data, path)["cost"], out["cost"])
