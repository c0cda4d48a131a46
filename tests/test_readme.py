"""The README Quickstart holds exactly two commands, and CI runs the second verbatim."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _quickstart_commands():
    text = (ROOT / "README.md").read_text()
    section = re.search(r"^## Quickstart\n(.*?)(?=^## )", text, re.S | re.M).group(1)
    block = re.search(r"```(?:bash|sh)?\n(.*?)```", section, re.S).group(1)
    return [line for line in block.splitlines() if line.strip() and not line.startswith("#")]


def test_quickstart_has_two_commands_and_ci_runs_the_test_one():
    commands = _quickstart_commands()
    assert len(commands) == 2
    assert "pytest" in commands[1]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert commands[1] in ci


def _example(heading: str) -> str:
    text = (ROOT / "README.md").read_text()
    section = re.search(rf"^## {heading}\n(.*?)(?=^## )", text, re.S | re.M).group(1)
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_gymnasium_example_runs():
    """The README's gym.make example, as written."""
    scope = {}
    exec(compile(_example("Gymnasium"), "README.md", "exec"), scope)
    assert scope["com_velocity"].shape == (2,) and scope["env"].action_space.shape == (1,)


@pytest.mark.slow
def test_the_walking_system_example_runs(capsys):
    """The README's example of the walking system without Gymnasium, as written."""
    exec(compile(_example("The walking system without Gymnasium"), "README.md", "exec"), {})
    assert "fell: False" in capsys.readouterr().out


def test_readme_is_a_users_document():
    """Under 250 lines, every registered id in its env table."""
    import crunner_gym.envs

    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) < 250
    assert all(f"| `{env_id}` |" in text for env_id in crunner_gym.envs.ALL_ENV_IDS)
