"""Offscreen ``rgb_array`` rendering with a translucent ghost of the reference pose.

The GL backend is chosen by ``MUJOCO_GL`` before ``mujoco`` is imported: ``egl`` (headless
GPU or Mesa's EGL) or ``osmesa`` (software). The renderer is created on the first frame, so
an env without rendering never touches GL.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mimic_envs.envs.config import RenderConfig


class RenderingUnavailableError(OSError):
    """No OpenGL context for offscreen rendering; the message says which MUJOCO_GL to set."""


class GhostRenderer:
    """Renders the simulation from a camera tracking the base, plus a reference ghost.

    Args:
        model: the env's model (the ghost reuses it through a second ``MjData``).
        cfg: image size, camera and ghost colour.
        base_body: id of the body the camera tracks.
    """

    def __init__(self, model: mujoco.MjModel, cfg: RenderConfig, base_body: int) -> None:
        self._model = model
        self._cfg = cfg
        width = min(cfg.width, model.vis.global_.offwidth)
        height = min(cfg.height, model.vis.global_.offheight)
        if (width, height) != (cfg.width, cfg.height):
            raise ValueError(
                f"render size {cfg.width}x{cfg.height} exceeds the model's offscreen buffer "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}; pass smaller "
                "render__width / render__height"
            )
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:  # mujoco.FatalError and GL loader errors of any kind
            import os

            backend = os.environ.get("MUJOCO_GL", "(unset: GLFW, needs a display)")
            raise RenderingUnavailableError(
                f"offscreen rendering failed with MUJOCO_GL={backend}: {exc}; set MUJOCO_GL=egl "
                "(Mesa: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or MUJOCO_GL=osmesa "
                "(libosmesa6) before Python starts"
            ) from None
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self._camera.trackbodyid = base_body
        self._camera.distance = cfg.camera_distance
        self._camera.elevation = cfg.camera_elevation
        self._camera.azimuth = cfg.camera_azimuth
        self._ghost = mujoco.MjData(model)
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()

    def render(self, data: mujoco.MjData, ghost_qpos: np.ndarray | None) -> np.ndarray:
        """An (H, W, 3) uint8 image of ``data``, with the ghost at ``ghost_qpos`` if given."""
        self._renderer.update_scene(data, camera=self._camera)
        if ghost_qpos is not None and self._cfg.ghost:
            scene = self._renderer.scene
            self._ghost.qpos[:] = ghost_qpos
            mujoco.mj_kinematics(self._model, self._ghost)
            first = scene.ngeom
            mujoco.mjv_addGeoms(
                self._model,
                self._ghost,
                self._option,
                self._perturb,
                mujoco.mjtCatBit.mjCAT_DYNAMIC,
                scene,
            )
            rgba = np.asarray(self._cfg.ghost_rgba, dtype=np.float32)
            for i in range(first, scene.ngeom):
                scene.geoms[i].rgba[:] = rgba
        return self._renderer.render()

    def close(self) -> None:
        """Free the GL context."""
        self._renderer.close()
