"""crunner-gym: the DLR C-Runner SEA biped in simulation, and a Gymnasium benchmark."""

import os

# headless rendering by default (read by mujoco at import); a user's own setting wins
os.environ.setdefault("MUJOCO_GL", "egl")

from crunner_gym.envs import register_envs  # noqa: E402

__version__ = "0.1.0"

register_envs()
