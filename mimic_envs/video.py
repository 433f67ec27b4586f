"""Videos of kinematic references (``mimic render``) and of policy rollouts (``mimic eval
--video``, ``mimic demo``, :func:`~mimic_envs.evaluation.evaluate_policy`'s ``video``).

Both draw through :class:`mimic_envs.envs.rendering.GhostRenderer`, with one camera and one
lighting: the whole motion is known before the first frame is drawn (the reference's
keyframes, or a rollout recorded first), so :func:`~mimic_envs.envs.rendering.frame_motion`
can frame it, flips included. A rollout video replays recorded states kinematically, so it
can use fewer frames than control steps (``fps``) at no cost in physics.

Rendering is offscreen through MuJoCo; set ``MUJOCO_GL=egl`` (or ``osmesa``) before
``mujoco`` is imported. Writing ``.mp4`` needs ``imageio`` with ``imageio-ffmpeg`` (the
``[render]`` extra); ``.gif`` needs ``imageio`` only.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import os
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mimic_envs.ground.files import FILE_MODE
from mimic_envs.references import Reference
from mimic_envs.robots import load as load_robot

MIN_CYCLIC_SECONDS = 4.0
"""``mimic render`` shows cyclic references for at least this long by default, s."""
HOLD_SECONDS = 0.5
"""A non-cyclic reference holds its last frame this long at the end, s."""


def check_video_path(path: str | Path, flag: str = "video path", *, overwrite: bool = True) -> Path:
    """``path`` as a Path if it ends in ``.mp4`` or ``.gif``, the modules that write it are
    installed (:func:`writer_modules`), it can be written (not a folder, in a folder that
    exists or can be made, not read-only: :func:`~mimic_envs.output_paths.check_output_file`)
    and (``overwrite`` False) names no existing file; check it before drawing frames.

    Raises:
        ValueError: another extension (the message names ``flag``).
        FileExistsError: ``path`` exists and ``overwrite`` is False.
        OSError: ``path`` cannot be written (a folder, a read-only folder, a file where a
            folder should be; the message names ``flag``).
        ImportError: a writer module is missing (the message names ``flag`` and the
            ``[render]`` extra).
    """
    from mimic_envs.extras import RENDER_INSTALL, require_modules
    from mimic_envs.output_paths import check_output_file

    path = Path(path).expanduser()
    if path.suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"{flag} {path} must end in .mp4 or .gif")
    check_output_file(path, flag, overwrite=overwrite, make_parents=True)
    require_modules(f"{flag} {path}", writer_modules(path), RENDER_INSTALL)
    return path


def writer_modules(path: str | Path) -> tuple[str, ...]:
    """The modules :func:`write_video` needs for ``path``: imageio, and imageio-ffmpeg for
    ``.mp4``."""
    return ("imageio", "imageio_ffmpeg") if Path(path).suffix.lower() == ".mp4" else ("imageio",)


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: float = 30.0) -> Path:
    """Write RGB frames (H, W, 3 uint8) to ``.mp4`` or ``.gif``: into a temporary file beside
    ``path``, renamed to it once complete (a failed or interrupted write leaves ``path`` as it
    was, and no temporary file).

    ``.mp4`` frames go to the encoder as ``frames`` yields them, so an iterator (e.g.
    :func:`draw_states`) is never held in memory; ``.gif`` frames are collected first.

    Raises:
        ValueError: another file extension, or no frames.
        ImportError: imageio (or its ffmpeg plugin for mp4) is missing; the message says what
            to install.
    """
    path = check_video_path(path)
    suffix = path.suffix.lower()
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise ImportError(
            "writing videos needs imageio: pip install 'mimicagent[render]'"
        ) from None
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ImportError(
                "writing .mp4 needs imageio-ffmpeg: pip install 'mimicagent[render]' "
                "(or write a .gif)"
            ) from None
    frames = iter(frames)
    first = next(frames, None)
    if first is None:
        raise ValueError("no frames to write")
    frames = itertools.chain([first], frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    except OSError as exc:  # name the video, not the temporary file
        raise type(exc)(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    tmp = Path(name)
    try:
        if suffix == ".mp4":
            _write_mp4(imageio, frames, tmp, fps)
        else:
            imageio.mimsave(tmp, list(frames), duration=1000.0 / fps, loop=0)
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _write_mp4(imageio: Any, frames: Iterable[np.ndarray], path: Path, fps: float) -> None:
    writer = imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=8, quality=7)
    try:
        for f in frames:
            writer.append_data(f)
    except BaseException:
        # imageio's Writer.__exit__ skips close() while an exception is in flight: ffmpeg
        # would go on and recreate the file after the caller removed it. Stop it first.
        with contextlib.suppress(Exception):
            writer.close()
        raise
    writer.close()


def reference_qpos(reference: Reference, t: np.ndarray) -> np.ndarray:
    """Full MuJoCo ``qpos`` (N, nq) of the reference at times ``t`` in cycles (0 .. loops).

    Cyclic references continue past one cycle with the root offset carried forward
    (:meth:`Reference.cycle_transform`); non-cyclic ones hold their last frame.
    """
    from mimic_envs.ground import rotations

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


def progress_bar(total: int, desc: str, enabled: bool = True, unit: str = "frame") -> Any:
    """A tqdm bar (``update(n)``, ``close()``), or a silent stand-in (disabled, or no tqdm);
    redrawn about once a minute when stderr is not a terminal
    (:func:`~mimic_envs.progress.paced_tqdm`)."""
    if enabled:
        try:
            from tqdm.auto import tqdm

            from mimic_envs.progress import paced_tqdm

            return paced_tqdm(tqdm, total=total, desc=desc, unit=unit, dynamic_ncols=True)
        except ImportError:
            pass

    class _Silent:
        def update(self, n: int = 1) -> None: ...

        def close(self) -> None: ...

    return _Silent()


def render_states(
    model: mujoco.MjModel,
    base_body: int,
    qpos: np.ndarray,
    dt: float,
    render_cfg: Any,
    ghost_qpos: np.ndarray | None = None,
    progress: bool = False,
    desc: str = "rendering",
) -> list[np.ndarray]:
    """Draw a sequence of states (N, nq), optionally with a ghost pose per frame.

    The camera frames the whole sequence, the ghost included
    (:func:`~mimic_envs.envs.rendering.frame_motion`). :func:`draw_states` yields the same
    frames one at a time.

    Args:
        model: the robot model.
        base_body: id of the body the camera follows.
        qpos: (N, nq) states, one per frame.
        dt: time between frames, s.
        render_cfg: a :class:`~mimic_envs.envs.config.RenderConfig` (size, camera, ghost).
        ghost_qpos: (N, nq) ghost poses, or None for no ghost.
        progress: show a progress bar.
        desc: the bar's label.
    """
    return list(draw_states(model, base_body, qpos, dt, render_cfg, ghost_qpos, progress, desc))


def draw_states(
    model: mujoco.MjModel,
    base_body: int,
    qpos: np.ndarray,
    dt: float,
    render_cfg: Any,
    ghost_qpos: np.ndarray | None = None,
    progress: bool = False,
    desc: str = "rendering",
) -> Iterator[np.ndarray]:
    """The frames of :func:`render_states` (same arguments), each drawn when it is asked for,
    so that :func:`write_video` writes them without holding them all.

    The renderer is made on the first frame and freed when the frames run out, when drawing
    fails, or when the iterator is closed: close one that may be left unfinished (a failed
    write) with :func:`contextlib.closing`, or its GL context lives until it is collected.
    """
    from mimic_envs.envs.rendering import GhostRenderer, frame_motion

    data = mujoco.MjData(model)
    base_adr = model.jnt_qposadr[model.body_jntadr[base_body]]
    ghost_base = None if ghost_qpos is None else ghost_qpos[:, base_adr : base_adr + 3]
    renderer = GhostRenderer(model, render_cfg, base_body)
    bar = None
    try:
        lookat, distance = frame_motion(
            qpos[:, base_adr : base_adr + 3],
            dt,
            render_cfg,
            renderer.fovy,
            render_cfg.width / render_cfg.height,
            companion=ghost_base,
        )
        bar = progress_bar(len(qpos), desc, progress)
        for i, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            ghost = None if ghost_qpos is None else ghost_qpos[i]
            yield renderer.render(data, ghost, lookat=lookat[i], distance=distance).copy()
            bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        renderer.close()


def render_reference(
    reference: Reference,
    path: str | Path,
    *,
    fps: float = 30.0,
    loops: int | None = None,
    width: int = 640,
    height: int = 480,
    progress: bool = False,
) -> Path:
    """Render the kinematic reference (no physics) with a camera following the base.

    Args:
        reference: the reference to show.
        path: ``.mp4`` or ``.gif`` output.
        fps: video frame rate (the reference is resampled to it, real time).
        loops: cycles to show for cyclic references (default: enough for
            :data:`MIN_CYCLIC_SECONDS`, at least 2); non-cyclic ones play once and hold the
            last frame :data:`HOLD_SECONDS`.
        width: image width, px.
        height: image height, px.
        progress: show a progress bar.
    """
    from mimic_envs.envs.config import RenderConfig

    spec = load_robot(reference.robot)
    model = spec.compile_model()
    if reference.cyclic:
        n_loops = loops or max(2, int(np.ceil(MIN_CYCLIC_SECONDS / reference.duration_s)))
        n = max(2, round(reference.duration_s * n_loops * fps) + 1)
        qpos = reference_qpos(reference, np.linspace(0.0, n_loops, n))
    else:
        n = max(2, round(reference.duration_s * fps) + 1)
        qpos = reference_qpos(reference, np.linspace(0.0, 1.0, n))
        qpos = np.concatenate([qpos, np.repeat(qpos[-1:], round(HOLD_SECONDS * fps), 0)])
    cfg = RenderConfig(width=width, height=height, ghost=False)
    base = model.body(spec.base_body).id
    frames = draw_states(model, base, qpos, 1.0 / fps, cfg, progress=progress,
                         desc=Path(path).name)  # fmt: skip
    with contextlib.closing(frames):  # streamed to the writer (see write_rollout)
        return write_video(frames, path, fps=fps)


@dataclass
class Rollout:
    """States of one recorded policy episode, one row per control step."""

    qpos: np.ndarray
    """(T, nq) robot states after each step."""
    ghost_qpos: np.ndarray
    """(T, nq) the reference pose at each step (the ghost)."""
    dt: float
    """Control period, s."""
    reason: str | None
    """Why the episode ended (the env's ``termination_reason``)."""

    @property
    def seconds(self) -> float:
        return len(self.qpos) * self.dt


def record_rollout(
    env_id: str,
    policy: Any,
    *,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    max_seconds: float | None = None,
) -> Rollout:
    """Run ``policy`` for one nominal episode from phase 0 and record its states.

    The same episode as the first nominal one of :func:`mimic_envs.evaluation.evaluate_policy`
    with the same seed and env arguments (the policy's recorded ``env_kwargs`` under
    ``env_kwargs``, with randomization, noise and pushes off:
    :func:`~mimic_envs.evaluation.condition_env_kwargs`; deterministic policies replay it
    exactly).
    """
    import gymnasium as gym

    import mimic_envs  # noqa: F401  (registers ids)
    from mimic_envs.evaluation import condition_env_kwargs

    make_id = env_id if ":" in env_id else f"mimic_envs:{env_id}"
    env = gym.make(make_id, **condition_env_kwargs(policy, env_kwargs, "nominal"))
    u = env.unwrapped
    qpos, ghost = [], []
    max_steps = None if max_seconds is None else max(1, round(max_seconds / u.dt))
    try:
        obs, _ = env.reset(seed=seed, options={"phase": 0.0})
        while True:
            obs, _, terminated, truncated, info = env.step(policy.act(obs))
            q, g = rollout_state(env)
            qpos.append(q)
            ghost.append(g)
            if terminated or truncated or (max_steps and len(qpos) >= max_steps):
                reason = info.get("termination_reason")
                break
    finally:
        env.close()
    return Rollout(np.array(qpos), np.array(ghost), float(u.dt), reason)


def rollout_state(env: Any) -> tuple[np.ndarray, np.ndarray]:
    """One row of a :class:`Rollout` from ``env`` (a Mimic env, after ``step``): the robot's
    ``qpos`` and the ghost's (the same, with the base pose and leg joints of
    ``env.unwrapped.reference_target()``)."""
    u = env.unwrapped
    leg = u.robot_spec.leg_qpos_adr
    q = np.array(u.data.qpos)
    target = u.reference_target()
    g = q.copy()
    g[0:3], g[3:7] = target["base_pos"], target["base_quat"]
    g[leg] = target["joint_pos"][: len(leg)]
    return q, g


def write_rollout(
    rollout: Rollout,
    model: mujoco.MjModel,
    base_body: int,
    path: str | Path,
    render_cfg: Any,
    *,
    progress: bool = False,
    still_at: float | None = None,
) -> np.ndarray | None:
    """Write every recorded state of ``rollout``, with the ghost, to ``path`` at the control
    rate (1 / ``rollout.dt`` fps, real time), at ``render_cfg``'s size; each frame goes to the
    writer as it is drawn (:func:`draw_states`), so memory does not grow with the episode.

    Args:
        rollout: the states (:func:`record_rollout`, :func:`rollout_state`).
        model: the model to draw them with (the env's).
        base_body: id of the body the camera follows.
        path: ``.mp4`` or ``.gif`` output (a ``.gif``'s frames are collected first).
        render_cfg: a :class:`~mimic_envs.envs.config.RenderConfig` (size, camera, ghost).
        progress: show a progress bar.
        still_at: keep the frame drawn at this time, s (the last one past the end).

    Returns:
        That frame (H, W, 3), or None without ``still_at``.
    """
    at = None if still_at is None else min(len(rollout.qpos) - 1, round(still_at / rollout.dt))
    kept: list[np.ndarray] = []

    def keeping(frames: Iterator[np.ndarray]) -> Iterator[np.ndarray]:
        for i, frame in enumerate(frames):
            if i == at:
                kept.append(frame)
            yield frame

    frames = draw_states(model, base_body, rollout.qpos, rollout.dt, render_cfg,
                         rollout.ghost_qpos, progress, Path(path).name)  # fmt: skip
    with contextlib.closing(frames):
        write_video(keeping(frames), path, fps=1.0 / rollout.dt)
    return kept[0] if kept else None


def render_rollout(
    rollout: Rollout,
    robot: str,
    path: str | Path,
    *,
    fps: float = 25.0,
    width: int = 480,
    height: int = 360,
    progress: bool = False,
    render_cfg: Any = None,
    still_at: float | None = None,
) -> np.ndarray | None:
    """Write a recorded rollout, with the reference ghost, as a video (frames streamed to the
    writer: :func:`write_rollout`).

    Args:
        rollout: from :func:`record_rollout`.
        robot: the robot's name (``go2``, ``go2w``).
        path: ``.mp4`` or ``.gif`` output.
        fps: video frame rate; every k-th control step is drawn (k = control rate / fps,
            rounded), and the video plays in real time.
        width: image width, px.
        height: image height, px.
        progress: show a progress bar.
        render_cfg: a :class:`~mimic_envs.envs.config.RenderConfig` for the camera and ghost
            colour (default: the env's defaults); ``width`` and ``height`` replace its size.
        still_at: keep the frame drawn at this time, s (the last one past the end).

    Returns:
        That frame (H, W, 3), or None without ``still_at``.
    """
    from mimic_envs.envs.config import RenderConfig

    spec = load_robot(robot)
    model = spec.compile_model()
    every = max(1, round(1.0 / (fps * rollout.dt)))
    rows = np.arange(0, len(rollout.qpos), every)
    drawn = Rollout(rollout.qpos[rows], rollout.ghost_qpos[rows], rollout.dt * every,
                    rollout.reason)  # fmt: skip
    cfg = dataclasses.replace(render_cfg or RenderConfig(), width=width, height=height)
    return write_rollout(drawn, model, model.body(spec.base_body).id, path, cfg,
                         progress=progress, still_at=still_at)  # fmt: skip
