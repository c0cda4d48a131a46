"""The generators over step length x step duration: the NumPy
prediction equal to the fitted scikit-learn / torch models, save and load, the domain, the
shipped models at the library's grid points and on the cached 2-D held-out pairs."""

import json

import numpy as np
import pytest

from crunner_gym.primitives.generators import KINDS, CorruptModelError, OutOfRangeError, break_curves, load_generator
from crunner_gym.primitives.ocp_config import parameterization, with_ssp
from learning.generators import make_generator
from crunner_gym.paths import GENERATORS_2D, HELDOUT_2D, PRIMITIVE_LIBRARY_2D
from learning.dataset import PrimitiveDataset
from learning.evaluation import evaluate, heldout_pairs, load_heldout

DURATIONS = (0.4, 0.5, 0.6)


def _synthetic(breaks=False):
    """x(k, ssp) smooth in both, with a jump across k = 0.1 + 0.1 (ssp - 0.4) when ``breaks``."""
    K, S, P = [], [], []
    for d in DURATIONS:
        for k in np.round(np.arange(-0.2, 0.301, 0.05), 6):
            jump = 1.0 if breaks and k > 0.1 + 0.1 * (d - 0.4) else 0.0
            K.append(k), S.append(d), P.append([np.sin(3 * k) + d + jump, k * d, np.cos(k + d), 0.1 * k])
    curves = break_curves(np.array(DURATIONS), [[0.125 + 0.1 * (d - 0.4)] for d in DURATIONS]) if breaks else None
    return np.array(K), np.array(S), np.array(P), curves


FAST = {"linear": {}, "gp": {}, "nn": {"epochs": 200, "hidden": 32}}


@pytest.mark.parametrize("kind", KINDS)
def test_numpy_prediction_is_the_fitted_model_and_survives_save_and_load(kind, tmp_path):
    K, S, P, curves = _synthetic(breaks=True)
    gen = make_generator(kind, n_components=4, seed=0, **FAST[kind]).fit(K, P, curves, ssp_s=S)
    k, s = np.array([-0.175, 0.025, 0.125, 0.275]), np.array([0.45, 0.55, 0.42, 0.6])
    if kind != "linear":
        np.testing.assert_allclose(gen.predict(k, s), gen.predict_fitted(k, s), rtol=0, atol=1e-10)
    loaded = load_generator(gen.save(tmp_path / kind, info={"note": "x"}))
    np.testing.assert_array_equal(loaded.predict(k, s), gen.predict(k, s))
    assert loaded.info == {"note": "x"} and loaded.kind == kind
    scale = P.std(axis=0)
    assert np.max(np.abs(gen.predict(K, S) - P) / scale) <= max(gen.train_tol_std, 1e-9)
    assert gen.predict(0.0, 0.5).shape == (4,)


def test_branches_follow_the_break_curves():
    """Across the jump the baseline keeps each branch's own values: a point just above the curve
    at 0.45 s is predicted from the upper branch (+1), just below from the lower."""
    K, S, P, curves = _synthetic(breaks=True)
    gen = make_generator("linear", n_components=4).fit(K, P, curves, ssp_s=S)
    s = 0.45
    k_break = 0.125 + 0.1 * (s - 0.4)
    below, above = gen.predict(k_break - 0.01, s)[0], gen.predict(k_break + 0.01, s)[0]
    assert above - below > 0.9
    with pytest.raises(ValueError, match="same number of branch breaks"):
        break_curves(np.array(DURATIONS), [[0.1], [], [0.1]])


def test_domain_and_corrupt_folders_are_named_errors(tmp_path):
    K, S, P, _ = _synthetic()
    gen = make_generator("linear", n_components=4).fit(K[S < 0.55], P[S < 0.55], ssp_s=S[S < 0.55])
    with pytest.raises(OutOfRangeError, match="duration"):
        gen.predict(0.0, 0.55)
    with pytest.raises(OutOfRangeError, match="step length"):
        gen.predict(0.35, 0.45)
    assert gen.k_range(0.45) == pytest.approx((-0.2, 0.3))
    folder = gen.save(tmp_path / "g")
    meta = json.loads((folder / "meta.json").read_text())
    (folder / "meta.json").write_text(json.dumps({**meta, "format_version": 99}))
    with pytest.raises(CorruptModelError, match="unknown kind/version"):
        load_generator(folder)
    with pytest.raises(CorruptModelError, match="cannot read"):
        load_generator(tmp_path / "missing")


# ---- the shipped models -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def data():
    return PrimitiveDataset.from_library(PRIMITIVE_LIBRARY_2D)


@pytest.mark.parametrize("kind", KINDS)
def test_shipped_timing_generators_reproduce_the_library_at_its_grid_points(kind, data):
    """The linear baseline and the GP to their tolerance. The NN does not (README): on the 116
    entries of the 0.05 s grid its worst training error is 0.155 std of a parameter (3000
    epochs; 12000 gave 0.064), against its 0.01; the 65 entries of the first grid it fitted."""
    gen = load_generator(GENERATORS_2D / kind)
    assert gen.info["timing_fingerprint"] == data.fingerprint
    scale = np.where(data.x.std(axis=0) > 1e-12, data.x.std(axis=0), 1.0)
    err = np.abs(gen.predict(data.step_length_m, data.ssp_s) - data.x) / scale
    assert err.max() <= (gen.train_tol_std if kind != "nn" else 0.2)
    # the parameters are the duration's own: the same cyclic projection at every duration
    cfg = data.grid.nominal.ocp_config
    np.testing.assert_allclose(parameterization(with_ssp(cfg, 0.45)).S, data.grid.nominal.par.S, atol=1e-10)


def test_shipped_heldout_pairs_lie_between_the_grid_points(data):
    heldout = load_heldout(data, HELDOUT_2D)
    assert len(heldout["cost"]) >= 20
    assert not np.any(np.isin(np.round(heldout["ssp_s"], 6), data.durations_s))
    assert np.all(np.abs(heldout["step_length_m"] / 0.05 - np.round(heldout["step_length_m"] / 0.05)) > 0.4)
    assert set(map(tuple, np.round(heldout_pairs(data), 6))) >= set(
        zip(np.round(heldout["step_length_m"], 6), np.round(heldout["ssp_s"], 6)))


@pytest.mark.slow
def test_shipped_2d_generators_on_the_cached_heldout_pairs_give_the_documented_figures(data):
    """From the cache (no solve): the issue's acceptance (GP worst cost increase <= 2 %, worst
    violation <= 5 %) is NOT met over (k, ssp); the figures the README reports, worst cost
    increase / worst violation: linear +3.59 % / 50.8 %, GP +3.16 % / 196.9 % (the worst
    violations a contact row next to the frontier: 0.375 m at 0.675 s)."""
    heldout = load_heldout(data, HELDOUT_2D)
    got = {kind: evaluate(load_generator(GENERATORS_2D / kind), data, heldout, GENERATORS_2D / kind, repeats=1)
           for kind in ("linear", "gp")}
    assert got["linear"]["cost_increase_pct"] == pytest.approx(3.59, abs=0.05)
    assert got["linear"]["max_violation_pct"] == pytest.approx(50.8, abs=0.1)
    assert got["gp"]["cost_increase_pct"] == pytest.approx(3.16, abs=0.05)
    assert got["gp"]["max_violation_pct"] == pytest.approx(196.9, abs=0.2)
    assert not (got["gp"]["cost_increase_pct"] <= 2.0 and got["gp"]["max_violation_pct"] <= 5.0)


@pytest.mark.parametrize("argv, message", [
    (["--timing", "--evaluate"], "--timing trains the 2-D generators"),
    (["--recompute-heldout-timing"], "need --evaluate"),
    (["--timing", "--workers", "2"], "need --recompute-heldout"),
    (["--correct"], "--correct corrects the held-out predictions"),
])
def test_learn_names_bad_2d_arguments(argv, message, capsys):
    from crunner_gym.cli import main

    assert main(["learn", "--json", *argv]) == 2
    assert message in capsys.readouterr().err


class _StandIn:
    """The OCP with its solve replaced: every step feasible, x the warm start, controls the full
    vector of that (so the time reversal applies), cost 1 + k^2."""

    def __init__(self, real):
        self.real = real

    def solve(self, k, x0=None):
        from optimization.ocp import StepSolution

        controls = self.real.par.full(np.asarray(x0), k)
        return StepSolution(k, np.asarray(x0), controls, 1.0 + k * k, 3, 0.5, "Solve_Succeeded", 0.0, {}, {}, 1.0)


def test_heldout_pairs_solve_once_per_pair_and_mirror_the_backward_ones(data, monkeypatch):
    """Over durations: one job per pair warm-started from the baseline's prediction; a backward
    pair whose forward mirror is a pair too is that optimum reversed in time (no solve)."""
    import optimization.library as optimization_library
    from crunner_gym.sweep import SweepOptions
    from learning.evaluation import solve_heldout

    real = optimization_library.make_ocp
    monkeypatch.setattr(optimization_library, "make_ocp", lambda r, o: _StandIn(real(r, o)))
    pairs = {tuple(p) for p in np.round(heldout_pairs(data), 9)}
    mirrored = {(k, s) for k, s in pairs if k < 0 and (-k, s) in pairs}
    assert mirrored
    linear = load_generator(GENERATORS_2D / "linear")
    out = solve_heldout(data, linear, progress=False, sweep=SweepOptions(workers=1, progress=False))
    got = set(zip(np.round(out["step_length_m"], 9), np.round(out["ssp_s"], 9)))
    assert got == pairs and not out["failed"]
    for k, s, x, t in zip(out["step_length_m"], out["ssp_s"], out["x"], out["solve_time_s"]):
        if (round(k, 9), round(s, 9)) in mirrored:
            assert t == 0.0                                     # reversed, not solved
        else:
            np.testing.assert_array_equal(x, linear.predict(k, s))  # the stand-in keeps the warm start
    assert np.all(np.diff(out["ssp_s"]) >= 0)


def test_the_correction_makes_a_frontier_prediction_feasible_and_keeps_its_cost(data):
    """The GP's worst held-out pair (0.375 m at 0.675 s, a contact row of eq. (6) violated by
    ~197 % of its limit where the stance foot unloads) after the SQP correction: within the 5 %
    bar, its cost within the 2 % bar of the re-optimized optimum (+4.0 % with the proximal weight
    at 1e-4 of the curvature), in a few iterations; a feasible prediction is left feasible."""
    from learning.correction import Correction, correct
    from learning.evaluation import violation_fractions

    heldout = load_heldout(data, HELDOUT_2D)
    i = int(np.flatnonzero(np.isclose(heldout["step_length_m"], 0.375) & np.isclose(heldout["ssp_s"], 0.675))[0])
    k, s = 0.375, 0.675
    ocp, gp = data.ocp(s), load_generator(GENERATORS_2D / "gp")
    x0 = gp.predict(k, s)

    def figures(x):
        controls = ocp.par.full(x, k)
        return 100 * max(violation_fractions(ocp, controls).values()), 100 * (ocp.check(controls)[1]["cost"] / heldout["cost"][i] - 1)

    before = figures(x0)
    fixed = correct(ocp, k, x0, data.x.std(axis=0), Correction())
    after = figures(fixed.x)
    assert before[0] > 100.0
    assert after[0] <= 5.0 and abs(after[1]) <= 2.0 and 1 <= fixed.iterations <= Correction().iterations
    again = correct(ocp, k, fixed.x, data.x.std(axis=0), Correction(iterations=1))
    assert figures(again.x)[0] <= max(after[0], 2.0)


class _OffGrid:
    """A 2-D library's primitive source that serves every step at one duration between the
    grid's (the walk's planner asks for steps by length alone), so the generator over (k, ssp)
    makes every primitive; it records the (k, ssp) it served."""

    def __init__(self, source, ssp_s: float):
        self.source, self.ssp_s, self.served = source, ssp_s, []

    def __call__(self, k_m, ssp_s=None):
        ssp = self.ssp_s if ssp_s is None else ssp_s
        self.served.append((k_m, ssp))
        return self.source(k_m, ssp)

    def __getattr__(self, name):
        return getattr(self.source, name)


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_a_walk_on_each_2d_generator_between_the_grid_points(kind):
    """8 m at 0.235 m/s with every step at 0.625 s (between the 0.6 and 0.65 s files; k about
    0.195 m, between the 0.15 and 0.2 m entries) on the shipped 2-D generator: no fall, and no
    limit tick on the baseline and the GP; the network (which does not fit its training
    entries) walks with motor-speed and link-torque ticks (148 and 27 when measured)."""
    from crunner_gym.primitives.source import PrimitiveSource
    from crunner_gym.rollout import Rollout
    from crunner_gym.system import WalkingSystem

    source = _OffGrid(PrimitiveSource(PRIMITIVE_LIBRARY_2D, generator=GENERATORS_2D / kind), 0.625)
    system = WalkingSystem(walking={"target_speed_mps": 0.235, "step_planner": "mpc"}, source=source)
    rollout = Rollout.of(system)
    rollout.reset()
    x0 = system.sim.com()[0]
    rollout.run(until_s=110.0, stop=lambda: system.sim.com()[0] - x0 >= 8.0)
    assert not rollout.fell and system.sim.com()[0] - x0 >= 8.0
    ticks = system.sim.limit_counts.as_dict()
    assert (sum(ticks.values()) > 0) if kind == "nn" else all(v == 0 for v in ticks.values()), ticks
    k = np.array([k for k, _ in source.served])
    assert {s for _, s in source.served} == {0.625} and np.median(k) == pytest.approx(0.195, abs=0.01)
