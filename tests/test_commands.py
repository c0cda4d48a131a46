"""The commands as a user meets them: help on every option, exit codes that say what
happened, one-line errors for bad input, output folders holding one run's files."""

import json
import subprocess
import sys

import pytest

from crunner_gym.cli import COMMANDS, build_parser, main


def test_every_option_has_help_text():
    for name in COMMANDS:
        sub = build_parser(name)._subparsers._group_actions[0].choices[name]
        missing = [a.option_strings for a in sub._actions if a.option_strings and not a.help]
        assert not missing, f"crunner {name}: options without help {missing}"


def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path):
    assert main(["walk", "--generator", str(tmp_path / "nope"), "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("crunner walk: error:") and str(tmp_path / "nope") in err and "\n" not in err
    (tmp_path / "lib.npz").write_bytes(b"not a zip")
    assert main(["rigid-compare", "--sea-library", str(tmp_path / "lib.npz"), "--json"]) == 2
    assert "lib.npz" in capsys.readouterr().err


@pytest.mark.slow
def test_walk_that_does_not_arrive_says_so_and_exits_1(capsys, tmp_path):
    (tmp_path / "fig8_mpc_plan.png").write_bytes(b"an earlier run's figure")
    code = main(["walk", "--max-s", "1.5", "--distance", "2", "--planner", "none", "--out", str(tmp_path), "--json"])
    res = json.loads(capsys.readouterr().out)
    assert code == 1 and res["success"] is False and res["reached"] is False and not res["fell"]
    # this run drew no MPC plan: the earlier run's Fig. 8 is gone, this run's figures are there
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig5_hip.png", "fig6_power.png", "fig7_com_feet.png"]


def test_commands_run_from_another_directory(tmp_path):
    out = subprocess.run([sys.executable, "-m", "crunner_gym.cli", "primitives", "--json"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert len(json.loads(out.stdout)["entries"]) > 10
    assert list(tmp_path.iterdir()) == []          # wrote nothing where it was run
