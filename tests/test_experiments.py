"""The paper's experiments as commands: their JSON contracts and a seeded see-saw crossing."""

import json

import pytest

from crunner_gym.cli import main

pytestmark = pytest.mark.slow


def _run(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_walk_contract(capsys, tmp_path):
    res = _run(capsys, "walk", "--json", "--distance", "1.5", "--warmup-s", "3", "--out", str(tmp_path))
    for key in ("distance_m", "mean_speed_mps", "fell", "cot_link", "cot_mech", "cot_electric",
                "planner_ms_median", "planner_ms_max", "limit_violations"):
        assert key in res
    assert not res["fell"] and res["distance_m"] >= 1.5
    assert res["mean_speed_mps"] == pytest.approx(0.175, rel=0.15)
    assert 0 < res["cot_link"] < res["cot_electric"] and res["cot_mech"] < res["cot_electric"]
    assert len(res["plots"]) == 4 and all((tmp_path / p.split("/")[-1]).exists() for p in res["plots"])


def test_seesaw_is_crossed(capsys):
    res = _run(capsys, "seesaw", "--json", "--seeds", "1")
    assert res["trials"] == 1 and res["crossed"] == 1
    assert res["per_trial"][0]["seesaw_tipped"]      # the plank did tip under the robot


def test_push_eval_contract(capsys, tmp_path):
    """The command's JSON keys (the library call's figures are tests/test_benchmark.py's)."""
    res = _run(capsys, "push-eval", "--json", "--controllers", "mpc", "--impulse-max", "10",
               "--impulse-step", "10", "--phases", "0.4", "--trials", "1", "--workers", "1", "--out", str(tmp_path),
               "--controller-set", "balancer.com_damping_ratio=0.7")
    row = res["controllers"]["mpc"]
    assert set(row["success_rate"]) == {"-10.0", "+0.0", "+10.0"}
    assert row["success_rate"]["+0.0"] == 1.0
    assert set(row["largest_90pct_Ns"]) == {"forward", "backward"}
    assert set(row["achieved_over_bound"]) == set(row["achieved_over_region_bound"]) == {"forward", "backward"}
    library = row["capturability_library"]
    assert library.endswith("primitives.npz") and library in res["capturability"]
    assert res["protocol"]["controller_set"] == ["balancer.com_damping_ratio=0.7"]
    assert res["protocol"]["walking_set"] == []
    assert res["protocol"]["controller"]["balancer"]["com_damping_ratio"] == 0.7
    for key in ("skipped", "policy_env", "policy_env_kwargs", "failed", "jobs_reused", "jobs_run", "failure_causes"):
        assert key in res
    assert set(row["fit"]) == {"forward", "backward"}
    assert res["success"] is True and res["failed"] == []         # every trial ran
    assert (tmp_path / "push_recovery.png").is_file() and (tmp_path / "trials.json").is_file()


def test_push_eval_runs_the_shipped_policy_on_its_profile_and_skips_it_on_another(capsys, tmp_path):
    """The shipped policy was trained on CRunnerFootstepPush-v0, the paper profile: the default
    protocol runs the planners and says why it skipped the +rl controller; --profile paper runs it."""
    pytest.importorskip("torch")
    args = ("push-eval", "--json", "--impulse-max", "0", "--phases", "0.5", "--trials", "1", "--workers", "1",
            "--no-progress", "--out", str(tmp_path))
    res = _run(capsys, *args, "--controllers", "none", "mpc+rl")
    assert set(res["controllers"]) == {"none"} and "profile 'paper'" in res["skipped"]["mpc+rl"]
    res = _run(capsys, *args, "--controllers", "mpc+rl", "--profile", "paper")
    assert set(res["controllers"]) == {"mpc+rl"} and res["skipped"] == {} and res["protocol"]["profile"] == "paper"
    assert res["controllers"]["mpc+rl"]["success_rate"]["+0.0"] == 1.0
    assert main(list(args) + ["--controllers", "mpc+rl"]) == 2          # only +rl asked for: refused, named
    assert "trained on the profile 'paper'" in capsys.readouterr().err


def test_push_trace_draws_one_trial_headless(capsys, tmp_path):
    res = _run(capsys, "push-trace", "--json", "--controller", "none", "--impulse", "30", "--out", str(tmp_path))
    assert res["recovered"] is False and res["cause"] in res["causes"] and "fall" in res["causes"]
    assert res["plot"] == str(tmp_path / "push_trace.png") and (tmp_path / "push_trace.png").stat().st_size > 10_000
    assert res["push_s"] == pytest.approx(4.2) and res["end_s"] > res["push_s"]


def test_push_trace_reports_the_held_double_support(capsys, tmp_path):
    args = ("push-trace", "--json", "--controller", "mpc", "--impulse", "-25", "--phase", "0.75", "--out", str(tmp_path))
    held, v4 = _run(capsys, *args), _run(capsys, *args, "--profile", "v4")
    assert held["recovered"] and held["held_s"] > 0.05
    assert not v4["recovered"] and v4["held_s"] == 0.0


def test_push_trace_runs_the_protocols_profile_and_changes(capsys, tmp_path):
    args = ("push-trace", "--json", "--controller", "none", "--impulse", "25", "--phase", "0.5", "--trial", "1",
            "--out", str(tmp_path), "--profile", "paper")
    paper = _run(capsys, *args)
    damped = _run(capsys, *args, "--controller-set", "balancer.com_damping_ratio=0.7")
    assert not paper["recovered"] and paper["causes"] != damped["causes"]
    assert main(list(args[:-1]) + ["nope"]) == 2
    assert "unknown profile 'nope'" in capsys.readouterr().err


def test_video_is_written_headless(capsys, tmp_path):
    res = _run(capsys, "video", "--json", "--seconds", "0.4", "--width", "160", "--height", "120",
               "--out", str(tmp_path / "walk.mp4"))
    assert res["frames"] == 10 and not res["fell"]
    assert (tmp_path / "walk.mp4").stat().st_size > 1000
    assert [p.name for p in tmp_path.iterdir()] == ["walk.mp4"]     # no temp file left


def test_video_of_the_shipped_policy_on_its_own_env(capsys, tmp_path):
    from crunner_gym.paths import POLICY

    res = _run(capsys, "video", "--json", "--policy", str(POLICY / "policy.zip"), "--seconds", "0.4", "--width", "160",
               "--height", "120", "--out", str(tmp_path / "policy.mp4"))
    assert res["env"] == "CRunnerFootstepPush-v0" and res["residuals"] == ["damping"]      # its train.json's
    assert res["frames"] == 10 and (tmp_path / "policy.mp4").stat().st_size > 1000
