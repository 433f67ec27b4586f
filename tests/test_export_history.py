"""policy.json's history frame is read from the layouts (the pool columns of one frame), not
from channel names."""

from __future__ import annotations

import dataclasses

import numpy as np

from mimic_envs.envs import observations
from mimic_envs.export import history_frame


def test_the_history_frame_is_the_student_proprio_channels():
    for layouts in observations.robot_layouts():
        assert history_frame(layouts) == list(observations.STUDENT_PROPRIO)


def test_the_history_frame_of_the_eureka_envs_is_their_own():
    from reference_gen.eureka.env_observations import EurekaObservation

    obs = EurekaObservation(16, 50, True)
    assert history_frame(obs.layouts) == list(obs.proprio_names)


def test_a_frame_channel_without_the_proprio_prefix_is_named():
    """A frame is whatever the layout gathers, whatever its channels are called."""
    go2, _ = observations.robot_layouts()
    pool = {("task/clock" if n == "proprio/joint_pos" else n): sl for n, sl in go2.pool.items()}
    renamed = dataclasses.replace(go2, pool=pool)
    frame = history_frame(renamed)
    assert "task/clock" in frame and len(frame) == len(observations.STUDENT_PROPRIO)
    assert sum(pool[n].stop - pool[n].start for n in frame) == len(go2.student_proprio_index)
    assert np.array_equal(
        np.concatenate([np.arange(pool[n].start, pool[n].stop) for n in frame]),
        go2.student_proprio_index,
    )
