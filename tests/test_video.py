"""Video camera and lighting: a flip stays in frame, and every video is lit the same way."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401  (registers the env ids)
from mimic_envs import references
from mimic_envs.envs.config import RenderConfig
from mimic_envs.envs.rendering import BODY_REACH, frame_motion
from mimic_envs.video import reference_qpos, render_states


def _angle_below_axis(cam_pos: np.ndarray, forward: np.ndarray, point: np.ndarray) -> float:
    """Vertical angle of ``point`` from the camera's optical axis, deg (+ = below)."""
    d = point - cam_pos
    horiz = np.linalg.norm(d[:2])
    return -math.degrees(math.atan2(d[2], horiz)) - math.degrees(math.asin(-forward[2]))


def test_front_flip_is_framed_from_take_off_to_landing():
    ref = references.load("go2w", "FrontFlip")
    qpos = reference_qpos(ref, np.linspace(0.0, 1.0, 60))
    cfg = RenderConfig()
    lookat, distance = frame_motion(qpos[:, :3], ref.duration_s / 59, cfg)
    el, az = math.radians(cfg.camera_elevation), math.radians(cfg.camera_azimuth)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    half_fov = 45.0 / 2
    top = int(np.argmax(qpos[:, 2]))
    for i in (0, top, len(qpos) - 1):  # standing, top of the flip, landing
        cam = lookat[i] - distance * forward
        highest = qpos[i, :3] + [0, 0, BODY_REACH]
        floor = np.array([qpos[i, 0], qpos[i, 1], 0.0])
        for point in (highest, floor):
            assert abs(_angle_below_axis(cam, forward, point)) < half_fov, (i, point)
    assert np.ptp(lookat[:, 2]) == 0  # no bobbing: the height of the view is fixed


def test_camera_keeps_the_ghost_in_frame():
    n = 50
    robot = np.column_stack([np.zeros(n), np.zeros(n), np.full(n, 0.28)])
    ghost = robot + [1.5, 0.0, 0.0]  # the reference ran 1.5 m ahead
    cfg = RenderConfig()
    lookat, distance = frame_motion(robot, 0.06, cfg, companion=ghost)
    assert lookat[-1, 0] == pytest.approx(0.75)
    alone = frame_motion(robot, 0.06, cfg)[1]
    assert distance > alone


def test_reference_video_is_lit_like_the_env(tmp_path):
    """A state set kinematically once rendered dark (light direction zero): not any more."""
    env = gym.make("mimic_envs:MimicGo2-Trot-v0", render_mode="rgb_array",
                   reference__init_phase="zero", render__ghost=False,
                   render__width=160, render__height=120)  # fmt: skip
    env.reset(seed=0)
    u = env.unwrapped
    u.set_state_from_reference()
    from_env = u.render().astype(float)
    qpos = np.array(u.data.qpos)[None]
    env.close()
    spec = u.robot_spec
    model = spec.compile_model()
    cfg = RenderConfig(width=160, height=120, ghost=False)
    # the env's camera looks at the base; make the video's look there too
    frames = render_states(model, model.body(spec.base_body).id, qpos, 0.02, cfg)
    assert frames[0].shape == (120, 160, 3)
    assert abs(frames[0].mean() - from_env.mean()) < 0.1 * from_env.mean()
