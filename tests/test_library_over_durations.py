"""The primitive library over step length x step duration (a folder of one file per duration):
the walk over step lengths (stand-in solver), backward steps, the shipped timing folder and
its frontier, the command's errors."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

import optimization.library as library
from crunner_gym.cli import main as cli_main
from crunner_gym.config import from_mapping, load_yaml
from crunner_gym.paths import PRIMITIVE_LIBRARY_2D
from crunner_gym.errors import InputError
from crunner_gym.experiments.optimize import DEFAULT_DURATIONS_S, SHIPPED_GAIT, ocp_overrides, plot_frontier
from crunner_gym.primitives.library import PrimitiveLibrary, read_library
from crunner_gym.primitives.ocp_config import DEFAULT_OCP_YAML, OcpConfig, with_ssp
from optimization.ocp import GROUPS, InfeasibleStepError, StepSolution, WalkingOCP, constraint_bounds

TIMING = PRIMITIVE_LIBRARY_2D
SHIPPED_DURATIONS_S = (0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8)     # 0.4 s: no feasible step, not even k = 0


class _StandIn:
    """The OCP with its solve replaced: feasible for -0.15 <= k <= 0.05 + ssp (so 0.45 at ssp
    0.4), x = x0 + k (a visible warm start), every solve logged as 'ssp k'."""

    def __init__(self, real, log):
        self.par, self.cfg, self.log = real.par, real.cfg, log

    def solve(self, k, x0=None):
        ssp = self.cfg.timing.ssp_s
        with open(self.log, "a") as f:
            f.write(f"{ssp} {k}\n")
        if os.environ.get("STAND_IN_INTERRUPT_AT") == f"{ssp} {k}":
            raise KeyboardInterrupt
        if os.environ.get("STAND_IN_WALL_TIME_AT") == f"{ssp} {k}":
            raise InfeasibleStepError(k, {}, "IPOPT: Maximum_WallTime_Exceeded", "Maximum_WallTime_Exceeded")
        if not -0.15 - 1e-9 <= k <= 0.05 + ssp + 1e-9:
            raise InfeasibleStepError(k, {"tau_m_Nm": 0.1}, "stand-in")
        x = (np.zeros(self.par.n_free) if x0 is None else np.asarray(x0)) + k
        return StepSolution(k, x, np.zeros(self.par.n_full), 1.0 + k * k, 3, 0.5, "Solve_Succeeded", 0.0,
                            {g: 0.1 for g in GROUPS}, {"tau": 0.5, "tau_m": 0.5, "dtheta": 0.5}, 0.98)


@pytest.fixture
def stand_in(tmp_path, monkeypatch):
    real = library.make_ocp
    log = tmp_path / "solves.log"
    monkeypatch.setattr(library, "make_ocp", lambda r, o: _StandIn(real(r, o), str(log)))
    return log


WALK = library.Walk(spacing_m=0.1, max_step_m=0.5, min_step_m=-0.3, refine=1, reverse_backward=False)


def test_walk_goes_outward_from_zero_bisects_the_frontier_and_resumes(tmp_path, stand_in, monkeypatch):
    """Per duration: 0, then forward and backward each warm-started from its neighbour nearer to
    0, one bisection at the first infeasible k, a file per duration with with_ssp's timing and
    the frontier beside; interrupted, --resume solves only what is left, the same files."""
    folder = tmp_path / "timing"
    monkeypatch.setenv("STAND_IN_INTERRUPT_AT", "0.6 -0.1")
    with pytest.raises(KeyboardInterrupt):
        library.generate(WALK, folder, durations_s=[0.6, 0.4], workers=1, progress=False)
    monkeypatch.delenv("STAND_IN_INTERRUPT_AT")
    first = stand_in.read_text().split("\n")[:-1]
    out = library.generate(WALK, folder, durations_s=[0.6, 0.4], workers=1, progress=False, resume=True)
    solves = [tuple(map(float, line.split())) for line in stand_in.read_text().split("\n")[:-1]]
    # the configuration's 0.6 s first, then the 0.4 s root from it; one duration after the other
    # (its solver built once), forward chain, then backward
    assert solves[:len(first)] == [tuple(map(float, line.split())) for line in first]
    assert solves == [(0.6, 0.0), (0.6, 0.1), (0.6, 0.2), (0.6, 0.3), (0.6, 0.4), (0.6, 0.5),
                      (0.6, -0.1), (0.6, -0.1), (0.6, -0.2), (0.6, -0.15),       # -0.1 again: resumed there
                      (0.4, 0.0), (0.4, 0.1), (0.4, 0.2), (0.4, 0.3), (0.4, 0.4), (0.4, 0.5), (0.4, 0.45),
                      (0.4, -0.1), (0.4, -0.2), (0.4, -0.15)]
    assert out["failed"] == [] and not (folder / "timing.sweep.json").exists()
    front = json.loads((folder / "frontier.json").read_text())
    assert front == {**library.frontier(folder), "no_feasible_step": {}} == out["frontier"]
    assert plot_frontier(front, folder / "frontier.png").stat().st_size > 10_000       # headless
    rows = front["durations"]
    r4 = rows["0.40"]
    assert (r4["k_max_m"], r4["k_min_m"], r4["infeasible_m"]) == (0.45, -0.15, [-0.2, 0.5])
    assert (rows["0.60"]["k_max_m"], rows["0.60"]["k_min_m"], rows["0.60"]["infeasible_m"]) == (0.5, -0.15, [-0.2])
    base = from_mapping(OcpConfig, load_yaml(DEFAULT_OCP_YAML), "ocp")
    for ssp in (0.4, 0.6):
        meta, data = read_library(library.duration_file(folder, ssp))
        assert from_mapping(OcpConfig, meta["ocp"], "ocp") == with_ssp(base, ssp)
        ks = data["step_length_m"]
        assert np.all(np.diff(ks) > 0) and ks[0] == -0.15
        # warm start from the neighbour nearer to 0: x = the sum of the step lengths walked
        i = int(np.flatnonzero(np.isclose(ks, -0.15))[0])
        np.testing.assert_allclose(data["x"][i, 0], -0.1 - 0.15)
        assert meta["sweep"][f"{0.0:.5f}"] == "zero" and meta["sweep"][f"{-0.15:.5f}"] == "down"


def test_write_only_writes_the_files_of_an_unfinished_run(tmp_path, stand_in, monkeypatch):
    """Stopped in the middle of the 0.6 s walk: --write-only solves nothing and writes what is
    there, the unfinished duration marked; the results file stays for --resume."""
    folder = tmp_path / "timing"
    monkeypatch.setenv("STAND_IN_INTERRUPT_AT", "0.6 0.3")
    with pytest.raises(KeyboardInterrupt):
        library.generate(WALK, folder, durations_s=[0.6, 0.4], workers=1, progress=False)
    solves = len(stand_in.read_text().split())
    out = library.generate(WALK, folder, durations_s=[0.6, 0.4], workers=1, progress=False, write_only=True)
    assert len(stand_in.read_text().split()) == solves and out["written"] == [str(library.duration_file(folder, 0.6))]
    row = out["frontier"]["durations"]["0.60"]
    assert row["walk_complete"] is False and row["solved_m"] == [0.0, 0.1, 0.2]
    assert (folder / "timing.sweep.json").exists()
    with pytest.raises(InputError, match="no results file"):
        library.generate(WALK, tmp_path / "none", durations_s=[0.6], workers=1, progress=False, write_only=True)


@pytest.mark.parametrize("ssp", SHIPPED_DURATIONS_S)
def test_the_clearance_window_has_the_same_edges_on_the_solve_and_the_fine_grid(ssp):
    """On a time-scaled grid an edge point fell 1e-17 s outside the window on the solve grid
    only: the fine check then asked for clearance where the solve had not (0.5 s, k = 0:
    'swing_z_m by 0.00265'). The window is the same span on both grids at every duration."""
    cfg = with_ssp(from_mapping(OcpConfig, load_yaml(DEFAULT_OCP_YAML), "ocp"), ssp)
    ocp = WalkingOCP(cfg=cfg)
    spans = []
    for t in (ocp.t_solve, ocp.t_check):
        z_lo = constraint_bounds(ocp.true_bounds, cfg, t)["swing_z_m"][0][0]
        inside = t[z_lo > 0.0]
        spans.append((inside[0], inside[-1]))
    lo, hi = cfg.swing.clearance_window
    np.testing.assert_allclose(spans, [(lo * ssp, hi * ssp)] * 2, atol=1e-12)


def test_negative_step_lengths_are_validated_not_refused(tmp_path, stand_in):
    """The 1-D generation takes backward steps; a non-finite one is a named input error."""
    out = library.generate([-0.1, 0.0], tmp_path / "lib.npz", workers=1, progress=False)
    assert out["solved"] == [-0.1, 0.0]
    with pytest.raises(InputError, match="finite"):
        library.generate([float("nan")], tmp_path / "bad.npz", workers=1, progress=False)
    with pytest.raises(InputError, match="durations"):
        library.generate(WALK, tmp_path / "t", durations_s=[-0.4], workers=1, progress=False)
    with pytest.raises(InputError, match="differ at 0.01 s"):
        library.generate(WALK, tmp_path / "t", durations_s=[0.4, 0.401], workers=1, progress=False)
    with pytest.raises(InputError, match="min_step <= 0"):
        library.Walk(min_step_m=0.1)


def test_a_solve_stopped_by_the_wall_time_cap_is_a_failed_job_not_an_infeasible_step(tmp_path, stand_in,
                                                                                      monkeypatch):
    monkeypatch.setenv("STAND_IN_WALL_TIME_AT", "0.6 0.2")
    out = library.generate(WALK, tmp_path / "t", durations_s=[0.6], workers=1, progress=False)
    assert [f["id"] for f in out["failed"]] == ["ssp=0.6,chain=up,k=0.2"] and out["failed"][0]["attempts"] == 2
    row = out["frontier"]["durations"]["0.60"]
    assert row["k_max_m"] == 0.1 and 0.2 in row["infeasible_m"]          # not solved: beyond the frontier
    assert "not solved" in out["infeasible"]["0.60"]["0.2000"]
    assert (tmp_path / "t" / "timing.sweep.json").exists()               # kept for --resume


@pytest.mark.parametrize("argv, message", [
    (["--durations", "0"], "--durations must be positive"),
    (["--workers", "0"], "--workers must be >= 1"),
    (["--spacing", "0"], "spacing > 0"),
    (["--min-step", "0.1"], "min_step <= 0"),
    (["--ocp-set", "shaping.pitch_max_rad"], "KEY=VALUE"),
])
def test_optimize_over_durations_names_bad_arguments(argv, message, tmp_path, capsys):
    assert cli_main(["optimize", "--json", "--output", str(tmp_path), "--durations", "0.6", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


# ---- the shipped folder ---------------------------------------------------------------------
def _shipped_files():
    return sorted(TIMING.glob("ssp_*.npz"))


def test_shipped_timing_folder_loads_with_with_ssp_timing_and_its_frontier():
    """Every file loads as a library whose OCP is with_ssp of the shipped gait's (configs/ocp.yaml
    with the +-10 deg pitch band, the command's defaults); the frontier file is the files' frontier; backward and
    forward steps symmetric about 0, to >= 0.3 m from 0.6 s on; entries within the tolerance;
    every default duration either a file or listed as having no feasible step (0.4 s)."""
    files = _shipped_files()
    assert [f.name for f in files] == [f"ssp_{d:.2f}.npz" for d in SHIPPED_DURATIONS_S]
    yaml = load_yaml(DEFAULT_OCP_YAML)
    base = from_mapping(OcpConfig, {**yaml, **ocp_overrides(SHIPPED_GAIT, yaml)}, "ocp")
    for path in files:
        lib = PrimitiveLibrary(path)
        ssp = lib.ocp_config.timing.ssp_s
        assert lib.ocp_config == with_ssp(base, ssp)
        assert lib.par.n_free == 72 and abs(lib.ocp_config.timing.dsp_s - ssp / 3.0) < 1e-12
        ks = lib.step_lengths
        assert 0.0 in ks and ks.min() == -ks.max() and ks.max() >= (0.3 if ssp >= 0.6 else 0.1)
        assert np.all(lib.data["max_violation"] <= lib.ocp_config.grid.check_tol)
    front = json.loads((TIMING / "frontier.json").read_text())
    assert front == {**library.frontier(TIMING), "no_feasible_step": front["no_feasible_step"]}
    assert sorted([*front["durations"], *front["no_feasible_step"]]) == [f"{d:.2f}" for d in DEFAULT_DURATIONS_S]
    for row in front["durations"].values():
        assert all(k > row["k_max_m"] or k < row["k_min_m"] for k in row["infeasible_m"])
    assert (TIMING / "frontier.png").stat().st_size > 10_000


@pytest.mark.parametrize("ssp", SHIPPED_DURATIONS_S)
def test_shipped_backward_steps_are_the_time_reversed_forward_optima(ssp):
    """Every backward entry is the time reversal of the forward entry at -k (the same states
    backwards: joint angles at ssp - t), of the same cost, and holds every constraint on the
    fine grid, the swing clearance over the window included."""
    lib = PrimitiveLibrary(library.duration_file(TIMING, ssp))
    ocp = WalkingOCP(lib.robot_params, lib.ocp_config)
    ks, cost = lib.step_lengths, lib.data["cost"]
    assert lib.meta["sweep"][f"{ks[0]:.5f}"] == "reversed"
    t = np.linspace(0.0, ssp, 61)
    for i in np.flatnonzero(ks < 0):
        j = int(np.flatnonzero(np.isclose(ks, -ks[i]))[0])
        np.testing.assert_allclose(lib.data["x"][i], ocp.time_reversed(lib.data["controls"][j], -ks[i]), atol=1e-12)
        q_back = np.array([v.c[0] for v in ocp.evaluate(lib.data["controls"][i], t)["y"][3:]])
        q_fwd = np.array([v.c[0] for v in ocp.evaluate(lib.data["controls"][j], ssp - t)["y"][3:]])
        np.testing.assert_allclose(q_back, q_fwd, atol=1e-8)
        assert abs(cost[i] - cost[j]) <= 1e-8 * cost[j]
        margins, figs = ocp.check(lib.data["controls"][i])
        assert min(margins.values()) >= -lib.ocp_config.grid.check_tol
        assert abs(figs["cost"] - cost[i]) <= 1e-9 * cost[i]


@pytest.mark.slow
def test_a_solved_backward_step_is_the_time_reversal_of_the_forward_one():
    """One solve: k = -0.1 m at 0.6 s by IPOPT, warm-started from the -0.05 m entry (the
    backward continuation), lands on the shipped (time-reversed) entry: the same cost to 1e-6
    (the sweep's own backward solves of -0.05 ... -0.15 m matched their reversals to 5e-7 in x)."""
    lib = PrimitiveLibrary(library.duration_file(TIMING, 0.6))
    ks = lib.step_lengths
    i, j = (int(np.flatnonzero(np.isclose(ks, k))[0]) for k in (-0.1, -0.05))
    sol = WalkingOCP(lib.robot_params, lib.ocp_config).solve(-0.1, lib.data["x"][j])
    assert sol.max_violation <= lib.ocp_config.grid.check_tol
    assert abs(sol.cost - lib.data["cost"][i]) <= 1e-6 * lib.data["cost"][i]


@pytest.mark.parametrize("argv, message", [
    (["--refine", "1"], "--refine is an option of the library over --durations"),
    (["--write-only"], "--write-only is an option of the library over --durations"),
    (["--durations", "--refine-breaks", "1"], "--refine-breaks is an option of the library over one duration"),
    (["--durations", "--one-way"], "--one-way is an option of the library over one duration"),
])
def test_optimize_refuses_the_other_librarys_options(argv, message, tmp_path, capsys):
    assert cli_main(["optimize", "--json", "--output", str(tmp_path / "x"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
