"""Videos of kinematic references (``mimic render``) and of rollouts (``mimic eval --video``).

Rendering is offscreen through MuJoCo; set ``MUJOCO_GL=egl`` (or ``osmesa``) before
``mujoco`` is imported. Writing ``.mp4`` needs ``imageio`` with ``imageio-ffmpeg`` (the
``[render]`` extra); ``.gif`` needs ``imageio`` only.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import mujoco
import numpy as np

from mimic_envs.references import Reference
from mimic_envs.robots import load as load_robot


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: float = 30.0) -> Path:
    """Write RGB frames (H, W, 3 uint8) to ``.mp4`` or ``.gif``.

    Raises:
        ValueError: another file extension, or no frames.
        ImportError: imageio (or its ffmpeg plugin for mp4) is missing; the message says what
            to install.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"video path {path} must end in .mp4 or .gif")
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise ImportError(
            "writing videos needs imageio: pip install 'mimicagent[render]'"
        ) from None
    frames = list(frames)
    if not frames:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ImportError(
                "writing .mp4 needs imageio-ffmpeg: pip install 'mimicagent[render]' "
                "(or write a .gif)"
            ) from None
        with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=8, quality=7) as w:
            for f in frames:
                w.append_data(f)
    else:
        imageio.mimsave(path, frames, duration=1000.0 / fps, loop=0)
    return path


def reference_qpos(reference: Reference, t: np.ndarray) -> np.ndarray:
    """Full MuJoCo ``qpos`` (N, nq) of the reference at times ``t`` in cycles (0 .. loops).

    Cyclic references continue past one cycle with the root offset carried forward
    (:meth:`Reference.cycle_transform`); non-cyclic ones hold their last frame.
    """
    from mimic_envs import rotations

    spec = load_robot(reference.robot)
    t = np.asarray(t, dtype=float)
    if reference.cyclic:  # t in (k, k + 1] is cycle k at phase t - k
        cycles = np.maximum(np.ceil(t).astype(int) - 1, 0)
        frame = reference.sample(t - cycles)
    else:
        cycles = np.zeros(len(t), dtype=int)
        frame = reference.sample(np.clip(t, 0.0, 1.0))
    qpos = np.tile(np.asarray(spec.home_qpos), (len(t), 1))
    for i, k in enumerate(cycles):
        yaw, shift = reference.cycle_transform(int(k))
        qz = rotations.quat_from_yaw(yaw)
        qpos[i, 0:3] = rotations.quat_rotate(qz, frame.base_pos[i]) + shift
        qpos[i, 3:7] = rotations.quat_mul(qz, frame.base_quat[i])
    qpos[:, spec.leg_qpos_adr] = frame.joint_pos
    return qpos


def render_reference(
    reference: Reference,
    path: str | Path,
    *,
    fps: float = 30.0,
    loops: int = 2,
    width: int = 640,
    height: int = 480,
) -> Path:
    """Render the kinematic reference (no physics) with a camera following the base.

    Args:
        reference: the reference to show.
        path: ``.mp4`` or ``.gif`` output.
        fps: video frame rate (the reference is resampled to it, real time).
        loops: cycles to show for cyclic references (non-cyclic ones play once).
        width: image width, px.
        height: image height, px.
    """
    from mimic_envs.envs.config import RenderConfig
    from mimic_envs.envs.rendering import GhostRenderer

    spec = load_robot(reference.robot)
    model = spec.compile_model()
    data = mujoco.MjData(model)
    n_loops = loops if reference.cyclic else 1
    n = max(2, round(reference.duration_s * n_loops * fps) + 1)
    qpos = reference_qpos(reference, np.linspace(0.0, n_loops, n))
    renderer = GhostRenderer(
        model, RenderConfig(width=width, height=height, ghost=False), model.body(spec.base_body).id
    )
    frames = []
    try:
        for q in qpos:
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            frames.append(renderer.render(data, None).copy())
    finally:
        renderer.close()
    return write_video(frames, path, fps=fps)
