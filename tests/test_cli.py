"""The ``mimic`` command line: exit codes, one-line errors, and the files it writes."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mimic_cli.main import main

GOOD = """
import math
import numpy as np
DURATION = 1.0
CYCLIC = True
AERIAL = False
def base_position(phi):
    return (0.0, 0.0, 0.30 + 0.02 * math.sin(2 * math.pi * phi))
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    z = 0.022 - base_position(phi)[2]
    return np.array([[0.19, 0.142, z], [0.19, -0.142, z], [-0.19, 0.142, z], [-0.19, -0.142, z]])
"""


@pytest.fixture
def good_program(tmp_path):
    path = tmp_path / "stand.py"
    path.write_text(GOOD)
    return path


def test_list_and_info(capsys):
    assert main(["list"]) == 0
    assert "env id" in capsys.readouterr().out
    assert main(["info", "go2w"]) == 0
    out = capsys.readouterr().out
    assert "12 leg joints + 4 driven wheels" in out and "FL_calf_joint" in out


def test_unknown_robot_is_one_line_error(capsys):
    assert main(["info", "go3"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "error: unknown robot 'go3'; choose one of: go2, go2w (e.g. --robot go2w)"


def test_check_exit_codes(good_program, tmp_path, capsys):
    assert main(["check", str(good_program), "--robot", "go2"]) == 0
    assert "PASSED" in capsys.readouterr().out
    low = tmp_path / "low.py"
    low.write_text(GOOD.replace("0.30 + 0.02", "0.05 + 0.0"))
    assert main(["check", str(low), "--robot", "go2"]) == 1
    assert main(["check", str(tmp_path / "missing.py"), "--robot", "go2"]) == 2
    assert "program file not found" in capsys.readouterr().err


def test_check_json_is_the_report(good_program, capsys):
    main(["check", str(good_program), "--robot", "go2", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert report["passed"] is True and report["config"] == "C4"
    assert set(report["tests"]) == {
        "base_height",
        "joint_limits",
        "feet_air_time",
        "ground_penetration",
    }


def test_check_reports_program_errors(tmp_path, capsys):
    bad = tmp_path / "bad.py"
    bad.write_text("import socket\n" + GOOD)
    assert main(["check", str(bad), "--robot", "go2", "--json"]) == 2
    assert json.loads(capsys.readouterr().out)["error"]["kind"] == "forbidden_import"


def test_check_save_registers_skill(good_program, isolated_mimic_home, capsys):
    assert main(["check", str(good_program), "--robot", "go2", "--save", "Stand"]) == 0
    assert "MimicGo2-Stand-v0" in capsys.readouterr().out
    assert (isolated_mimic_home / "references" / "go2" / "Stand.npz").is_file()
    assert main(["check", str(good_program), "--robot", "go2", "--save", "Stand"]) == 2
    assert "already exists" in capsys.readouterr().err


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_render_writes_a_playable_video(good_program, tmp_path, suffix):
    imageio = pytest.importorskip("imageio.v2")
    assert main(["check", str(good_program), "--robot", "go2", "--save", "Stand"]) == 0
    out = tmp_path / f"stand{suffix}"
    assert (
        main(
            ["render", "Stand", "-o", str(out), "--width", "160", "--height", "120", "--loops", "1"]
        )
        == 0
    )
    reader = imageio.get_reader(out)
    frames = [f for f in reader]
    assert len(frames) >= 25
    assert frames[0].shape[:2] == (120, 160)
    assert frames[0].std() > 5  # not a blank image


def test_render_unknown_skill(capsys):
    assert main(["render", "NoSuchSkill", "-o", "x.mp4"]) == 2
    assert "no reference named 'NoSuchSkill'" in capsys.readouterr().err


def _console_script() -> str:
    """The installed ``mimic`` script: the venv's bin next to this Python, else PATH."""
    beside = Path(sys.executable).with_name("mimic")
    found = str(beside) if beside.is_file() else shutil.which("mimic")
    assert found, "no `mimic` console script: install the package (pip install -e '.[all]')"
    return found


def test_console_script_runs_in_a_fresh_process():
    """The `mimic` entry point of pyproject.toml itself (not `python -m`), as a user runs it."""
    out = subprocess.run(
        [_console_script(), "--help"],
        capture_output=True,
        text=True,
        env={**os.environ},
        check=True,
    ).stdout
    for cmd in ("list", "info", "check", "render", "generate", "train", "eval", "demo"):
        assert cmd in out
    listed = subprocess.run(
        [_console_script(), "list", "--robot", "go2"], capture_output=True, text=True
    )
    assert listed.returncode == 0, listed.stderr
    assert "MimicGo2-Trot-v0" in listed.stdout and "MimicGo2-Bound-v0" in listed.stdout
    bad = subprocess.run(
        [_console_script(), "render", "NoSuchSkill", "-o", "x.mp4"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "no reference named 'NoSuchSkill'" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_render_without_gl_is_a_one_line_error(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "glfw"  # needs a display, and there is none
    out = subprocess.run([sys.executable, "-m", "mimic_cli.main", "render", "FrontFlip", "-o",
                          str(tmp_path / "x.gif"), "--loops", "1"], capture_output=True, text=True,
                         env=env)  # fmt: skip
    assert out.returncode == 2
    assert "error: offscreen rendering failed with MUJOCO_GL=glfw" in out.stderr
    assert "set MUJOCO_GL=egl" in out.stderr


def test_headless_cli_defaults_to_egl(tmp_path):
    env = {
        k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")
    }
    out = subprocess.run([sys.executable, "-m", "mimic_cli.main", "render", "FrontFlip", "-o",
                          str(tmp_path / "x.gif"), "--loops", "1", "--width", "80", "--height", "60"],
                         capture_output=True, text=True, env=env)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "x.gif").stat().st_size > 0
