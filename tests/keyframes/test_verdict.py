"""The editor's failing frames: the frames where each unit test of the configuration fails."""

from __future__ import annotations

import numpy as np

from mimic_envs.robots import load as load_robot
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
