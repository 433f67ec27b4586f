"""The editor's failing frames: the frames where each unit test of the configuration fails."""

from __future__ import annotations

import numpy as np
import pytest

from mimic_envs.robots import load as load_robot
from reference_gen import check_program
from reference_gen.keyframes.verdict import failing_frames
from reference_gen.validation.unit_tests import CONFIGS, run_unit_tests


def test_failing_frames_are_the_frames_the_failed_test_names(trot_session):
    spec = load_robot("go2w")
    trot_session.set_base_pose(1, pos=(0.0625, 0.0, 0.05))  # below the 0.1 m minimum
    ref = trot_session.to_reference()
    report = run_unit_tests(ref, "C4", spec=spec)
    assert not report.tests["base_height"].passed
    for config in CONFIGS:
        frames = failing_frames(ref, spec, config)
        assert set(frames) <= set(CONFIGS[config])
    fails = failing_frames(ref, spec, "C4")
    low = np.flatnonzero(ref.base_pos[:, 2] < 0.1)
    assert low.size and np.array_equal(fails["base_height"], low)


STAND = """
import math
import numpy as np
DURATION = 1.0
CYCLIC = True
AERIAL = False
def base_position(phi):
    return (0.0, 0.0, {z})
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    z = {foot_z} - {z}
    dx = {slide} * math.sin(2 * math.pi * phi)
    return np.array([[0.19 + dx, 0.142, z], [0.19 + dx, -0.142, z], [-0.19 + dx, 0.142, z],
                     [-0.19 + dx, -0.142, z]])
"""


def _reference(z=0.26, foot_z=0.022, slide=0.0):
    report = check_program(STAND.format(z=z, foot_z=foot_z, slide=slide), "go2", config="C0")
    assert report.error is None, report.summary()
    return report.reference


@pytest.mark.parametrize(
    ("case", "kwargs", "failing"),
    [
        ("standing", {}, set()),
        ("base too low", {"z": 0.08}, {"base_height", "joint_limits"}),  # knees fold past range
        ("feet sink 3 cm", {"foot_z": -0.008}, {"ground_penetration"}),
        # low feet that slide are not planted: no contact most of the time (the rule of the
        # test; a clearance-only rule would call them grounded and highlight nothing)
        ("feet slide along the ground", {"slide": 0.06}, {"feet_air_time"}),
    ],
)
def test_failing_frames_agree_with_the_verdict(case, kwargs, failing):
    spec = load_robot("go2")
    ref = _reference(**kwargs)
    for config in CONFIGS:
        report = run_unit_tests(ref, config, spec=spec)
        frames = failing_frames(ref, spec, config)
        for name, idx in frames.items():
            assert (idx.size > 0) == (not report.tests[name].passed), (case, config, name)
        assert {n for n, idx in frames.items() if idx.size} == failing & set(CONFIGS[config])
