"""KeyframeSession review fixes: input validation, undo steps, turns, wheel speeds, IK branches,
frames, unreachable messages and the robot of a written program."""

from __future__ import annotations

import numpy as np
import pytest

from mimic_envs import references
from mimic_envs.ground import rotations
from mimic_envs.references import MIN_DURATION_S
from reference_gen.keyframes import Keyframe, KeyframeSession, Timing, UnreachableTargetError
from reference_gen.keyframes.simplify import load_motion
from reference_gen.keyframes.turns import euler_turn
from reference_gen.validation.executor import default_frames


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda s: s.set_base_pose(0, pos=(np.nan, 0.0, 0.3)), "base_pos"),
        (lambda s: s.set_base_pose(0, rpy=(0.0, np.inf, 0.0)), "base_rpy"),
        (lambda s: s.set_foot(0, "FL", (np.nan, 0.142, -0.3)), "FL foot target"),
        (lambda s: s.set_wheel_vel(0, (np.nan, 0.0, 0.0, 0.0)), "wheel_vel"),
        (lambda s: s.set_joints(0, [np.nan] * 12), "FL_hip_joint"),
        (lambda s: s.set_timing(cycle_offset=(np.nan, 0.0, 0.0)), "cycle_offset"),
    ],
)
def test_non_finite_values_are_refused_naming_the_field(edit, field):
    s = KeyframeSession("go2w")
    before = s.keyframes[0]
    with pytest.raises(ValueError, match=field):
        edit(s)
    assert s.keyframes[0].same_as(before)
    assert s.check("C4").passed  # nothing non-finite got in: the check still reports


def test_wrong_counts_and_contact_flags_are_one_line_errors():
    s = KeyframeSession("go2w")
    with pytest.raises(ValueError, match=r"cycle_offset needs 3 values \(x, y, yaw\), got 2"):
        s.set_timing(cycle_offset=(1.0, 0.0))
    with pytest.raises(ValueError, match=r"wheel_vel needs 4 values \(FL, FR, RL, RR\), got 3"):
        s.set_wheel_vel(0, (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="True, False or None"):
        s.set_contacts(0, ["no", "no", "no", "no"])
    s.set_contacts(0, (np.bool_(True), None, False, None))
    assert s.keyframes[0].contacts == (True, None, False, None)
    with pytest.raises(ValueError, match="non-finite"):
        Keyframe(0.0, (0, 0, np.inf), (0, 0, 0), np.zeros((4, 3)))


def test_duration_below_the_reference_minimum_is_refused():
    with pytest.raises(ValueError, match=f"between {MIN_DURATION_S:g} and 60 seconds"):
        KeyframeSession("go2", duration_s=0.05)
    s = KeyframeSession("go2")
    with pytest.raises(ValueError, match=r"got 0\.05"):
        s.set_timing(duration_s=0.05)
    assert s.duration_s == 1.0
    s.set_timing(duration_s=MIN_DURATION_S)
    assert s.check("C4").reference is not None


# ---------------------------------------------------------------- undo
def test_every_scripted_edit_is_its_own_undo_step():
    s = KeyframeSession("go2")
    f0 = s.keyframes[0].feet[0].copy()
    s.set_foot(0, "FL", (0.20, 0.142, -0.30))
    s.set_foot(0, "FL", (0.22, 0.142, -0.30))  # same leg, within a second: still two steps
    assert s.undo()
    np.testing.assert_allclose(s.keyframes[0].feet[0], (0.20, 0.142, -0.30))
    assert s.undo()
    np.testing.assert_allclose(s.keyframes[0].feet[0], f0)


def test_an_edit_right_after_an_undo_can_be_undone():
    s = KeyframeSession("go2")
    f0 = s.keyframes[0].feet[0].copy()
    drag = ("foot", 0, "FL")
    s.set_foot(0, "FL", (0.20, 0.142, -0.30), group=drag)
    assert s.undo()
    s.set_foot(0, "FL", (0.22, 0.142, -0.30), group=drag)  # the same drag group, < 1 s later
    assert s.undo()
    np.testing.assert_allclose(s.keyframes[0].feet[0], f0)


def test_one_drag_group_is_one_undo_step():
    s = KeyframeSession("go2")
    z0 = s.keyframes[0].base_pos[2]
    for z in (0.30, 0.29, 0.27):
        s.set_base_pose(0, pos=(0.0, 0.0, z), group=("base", 0))
    assert s.undo()
    assert s.keyframes[0].base_pos[2] == pytest.approx(z0)


# ---------------------------------------------------------------- turns
@pytest.mark.parametrize("pitch", [2 * np.pi, 4.0, np.pi])
def test_a_half_turn_or_more_between_keyframes_is_refused(pitch):
    s = KeyframeSession("go2w", duration_s=1.0, aerial=True)
    s.duplicate_keyframe(0, 1.0)
    with pytest.raises(ValueError, match=r"keyframes 0 \(phase 0.000\) and 1 \(phase 1.000\)"):
        s.set_base_pose(1, rpy=(0.0, pitch, 0.0))
    s.set_base_pose(1, rpy=(0.0, 3.0, 0.0))  # under half a turn: the way the angles count
    ref = s.to_reference(frames=101)
    mid = rotations.quat_to_euler(ref.base_quat[50])
    assert mid[1] == pytest.approx(1.5, abs=1e-6)


def test_cyclic_wrap_with_its_yaw_offset_is_checked_too():
    s = KeyframeSession("go2w", cyclic=True)
    with pytest.raises(ValueError, match="one cycle later"):
        s.set_timing(cycle_offset=(0.0, 0.0, 3.5))
    s.add_keyframe(0.5, s.keyframes[0].replace(base_rpy=(0.0, 0.0, 1.75)))
    s.set_timing(cycle_offset=(0.0, 0.0, 3.5))  # two 1.75 rad steps per cycle


def test_euler_turn_is_the_rotation_angle_for_one_axis_and_bounds_it_otherwise():
    assert euler_turn((0, 0, 0), (0, 2.0, 0)) == pytest.approx(2.0)
    assert euler_turn((0.3, 0, 0), (0.3, 0, -1.0)) == pytest.approx(1.0)
    a, b = np.array([0.4, 0.3, -0.2]), np.array([1.1, 0.9, 0.6])
    angle = rotations.quat_angle(rotations.quat_from_euler(a), rotations.quat_from_euler(b))
    assert angle <= euler_turn(a, b) + 1e-9


def test_a_flip_opened_as_two_keyframes_keeps_each_gap_under_half_a_turn():
    flip = references.load("go2w", "FrontFlip")
    s = KeyframeSession.from_reference(flip, max_keyframes=2)
    pitch = [k.base_rpy[1] for k in s.keyframes]
    assert len(pitch) > 2
    assert max(np.diff(pitch)) < np.pi
    assert pitch[-1] - pitch[0] == pytest.approx(2 * np.pi, abs=0.05)  # still a full flip
    assert s.open_note and "at most 2 asked for" in s.open_note and "mm" in s.open_note
    assert KeyframeSession.from_reference(flip).open_note is None  # within the tolerances


# ---------------------------------------------------------------- wheels
def _roll_forward() -> KeyframeSession:
    s = KeyframeSession("go2w", duration_s=2.0)
    z = s.keyframes[0].base_pos[2]
    s.duplicate_keyframe(0, 0.5)
    s.set_base_pose(1, pos=(0.2, 0.0, z))
    s.duplicate_keyframe(0, 1.0)
    s.set_base_pose(2, pos=(1.0, 0.0, z))
    return s


def test_keying_one_keyframes_wheel_speed_leaves_the_others_rolling():
    s = _roll_forward()
    rolling = s.to_reference(frames=101).wheel_vel
    s.set_wheel_vel(1, (0.0, 0.0, 0.0, 0.0))  # lock the wheels at phase 0.5 only
    ref = s.to_reference(frames=101)
    np.testing.assert_allclose(ref.wheel_vel[[0, 100]], rolling[[0, 100]], atol=1e-9)
    np.testing.assert_allclose(ref.wheel_vel[50], 0.0, atol=1e-9)
    s.set_wheel_vel(1, None)
    s.set_wheel_vel(1, rolling[50])  # keyed to its own rolling speed
    assert s.check("C6").passed, s.check("C6").summary()


def test_a_reopened_rolling_motion_keeps_rolling_when_retimed():
    s = KeyframeSession.from_reference(references.load("go2w", "WheelieRoll"))
    assert all(k.wheel_vel is None for k in s.keyframes)  # its program's rolling is rolling
    s.set_timing(duration_s=4.0)
    report = s.check("C6")
    assert report.tests["wheel_slip"].passed, report.tests["wheel_slip"].message


def test_a_wheel_spun_in_the_air_stays_keyed_when_reopened():
    ref = references.load("go2w", "SpinTransition")
    s = KeyframeSession.from_reference(ref)
    assert any(k.wheel_vel is not None for k in s.keyframes)
    out = s.to_reference()
    assert np.abs(out.wheel_vel - ref.wheel_vel).max() < 0.6


# ---------------------------------------------------------------- IK branches
def _thigh_over(frames: int) -> tuple[KeyframeSession, np.ndarray]:
    s = KeyframeSession("go2", duration_s=1.0)
    s.duplicate_keyframe(0, 1.0)
    q = np.array(s.spec.default_pose, dtype=float)
    q[1], q[2] = 3.0, -1.0  # FL thigh swung over: the foot above the hip
    i = s.add_keyframe(0.5)
    s.set_joints(i, q)
    return s, q


@pytest.mark.parametrize("frames", [150, 151])
def test_direct_joint_angles_hold_around_their_keyframe_on_any_grid(frames):
    s, q = _thigh_over(frames)
    ref = s.to_reference(frames=frames)
    near = np.abs(np.linspace(0, 1, frames) - 0.5) < 0.02
    np.testing.assert_allclose(ref.joint_pos[near, :3], np.tile(q[:3], (near.sum(), 1)), atol=0.02)
    report = s.check("C7", frames=frames)
    assert report.tests["joint_limits"].passed, report.tests["joint_limits"].message
    assert report.tests["joint_speed"].passed, report.tests["joint_speed"].message


# ---------------------------------------------------------------- frames
def test_frames_follow_the_duration_at_the_control_rate():
    s = KeyframeSession("go2", duration_s=20.0)
    assert s.frames == 1001 and s.to_reference().num_frames == 1001
    s.duplicate_keyframe(0, 0.49)
    s.duplicate_keyframe(0, 0.51)
    s.duplicate_keyframe(0, 1.0)
    i = s.add_keyframe(0.5)
    f = s.keyframes[i].feet[0]
    s.set_foot(i, "FL", (f[0], f[1], f[2] + 0.10))
    ref = s.to_reference()
    assert ref.foot_pos[:, 0, 2].max() - ref.foot_pos[0, 0, 2] == pytest.approx(0.10, abs=1e-3)
    s.set_timing(duration_s=1.0)
    assert s.frames == 150
    fixed = KeyframeSession("go2", duration_s=20.0, frames=120)
    assert fixed.frames == 120 and KeyframeSession.from_dict(fixed.to_dict()).frames == 120
    assert KeyframeSession.from_dict(s.to_dict()).fixed_frames is None


@pytest.mark.parametrize(("duration", "frames"), [(2.98, 150), (2.99, 151), (3.51, 176)])
def test_frames_follow_the_executors_rule(duration, frames):
    # one rule with `mimic check`: n = round(duration / control_dt) steps, n + 1 frames
    s = KeyframeSession("go2w", duration_s=duration)
    assert s.frames == default_frames(duration, s.spec) == frames


# ---------------------------------------------------------------- unreachable messages
def test_a_target_inside_the_hips_sideways_offset_says_so():
    s = KeyframeSession("go2")
    with pytest.raises(UnreachableTargetError, match="from the FL hip's rotation axis") as info:
        s.set_foot(0, "FL", (0.19, 0.05, 0.0))
    assert "out sideways" in str(info.value) and "closer to the hip" not in str(info.value)


def test_a_target_too_close_to_the_thigh_joint_names_the_calf_limit():
    s = KeyframeSession("go2")
    with pytest.raises(UnreachableTargetError, match="too close") as info:
        s.set_foot(0, "FL", (0.19, 0.142, 0.0))
    msg = str(info.value)
    assert "calf at -3.135 rad, past its limit -2.723" in msg and "away from the hip" in msg
    assert info.value.distance > 0.05


# ---------------------------------------------------------------- programs
def test_a_written_program_names_its_robot_and_opens_only_for_it(trot_session, tmp_path):
    path = tmp_path / "trot.py"
    path.write_text(trot_session.to_program())
    assert "ROBOT = 'go2w'" in path.read_text()
    assert load_motion(path).robot == "go2w"  # no --robot needed
    with pytest.raises(ValueError, match="is a go2w program"):
        load_motion(path, "go2")


def test_timing_checks_its_own_values():
    with pytest.raises(ValueError, match="cycle_offset"):
        Timing(1.0, True, False, (0.0, np.inf, 0.0))
