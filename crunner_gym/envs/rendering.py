"""Frames of the walking robot from the MJCF's ``side`` camera (it tracks the CoM and frames the
whole robot; sky, floor grid and leg colours are in :mod:`crunner_gym.robot.mjcf`), headless
through EGL (``import crunner_gym`` sets ``MUJOCO_GL=egl`` unless set)."""

from __future__ import annotations

import mujoco
import numpy as np

from crunner_gym.envs.arguments import pixels


class SideCamera:
    """An offscreen renderer of ``width`` x ``height`` px, made on the first frame and again
    when the model changes (a randomized reset builds a new one); pickles without it."""

    def __init__(self, width: int, height: int, model: mujoco.MjModel):
        self.width, self.height = pixels("width", width), pixels("height", height)
        vis = model.vis.global_
        for name, v, v_max in (("width", self.width, vis.offwidth), ("height", self.height, vis.offheight)):
            if not 1 <= v <= v_max:
                raise ValueError(f"{name} must be in [1, {v_max}] px (the MJCF's offscreen buffer), got {v}")
        self._renderer = None
        self._model = None

    def frame(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """The current frame, (height, width, 3) uint8."""
        if self._renderer is None or self._model is not model:
            self.close()
            self._renderer = mujoco.Renderer(model, self.height, self.width)
            self._model = model
        self._renderer.update_scene(data, camera="side")
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
        self._renderer = None
        self._model = None

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_renderer": None, "_model": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
