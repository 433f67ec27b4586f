"""KeyframeSession: authoring, reopening, mirroring, IK errors, saving and programs."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from mimic_envs import references
from mimic_envs.ground import rotations
from reference_gen import check_program
from reference_gen.keyframes import Keyframe, KeyframeSession, UnreachableTargetError


def test_trot_from_four_keyframes_passes_c4_and_becomes_an_env(trot_session, isolated_mimic_home):
    assert len(trot_session.keyframes) == 4
    report = trot_session.check("C4")
    assert report.passed, report.summary()
    path = trot_session.save("KeyTrot")
    ref = references.load_file(path)
    assert ref.meta["generator"] == "keyframe"
    assert ref.meta["num_keyframes"] == 4
    assert ref.meta["editing_time_s"] >= 0.0
    assert ref.meta["unit_tests"]["passed"] is True
    code = (
        "import gymnasium as gym, mimic_envs; "
        "env = gym.make('MimicGo2W-KeyTrot-v0'); env.reset(seed=0); "
        "env.step(env.action_space.sample()); print('ok')"
    )
    env = {**os.environ, "MIMIC_HOME": str(isolated_mimic_home)}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")


def _max_errors(a, b):
    return (
        np.abs(a.base_pos - b.base_pos).max(),
        np.linalg.norm(a.foot_pos - b.foot_pos, axis=-1).max(),
        rotations.quat_angle(a.base_quat, b.base_quat).max(),
        np.abs(a.joint_pos - b.joint_pos).max(),
    )


def test_frontflip_reopened_and_saved_unchanged_is_the_original(isolated_mimic_home):
    original = references.load("go2w", "FrontFlip")
    session = KeyframeSession.from_reference(original)
    assert len(session.keyframes) < original.num_frames  # reduced to keyframes, not a copy
    path = session.save("FlipAgain")
    again = references.load_file(path)
    assert again.num_frames == original.num_frames
    pos, foot, rot, joint = _max_errors(again, original)
    assert pos <= 1e-3 and foot <= 1e-3, (pos, foot)
    assert rot <= 0.01 and joint <= 0.01, (rot, joint)
    assert (again.contacts == original.contacts).all()
    # a reference made with the editor reopens with exactly its keyframes
    reopened = KeyframeSession.from_file(path)
    assert len(reopened.keyframes) == len(session.keyframes)
    assert all(a.same_as(b) for a, b in zip(reopened.keyframes, session.keyframes, strict=True))


def test_unreachable_foot_target_names_the_leg_and_distance():
    s = KeyframeSession("go2w")
    before = s.keyframes[0]
    with pytest.raises(UnreachableTargetError) as info:
        s.set_foot(0, "RL", (-0.19, 0.14, -0.70))
    msg = str(info.value)
    assert info.value.leg == "RL"
    assert "RL" in msg and "out of reach" in msg
    assert f"{info.value.distance:.3f} m" in msg
    assert 0.2 < info.value.distance < 0.3
    assert s.keyframes[0].same_as(before)  # nothing clamped, nothing changed


def test_joint_limit_is_reported_not_clamped():
    s = KeyframeSession("go2w")
    with pytest.raises(UnreachableTargetError, match="outside its range"):
        s.set_joints(0, np.r_[2.0, 0.8, -1.5, np.tile([0.0, 0.8, -1.5], 3)])


@pytest.mark.parametrize("plane", ["left-right", "front-rear"])
def test_mirroring_twice_is_the_identity(trot_session, plane):
    k = trot_session.keyframes[1].replace(
        base_rpy=(0.1, -0.2, 0.3),
        wheel_vel=(1.0, 2.0, 3.0, 4.0),
        contacts=(True, None, False, None),
    )
    once = k.mirrored(plane)
    assert not once.same_as(k)
    assert once.mirrored(plane).same_as(k)
    before = trot_session.keyframes[1]
    trot_session.mirror(1, plane)
    assert not trot_session.keyframes[1].same_as(before)
    trot_session.mirror(1, plane)
    assert trot_session.keyframes[1].same_as(before)


def test_left_right_mirror_swaps_legs_with_sign_flips():
    s = KeyframeSession("go2w")
    s.set_foot(0, "FL", (0.25, 0.16, -0.30))
    q = s.joint_pos(0)
    s.set_joints(0, q)
    m = s.keyframes[0].mirrored("left-right")
    np.testing.assert_allclose(m.feet[1], [0.25, -0.16, -0.30], atol=1e-9)
    np.testing.assert_allclose(m.joint_pos[3:6], q[0:3] * [-1, 1, 1], atol=1e-12)


def test_program_reproduces_the_keyframes(trot_session):
    ref = trot_session.to_reference()
    report = check_program(trot_session.to_program(), "go2w")
    assert report.passed, report.summary()
    out = report.reference
    pos, foot, rot, joint = _max_errors(out, ref)
    assert max(pos, foot, rot, joint) < 1e-6
    np.testing.assert_allclose(out.wheel_vel, ref.wheel_vel, atol=1e-6)


def test_editing_operations_and_undo(trot_session):
    s = trot_session
    n = len(s.keyframes)
    i = s.duplicate_keyframe(1, 0.4)
    assert len(s.keyframes) == n + 1 and s.keyframes[i].phase == 0.4
    i = s.move_keyframe(i, 0.6)
    assert s.keyframes[i].phase == 0.6
    with pytest.raises(ValueError, match="two keyframes at phase"):
        s.move_keyframe(i, 0.5)
    with pytest.raises(ValueError, match="outside"):
        s.add_keyframe(1.0)  # cyclic: phase 1 is phase 0 again
    s.delete_keyframe(i)
    assert len(s.keyframes) == n
    s.set_timing(duration_s=0.8, aerial=True)
    assert s.duration_s == 0.8 and s.aerial
    assert s.undo() and s.duration_s == 0.5
    assert s.undo() and len(s.keyframes) == n + 1
    assert s.redo() and len(s.keyframes) == n


def test_added_keyframe_takes_the_interpolated_pose(trot_session):
    pose = trot_session.sample(0.6)
    i = trot_session.add_keyframe(0.6)
    k = trot_session.keyframes[i]
    np.testing.assert_allclose(k.feet, pose.feet[0], atol=1e-12)
    np.testing.assert_allclose(k.base_pos, pose.base_pos[0], atol=1e-12)


def test_contacts_derived_from_height_and_overridable(trot_session):
    ref = trot_session.to_reference(frames=101)
    assert ref.contacts[0].all()  # every wheel on the ground at phase 0
    assert not ref.contacts[25, 1] and ref.contacts[25, 0]  # FR swings, FL stands
    trot_session.set_contacts(1, (None, True, None, None))
    assert trot_session.to_reference(frames=101).contacts[25, 1]


def test_wheels_roll_where_the_axle_moves_on_the_ground():
    s = KeyframeSession("go2w", duration_s=1.0)
    k = s.keyframes[0]
    s.add_keyframe(1.0, k.replace(base_pos=k.base_pos + np.array([0.5, 0.0, 0.0])))
    ref = s.to_reference(frames=51)
    speed = np.gradient(ref.base_pos[:, 0], ref.dt)
    np.testing.assert_allclose(ref.wheel_vel[25], speed[25] / 0.086, rtol=1e-2)
    s.set_wheel_vel(0, (0.0, 0.0, 0.0, 0.0))
    s.set_wheel_vel(1, (0.0, 0.0, 0.0, 0.0))
    # both keyed at 0 of a constant-speed roll: the difference from rolling is the same
    # everywhere, so the wheels hold still throughout
    assert np.abs(s.to_reference(frames=51).wheel_vel).max() < 1e-9


def test_keyframe_dict_round_trip():
    k = Keyframe(0.3, (0, 0, 0.4), (0, 0.1, 0), np.zeros((4, 3)), contacts=(True, None, None, None))
    assert Keyframe.from_dict(k.to_dict()).same_as(k)


def test_reopening_with_fewer_keyframes_is_coarser_but_valid():
    original = references.load("go2w", "FrontFlip")
    coarse = KeyframeSession.from_reference(original, max_keyframes=12)
    assert len(coarse.keyframes) == 12
    assert coarse.keyframes[0].phase == 0.0 and coarse.keyframes[-1].phase == 1.0
    assert coarse.to_reference().num_frames == original.num_frames


def test_replace_with_names_the_new_motion_before_its_listeners_run():
    session = KeyframeSession("go2w", duration_s=1.0)
    other = KeyframeSession("go2w", duration_s=2.0, frames=333, skill="OtherMotion")
    other.add_keyframe(0.5)
    seen = []
    session.add_listener(lambda: seen.append((session.skill, session.frames)))
    session.replace_with(other)
    assert seen == [("OtherMotion", 333)]
    assert session.check().reference.num_frames == 333


def test_a_failed_replace_with_keeps_the_name_and_frames(monkeypatch):
    session = KeyframeSession("go2w", frames=200, skill="Mine")
    other = KeyframeSession("go2w", frames=300, skill="Theirs")

    def refuse(*args, **kwargs):
        raise ValueError("refused")

    monkeypatch.setattr(session, "_commit", refuse)
    with pytest.raises(ValueError, match="refused"):
        session.replace_with(other)
    assert (session.skill, session.fixed_frames) == ("Mine", 200)


def test_undoing_a_load_brings_back_the_name_and_frames_and_redo_the_loaded_ones():
    session = KeyframeSession("go2w", duration_s=1.0, frames=200, skill="Mine")
    session.add_keyframe(0.5)
    mine = session.keyframes
    other = KeyframeSession("go2w", duration_s=2.0, frames=300, skill="Theirs")
    session.replace_with(other)
    assert session.undo()
    assert (session.skill, session.fixed_frames, session.keyframes) == ("Mine", 200, mine)
    assert session.redo()
    assert (session.skill, session.fixed_frames, session.duration_s) == ("Theirs", 300, 2.0)
    assert session.undo() and session.skill == "Mine"
    assert session.undo() and len(session.keyframes) == 1  # the edit before the load
    assert session.skill == "Mine"


def test_undoing_an_edit_keeps_the_name_a_save_gave(isolated_mimic_home):
    session = KeyframeSession("go2w")
    session.add_keyframe(0.5)
    session.save_with_report("SavedName")
    assert session.undo() and len(session.keyframes) == 1
    assert session.skill == "SavedName"
    assert session.redo() and session.skill == "SavedName"


def test_a_new_session_saves_under_its_default_name(isolated_mimic_home):
    from reference_gen.keyframes.session import DEFAULT_SKILL

    session = KeyframeSession("go2w")
    assert session.skill == DEFAULT_SKILL == "KeyframedMotion"
    path = session.save()
    assert path.name == "KeyframedMotion.npz"
