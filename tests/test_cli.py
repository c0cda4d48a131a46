"""The ``crunner`` commands print one JSON object with their figures."""

import json

import pytest

from crunner_gym.cli import COMMANDS, main


def _run(capsys, *argv):
    assert main(list(argv)) == 0
    out = capsys.readouterr().out
    return json.loads(out)


def test_model_writes_the_mjcf(tmp_path, capsys):
    res = _run(capsys, "model", "--out", str(tmp_path / "m.xml"), "--json")
    assert (tmp_path / "m.xml").read_text().startswith("<mujoco")
    assert res["nv"] == 15 and abs(res["total_mass_kg"] - 67.0) < 0.5


def test_hold_stands(capsys):
    res = _run(capsys, "hold", "--seconds", "2", "--json")
    assert not res["fell"]
    assert res["com_drift_m"] < 0.005
    assert res["max_joint_deviation_rad"] < 0.01
    assert res["contact_margin_min"] > 0
    assert sum(w[1] for w in res["foot_wrench_final"]) == pytest.approx(res["weight_N"], rel=0.02)
    assert res["limit_counts"] == {"motor_torque": 0, "motor_speed": 0, "link_torque": 0}


def test_position_hold_runs_through_the_rollout():
    """``hold``'s controller in the one closed loop: it stands, and a push fells it by the one
    fall criterion (configs/walking.yaml)."""
    from crunner_gym.control.params import load_controller
    from crunner_gym.control.standing import PositionHold
    from crunner_gym.gait.walker import load_walking
    from crunner_gym.pushes import Push
    from crunner_gym.robot.sim import CRunnerSim
    from crunner_gym.rollout import Rollout

    sim = CRunnerSim()
    rollout = Rollout(sim, PositionHold(sim, load_controller().sea), load_walking().fall)
    rollout.reset()
    assert rollout.run(max_ticks=500) == 500 and not rollout.fell
    rollout.reset([Push.from_impulse(40.0, 0.1, 0.2)])
    assert rollout.run(until_s=3.0) < 3000 and rollout.fell


def test_bench_reports_rates(capsys):
    res = _run(capsys, "bench", "--steps", "200", "--repeats", "1", "--json")
    assert res["mj_step_per_s"] > 0 and res["mj_step_rtf"] == pytest.approx(res["mj_step_per_s"] * 1e-3)


def test_every_command_has_help(capsys):
    for name in COMMANDS:
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0
        assert "--json" in capsys.readouterr().out
