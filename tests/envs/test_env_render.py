"""Offscreen rendering: an (H, W, 3) uint8 frame with the reference ghost (needs GL)."""

from __future__ import annotations

import numpy as np
import pytest

from mimic_envs.envs.rendering import RenderingUnavailableError


@pytest.fixture
def rendering_env(make_env):
    env = make_env("go2w_trot", render_mode="rgb_array", render__width=160, render__height=120)
    env.reset(seed=0)
    try:
        env.render()
    except RenderingUnavailableError as exc:  # no GL context here; any other error fails
        pytest.skip(str(exc))
    return env


def test_a_renderer_bug_is_an_error_not_a_skip(rendering_env, monkeypatch):
    """Only RenderingUnavailableError skips (the fixture): an error while drawing reaches the
    caller as itself."""
    import mujoco

    def broken(*args, **kwargs):
        raise RuntimeError("update_scene bug")

    monkeypatch.setattr(mujoco.Renderer, "update_scene", broken)
    with pytest.raises(RuntimeError, match="update_scene bug") as info:
        rendering_env.render()
    assert not isinstance(info.value, RenderingUnavailableError)


def test_render_returns_an_rgb_frame(rendering_env):
    frame = rendering_env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image
    rendering_env.step(np.zeros(16))
    assert rendering_env.render().shape == (120, 160, 3)


def test_ghost_is_drawn(rendering_env, make_env):
    u = rendering_env.unwrapped
    u.data.qpos[0] += 0.4  # move the robot away from its reference ghost
    import mujoco

    mujoco.mj_forward(u.model, u.data)
    with_ghost = rendering_env.render()
    plain = make_env(
        "go2w_trot",
        render_mode="rgb_array",
        render__width=160,
        render__height=120,
        render__ghost=False,
    )
    plain.reset(seed=0)
    plain.unwrapped.data.qpos[:] = u.data.qpos
    mujoco.mj_forward(plain.unwrapped.model, plain.unwrapped.data)
    assert np.abs(with_ghost.astype(int) - plain.render().astype(int)).sum() > 0


def test_render_without_mode_returns_none(make_env):
    env = make_env("go2_trot")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


@pytest.mark.parametrize("gl", ["egl", "osmesa"])
def test_an_env_left_rendering_at_exit_closes_quietly(gl, tmp_path):
    """A renderer still open when Python exits is closed before the modules are torn down
    (mujoco's own Renderer.__del__ fails then under osmesa: 'Exception ignored in ...')."""
    import os
    import subprocess
    import sys

    script = (
        "import gymnasium as gym, mimic_envs\n"
        "from mimic_envs.envs.rendering import RenderingUnavailableError\n"
        "env = gym.make('MimicGo2-Trot-v0', render_mode='rgb_array', render__width=64,"
        " render__height=48)\n"
        "env.reset(seed=0)\n"
        "try:\n    env.render()\nexcept RenderingUnavailableError:\n    print('no GL')\n"
    )
    env = {**os.environ, "MUJOCO_GL": gl, "PYOPENGL_PLATFORM": gl, "MIMIC_HOME": str(tmp_path)}
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    if "no GL" in done.stdout or (done.returncode and "ImportError" in done.stderr):
        pytest.skip(f"no {gl} GL here")  # (the failure tested for leaves the exit status 0)
    assert done.returncode == 0, done.stderr
    assert "Exception ignored" not in done.stderr and "Traceback" not in done.stderr, done.stderr
