"""The step view, the rollout record and their documentation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mimic_envs import references, robots
from reference_gen.eureka.replay import reference_replay, replay_pair, standing_still
from reference_gen.eureka.rollout import Rollout
from reference_gen.eureka.step_view import FIELDS, StepView, describe, sample_view


def test_step_view_and_rollout_have_the_documented_fields():
    names = [f.name for f in FIELDS]
    assert [f.name for f in dataclasses.fields(StepView)] == [*names, "dt"]
    assert [f.name for f in dataclasses.fields(Rollout)][: len(names) + 1] == [*names, "dt"]


@pytest.mark.parametrize("robot, wheels", [("go2", 0), ("go2w", 4)])
def test_sample_view_shapes_and_read_only(robot, wheels):
    view = sample_view(robots.load(robot), num_robots=3)
    assert view.num_robots == 3 and view.num_wheels == wheels
    assert view.ee_pos.shape == (3, 4, 3) and view.contacts.dtype == bool
    assert view.action.shape == (3, 12 + wheels) and view.time.shape == (3,)
    with pytest.raises(ValueError, match="read-only"):
        view.base_pos[0, 0] = 1.0


def test_step_view_refuses_bad_shapes_and_nan():
    arrays = sample_view(robots.load("go2w"), num_robots=2).arrays()
    with pytest.raises(ValueError, match=r"StepView.joint_pos must have shape \(N, 12\)"):
        StepView(**{**arrays, "joint_pos": np.zeros((2, 11))}, dt=0.02)
    with pytest.raises(ValueError, match="same leading axes"):
        StepView(**{**arrays, "time": np.zeros(3)}, dt=0.02)
    with pytest.raises(ValueError, match="non-finite"):
        StepView(**{**arrays, "base_pos": np.full((2, 3), np.nan)}, dt=0.02)
    with pytest.raises(ValueError, match="dt"):
        StepView(**arrays, dt=0.0)


def test_describe_is_pruned_to_the_robot_and_names_the_skill_clock():
    go2 = describe(robots.load("go2"))
    go2w = describe(robots.load("go2w"), skill="FrontFlip", duration_s=1.65, cyclic=False)
    assert "s.wheel_vel" not in go2 and "s.wheel_vel (N, 4, rad/s" in go2w
    assert "s.ee_pos (N, 4, 3, m, world frame)" in go2w
    assert "one pass of FrontFlip takes 1.65 s; not cyclic" in go2w
    for f in FIELDS:
        assert f"s.{f.name} (" in go2w


def test_replay_follows_the_reference_and_standing_matches_its_length():
    ref = references.load("go2", "Trot")
    replay, stand = replay_pair(ref)
    assert replay.num_steps == stand.num_steps == 100  # four 0.5 s cycles at 50 Hz
    assert replay.num_robots == 1 and replay.label == "reference replay"
    # cycles continue forward: 2 s at 0.6 m/s
    assert replay.base_pos[-1, 0, 0] - replay.base_pos[0, 0, 0] == pytest.approx(1.19, abs=0.02)
    np.testing.assert_allclose(replay.joint_pos[0, 0], ref.joint_pos[0])
    np.testing.assert_array_equal(replay.joint_torque, 0.0)
    np.testing.assert_array_equal(stand.base_lin_vel, 0.0)
    assert stand.base_pos[0, 0, 2] == pytest.approx(robots.load("go2").standing_height)
    np.testing.assert_allclose(
        stand.ee_pos[0, 0, :, 2], robots.load("go2").end_effector_radius, atol=1e-6
    )


def test_non_cyclic_replay_plays_once_and_ends_on_the_last_frame():
    ref = references.load("go2w", "FrontFlip")
    replay = reference_replay(ref)
    np.testing.assert_allclose(replay.base_pos[-1, 0], ref.base_pos[-1], atol=1e-9)
    assert replay.phase[-1, 0] == 1.0


def test_rollout_flat_and_step_agree():
    spec = robots.load("go2w")
    stand = standing_still(spec, 5, duration_s=1.0)
    two = Rollout.from_steps([stand.step(t) for t in range(5)], robot="go2w")
    flat = two.flat(1, 4)
    assert flat.num_robots == 3
    np.testing.assert_array_equal(flat.joint_pos[1], stand.joint_pos[2, 0])
