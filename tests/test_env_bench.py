"""``crunner env-bench``: its figures (kept keys, tick_us, the profile, the vector envs), on tiny runs."""

import json

import pytest

from crunner_gym.cli import main

KEPT = ("env_steps_per_s", "env_rtf", "walker2d_rtf", "rtf_ratio_to_walker2d")


def _bench(capsys, *argv):
    assert main(["env-bench", "--json", "--cpu", "-1", *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_env_bench_reports_tick_and_profile(capsys):
    res = _bench(capsys, "--steps", "3", "--ticks", "200", "--profile", "--decisions", "2")
    for key in (*KEPT, "tick_us", "tick_us_mean", "tick_cpu_us", "env_rtf_cpu", "compile_s",
                "step_env_decisions_per_s", "step_env_decisions_per_cpu_s", "loop_tick_us", "loop_tick_cpu_us",
                "python_env_rtf_cpu", "python_step_env_decisions_per_cpu_s", "loop_speedup_env",
                "loop_speedup_step_env"):
        assert res[key] > 0, key
    assert res["loop_ticks_timed"] == 2000
    # the per-gait-step env's decisions: one gait step of simulated time each (0.6 - 1.07 s on the 2-D library)
    assert res["step_env"] == "CRunnerFootstep-v3" and 0.5 < res["step_env_decision_dt_s"] < 1.1
    prof = res["profile"]
    parts = {"pushes", "pattern", "tabulation", "gains", "planner", "balancer", "qp", "sea", "mj_step",
             "fall", "rest", "total"}
    assert set(prof) == parts
    assert prof["total"]["mean_us"] > 0 and prof["mj_step"]["mean_us"] > 0 and prof["qp"]["mean_us"] > 0
    assert sum(v["mean_us"] for k, v in prof.items() if k != "total") == pytest.approx(prof["total"]["mean_us"])


@pytest.mark.slow
def test_env_bench_vector_envs(capsys):
    res = _bench(capsys, "--steps", "4", "--ticks", "50", "--workers", "2")
    assert res["workers"] == 2
    for key in ("one_worker_steps_per_s", "vector_steps_per_s", "vector_speedup",
                "sb3_one_worker_steps_per_s", "sb3_vector_steps_per_s", "sb3_vector_speedup"):
        assert res[key] > 0, key


def test_env_bench_on_a_footstep_env(capsys):
    """A footstep env's step is a gait step: its simulated time per step is summed step by step."""
    res = _bench(capsys, "--env", "CRunnerFootstep-v3", "--steps", "2", "--ticks", "50")
    assert res["env"] == "CRunnerFootstep-v3" and 0.55 < res["env_dt_s"] < 1.1
    assert res["env_rtf"] == pytest.approx(res["env_steps_per_s"] * res["env_dt_s"])
    for key in KEPT:
        assert res[key] > 0, key
