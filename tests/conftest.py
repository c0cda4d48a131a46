"""Headless rendering for the whole test process, whichever test module imports mujoco first
(mujoco reads MUJOCO_GL once, at its import; ``import crunner_gym`` sets the same default)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from crunner_gym.primitives.library import PrimitiveLibrary  # noqa: E402


@pytest.fixture(scope="session")
def library() -> PrimitiveLibrary:
    """The shipped primitive library (read once per test session)."""
    return PrimitiveLibrary()
