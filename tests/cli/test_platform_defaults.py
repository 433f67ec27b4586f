"""``mimic`` picks EGL for offscreen rendering only where it exists: on Linux without a
display. macOS and Windows have no EGL (MuJoCo refuses ``MUJOCO_GL=egl`` there, and every
command died on ``import mujoco``); an explicit ``MUJOCO_GL`` always wins."""

import os
import subprocess
import sys

import pytest

PROBE = (
    "import sys; sys.platform = {platform!r}\n"
    "import os, mimic_cli.main\n"
    "print(os.environ.get('MUJOCO_GL'))\n"
)


@pytest.mark.parametrize(
    ("platform", "given", "expected"),
    [("linux", None, "egl"), ("darwin", None, "None"), ("win32", None, "None"),
     ("darwin", "glfw", "glfw"), ("linux", "osmesa", "osmesa")],
)  # fmt: skip
def test_the_default_gl_backend_follows_the_platform(platform, given, expected):
    env = {
        k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")
    }
    if given:
        env["MUJOCO_GL"] = given
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(platform=platform)],
        env=env, capture_output=True, text=True, check=True, timeout=120,
    )  # fmt: skip
    assert out.stdout.strip() == expected
