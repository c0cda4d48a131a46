"""Headless rendering for the whole test process, whichever test module imports mujoco first
(mujoco reads MUJOCO_GL once, at its import; ``import crunner_gym`` sets the same default)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
