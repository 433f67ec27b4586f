"""Offscreen ``rgb_array`` rendering with a translucent ghost of the reference pose.

The GL backend is chosen by ``MUJOCO_GL`` before ``mujoco`` is imported: ``egl`` (headless
GPU or Mesa's EGL) or ``osmesa`` (software). The renderer is created on the first frame, so
an env without rendering never touches GL.

Every video (``mimic render``, ``mimic eval --video``, the demo, ``env.render()``) goes
through :class:`GhostRenderer`, so they share one camera and one lighting: the model's
directional light plus the headlight, with the light directions recomputed each frame (a
state set with ``mj_kinematics`` alone leaves them zero, which renders a dark scene) and the
light carried along with the camera (its shadows cover a patch around it). The
camera looks at a point that follows the base; :func:`frame_motion` computes that point and
the camera distance for a whole known motion so that a flip stays in frame from take-off to
landing.
"""

from __future__ import annotations

import math
import weakref

import mujoco
import numpy as np

from mimic_envs.envs.config import RenderConfig

SHADOW_MAP_SIZE = 1024
"""Shadow map resolution, px (the models ask for 4096; the same look at video sizes)."""
MULTISAMPLES = 2
"""Anti-aliasing samples per pixel (the models ask for 4)."""
REFLECTION = False
"""Draw the floor's mirror image of the robot. Off: it renders the scene twice, and with
the lower settings above it takes a software (llvmpipe) frame from about 220 to 100 ms of
CPU time at 480x360 (benchmarks/render_speed.py)."""
FRAME_MARGIN = 1.4
"""Visible height / height of the motion: room above the highest point of the body."""
BODY_REACH = 0.35
"""How far the robot's body reaches beyond its base position in any orientation, m."""
SMOOTHING_S = 0.3
"""Width of the moving average that smooths the horizontal camera track, s."""


class RenderingUnavailableError(OSError):
    """No OpenGL context for offscreen rendering; the message says which MUJOCO_GL to set."""


def frame_motion(
    base_pos: np.ndarray,
    dt: float,
    cfg: RenderConfig,
    fovy_deg: float = 45.0,
    aspect: float = 4 / 3,
    companion: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Camera look-at points (N, 3) and one distance that frame a whole base trajectory.

    Horizontally the look-at point follows the base (smoothed over :data:`SMOOTHING_S`);
    vertically it stays at the middle of the span from the floor to the highest point the
    body reaches, and the distance grows until that span fits the image, so the robot is in
    frame at the top of a flip and at landing, and the floor stays in view.

    Args:
        base_pos: (N, 3) world positions of the base, one per video frame.
        dt: time between frames, s.
        cfg: the render config (its ``camera_distance`` is the least distance).
        fovy_deg: vertical field of view of the camera, deg.
        aspect: image width / height.
        companion: (N, 3) base positions of a second robot to keep in frame too (the
            reference ghost): the camera then follows the midpoint of the two.
    """
    base_pos = np.asarray(base_pos, dtype=float).reshape(-1, 3)
    n = len(base_pos)
    spread = 0.0
    if companion is not None:
        companion = np.asarray(companion, dtype=float).reshape(-1, 3)
        spread = float(np.max(np.linalg.norm(companion[:, :2] - base_pos[:, :2], axis=1)))
        top_z = max(float(np.max(base_pos[:, 2])), float(np.max(companion[:, 2])))
        base_pos = np.column_stack([(base_pos[:, :2] + companion[:, :2]) / 2, base_pos[:, 2]])
        base_pos[:, 2] = top_z
    width = max(1, min(n, round(SMOOTHING_S / max(dt, 1e-9))))
    padded = np.concatenate(
        [np.repeat(base_pos[:1], width // 2, 0), base_pos, np.repeat(base_pos[-1:], width, 0)]
    )
    kernel = np.ones(width) / width
    lookat = np.empty((n, 3))
    for axis in (0, 1):
        lookat[:, axis] = np.convolve(padded[:, axis], kernel, mode="valid")[:n]
    top = float(np.max(base_pos[:, 2])) + BODY_REACH
    lookat[:, 2] = top / 2
    half_fov = math.radians(fovy_deg) / 2
    # The elevation tilts the view: the vertical span seen at the look-at point shrinks by cos.
    tilt = max(math.cos(math.radians(cfg.camera_elevation)), 0.3)
    needed = FRAME_MARGIN * top / 2 / math.tan(half_fov) / tilt
    half_hfov = math.atan(math.tan(half_fov) * aspect)
    across = FRAME_MARGIN * (spread / 2 + BODY_REACH) / math.tan(half_hfov)
    return lookat, max(cfg.camera_distance, needed, across)


class GhostRenderer:
    """Renders the simulation from a camera following the base, plus a reference ghost.

    Args:
        model: the env's model (the ghost reuses it through a second ``MjData``).
        cfg: image size, camera and ghost colour.
        base_body: id of the body the camera follows.
        model_quality: draw with the model's own shadow map size, anti-aliasing and floor
            reflection instead of the cheaper :data:`SHADOW_MAP_SIZE`, :data:`MULTISAMPLES`
            and :data:`REFLECTION` (about twice the frame time in software rendering).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        cfg: RenderConfig,
        base_body: int,
        *,
        model_quality: bool = False,
    ) -> None:
        self._model = model
        self._reflection = True if model_quality else REFLECTION
        self._cfg = cfg
        self._base_body = base_body
        width = min(cfg.width, model.vis.global_.offwidth)
        height = min(cfg.height, model.vis.global_.offheight)
        if (width, height) != (cfg.width, cfg.height):
            raise ValueError(
                f"render size {cfg.width}x{cfg.height} exceeds the model's offscreen buffer "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}; pass smaller "
                "render__width / render__height"
            )
        # The GL context reads the shadow map size and the samples when it is created: lower
        # them for the context only, and leave the caller's model as it was.
        quality = model.vis.quality
        shadow, samples = quality.shadowsize, quality.offsamples
        if not model_quality:
            quality.shadowsize = min(shadow, SHADOW_MAP_SIZE)
            quality.offsamples = min(samples, MULTISAMPLES)
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:  # mujoco.FatalError and GL loader errors of any kind
            import os
            import sys

            backend = os.environ.get("MUJOCO_GL", "(unset: GLFW, needs a display)")
            if sys.platform.startswith("linux"):
                fix = (
                    "set MUJOCO_GL=egl (Mesa: apt-get install libegl1 libegl-mesa0 "
                    "libgl1-mesa-dri) or MUJOCO_GL=osmesa (libosmesa6) before Python starts"
                )
            else:  # no EGL / OSMesa backend on macOS and Windows
                fix = "leave MUJOCO_GL unset (GLFW) and run from a desktop session"
            raise RenderingUnavailableError(
                f"offscreen rendering failed with MUJOCO_GL={backend}: {exc}; {fix}"
            ) from None
        finally:
            quality.shadowsize, quality.offsamples = shadow, samples
        # closed by close(), when collected, or at exit before the modules are torn down
        # (a renderer left open until then fails in its __del__ under osmesa)
        self._close = weakref.finalize(self, self._renderer.close)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.distance = cfg.camera_distance
        self._camera.elevation = cfg.camera_elevation
        self._camera.azimuth = cfg.camera_azimuth
        self._ghost = mujoco.MjData(model)
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()

    @property
    def fovy(self) -> float:
        """Vertical field of view of the camera, deg."""
        return float(self._model.vis.global_.fovy)

    def render(
        self,
        data: mujoco.MjData,
        ghost_qpos: np.ndarray | None,
        *,
        lookat: np.ndarray | None = None,
        distance: float | None = None,
    ) -> np.ndarray:
        """An (H, W, 3) uint8 image of ``data``, with the ghost at ``ghost_qpos`` if given.

        ``data`` needs its kinematics (``mj_kinematics`` or a step). The camera looks at
        ``lookat`` from ``distance`` when given (see :func:`frame_motion`), else at the base
        from the configured distance.
        """
        mujoco.mj_camlight(self._model, data)  # light directions: zero after mj_kinematics only
        cam = self._camera
        cam.lookat[:] = data.xpos[self._base_body] if lookat is None else lookat
        cam.distance = self._cfg.camera_distance if distance is None else distance
        self._renderer.update_scene(data, camera=cam)
        scene = self._renderer.scene
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self._reflection
        # The shadow map of a world light covers a patch around the light's position: carry
        # the lights along with the camera so the robot keeps its shadow metres from the origin.
        for i in range(scene.nlight):
            if not scene.lights[i].headlight:
                scene.lights[i].pos[:2] += cam.lookat[:2]
        if ghost_qpos is not None and self._cfg.ghost:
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
        self._close()
