"""The default sampling of a program: one frame per env control step (at least 150), so the
env never plays interpolations between coarse samples; fewer frames, asked for, warn."""

from __future__ import annotations

import warnings

import pytest

from mimic_cli.main import main
from mimic_envs import references
from mimic_envs.robots import load as load_robot
from reference_gen import check_program
from reference_gen.generation_request import GenerationOptions
from reference_gen.validation.executor import (
    MIN_FRAMES,
    control_dt,
    default_frames,
    execute_program,
)

# Marches in place: each leg swings 0.15 s of every 0.6 s, 10 cm up at mid-swing.
MARCH = """
import math
import numpy as np
DURATION = {duration}
CYCLIC = False
AERIAL = False
NOM = np.array([[0.1934, 0.142, -0.258], [0.1934, -0.142, -0.258],
                [-0.1934, 0.142, -0.258], [-0.1934, -0.142, -0.258]])
def base_position(phi):
    return (0.0, 0.0, 0.28)
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    t = phi * DURATION
    out = NOM.copy()
    for leg in range(4):
        s = (t - 0.15 * leg) % 0.6
        if s < 0.15:
            out[leg, 2] += 0.1 * math.sin(math.pi * s / 0.15)
    return out
"""


def march(duration: float) -> str:
    return MARCH.format(duration=duration)


def test_the_control_step_is_the_envs():
    import gymnasium as gym

    env = gym.make("MimicGo2-Trot-v0")
    try:
        assert control_dt(load_robot("go2")) == pytest.approx(env.unwrapped.dt)
    finally:
        env.close()


@pytest.mark.parametrize(("duration", "frames"), [(1.0, 150), (3.0, 151), (4.0, 201), (12.0, 601)])
def test_default_frames_is_one_per_control_step_and_at_least_150(duration, frames):
    assert default_frames(duration, load_robot("go2")) == frames


def test_a_long_program_is_sampled_every_control_step_by_default():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the default never warns
        report = check_program(march(12.0), "go2")
    ref = report.reference
    assert report.passed and ref.num_frames == 601 and ref.meta["frames"] == 601
    assert ref.duration_s / (ref.num_frames - 1) == pytest.approx(0.02)
    # every swing's 10 cm peak is a sample: none is cut by sampling between them
    swing_peaks = ref.foot_pos[:, :, 2].max(axis=0) - ref.foot_pos[0, :, 2]
    assert swing_peaks == pytest.approx([0.1] * 4, abs=2e-3)


def test_a_short_program_keeps_150_frames():
    ref = execute_program(march(1.2), "go2").reference
    assert ref.num_frames == MIN_FRAMES == ref.meta["frames"]


def test_asked_for_frames_below_one_per_control_step_warn_and_go_on():
    with pytest.warns(UserWarning, match=r"^3 frames sample the 3 s motion every 1500 ms") as w:
        ref = execute_program(march(3.0), "go2", frames=3).reference
    assert ref.num_frames == 3  # not refused
    assert len(w) == 1 and "use at least 151 frames" in str(w[0].message)
    assert "\n" not in str(w[0].message)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert execute_program(march(3.0), "go2", frames=151).reference.num_frames == 151
        assert execute_program(march(1.0), "go2", frames=60).reference.num_frames == 60


def test_generation_options_default_to_the_executors_frames():
    assert GenerationOptions().frames is None


def test_mimic_check_samples_by_default_and_warns_on_coarse_frames(tmp_path):
    program = tmp_path / "march.py"
    program.write_text(march(12.0))
    program = str(program)
    assert main(["check", program, "--robot", "go2", "--save", "March"]) == 0
    assert references.load("go2", "March").num_frames == 601
    with pytest.warns(UserWarning, match="150 frames sample the 12 s motion every 80.54 ms") as w:
        assert main(["check", program, "--robot", "go2", "--frames", "150"]) == 0
    assert "use at least 601 frames" in str(w[0].message)


def test_the_coarse_frames_warning_names_the_callers_line():
    # execute_program directly, and through check_program (one level deeper in the package)
    for call in (execute_program, check_program):
        with pytest.warns(UserWarning, match="use at least 201 frames") as w:
            call(march(4.0), "go2", frames=100)
        assert len(w) == 1 and w[0].filename == __file__, (call.__name__, w[0].filename)
