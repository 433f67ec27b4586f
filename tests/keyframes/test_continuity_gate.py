"""A keyframed motion meets the executor's closure and jump checks before it is saved into the
registry or written as a program; opening it, and its session file, are never refused."""

from __future__ import annotations

import numpy as np
import pytest

from mimic_envs import references
from reference_gen.keyframes import KeyframeSession, MotionRefusedError, Timing
from reference_gen.keyframes.continuity import continuity_error
from reference_gen.validation.continuity import closure_error, discontinuity_error


def jumpy() -> KeyframeSession:
    """Two keyframes 5 ms apart, the second 30 cm away: the base teleports between them."""
    s = KeyframeSession("go2w", duration_s=1.0)
    s.add_keyframe(0.5)
    j = s.add_keyframe(0.505)
    s.set_base_pose(j, pos=(0.3, 0.0, 0.3))
    return s


def wrapping() -> KeyframeSession:
    """A cyclic motion whose last keyframe, 5 ms before phase 1, is far from the first."""
    s = KeyframeSession("go2w", duration_s=1.0, cyclic=True)
    i = s.add_keyframe(0.995)
    s.set_base_pose(i, pos=(0.3, 0.0, 0.3))
    return s


def _registry_files(home) -> list:
    return sorted(p.name for p in home.rglob("*.npz"))


def test_a_jump_is_refused_on_save_and_export_naming_the_keyframes(isolated_mimic_home):
    s = jumpy()
    with pytest.raises(MotionRefusedError) as info:
        s.save("Jumpy")
    msg = str(info.value)
    assert msg.startswith("not saved: the motion jumps between frames")
    assert "keyframes 1 (phase 0.500) and 2 (phase 0.505)" in msg
    assert "move them apart in phase, or make their poses closer" in msg
    assert info.value.error.kind == "discontinuity"
    assert info.value.error.function == "base_position"
    assert _registry_files(isolated_mimic_home) == []
    with pytest.raises(MotionRefusedError, match=r"^program not written: the motion jumps"):
        s.to_program()


def test_the_message_is_the_executors_own(isolated_mimic_home):
    s = jumpy()
    ref = s.to_reference()
    phases = np.linspace(0.0, 1.0, ref.num_frames)
    own = discontinuity_error(s.spec, phases, ref.dt, ref.base_pos, ref.base_quat, ref.joint_pos)
    with pytest.raises(MotionRefusedError) as info:
        s.save("Jumpy")
    assert info.value.error.message.startswith(own.message + "; in the keyframe editor: ")


def test_the_verdict_carries_the_refusal_and_keeps_the_reference():
    report = jumpy().check("C4")
    assert not report.passed and report.score == 0.0
    assert report.error is not None and report.error.kind == "discontinuity"
    assert report.reference is not None and report.tests  # the editor still draws it


def test_a_cyclic_wrap_jump_says_how_to_close_the_cycle(isolated_mimic_home):
    s = wrapping()
    with pytest.raises(MotionRefusedError) as info:
        s.save("Wrap")
    msg = str(info.value)
    assert "frames 148 and 149" in msg
    assert "wraps from keyframe 1 (phase 0.995) back to keyframe 0" in msg
    assert "untick Cyclic (cyclic=False)" in msg
    s.set_timing(cyclic=False)  # the fix it names: the pose then holds after the last keyframe
    with pytest.warns(UserWarning, match="ground_penetration"):  # saved, with its verdict
        assert s.save("Wrap").is_file()


def test_a_cyclic_motion_that_does_not_close_is_refused_with_the_fix():
    s = KeyframeSession("go2w", duration_s=1.0)  # non-cyclic: a squat that never comes back
    s.set_base_pose(s.add_keyframe(1.0), pos=(0.0, 0.0, 0.3))
    ref = s.to_reference()
    own = closure_error(s.spec, ref.base_pos, ref.base_quat, ref.joint_pos, ref.foot_pos)
    err = continuity_error(s.spec, ref, s.keyframes, Timing(1.0, cyclic=True))
    assert err is not None and err.kind == "not_closed"
    assert err.message.startswith(own.message + "; in the keyframe editor: ")
    assert "last keyframe's pose lead back to the first's" in err.message
    assert "untick Cyclic" in err.message


def test_refused_motions_still_open_from_their_files(tmp_path, isolated_mimic_home):
    s = jumpy()
    session_file = s.save_session(tmp_path / "jumpy.json")  # the working file is never refused
    again = KeyframeSession.from_file(session_file)
    assert len(again.keyframes) == 3
    old = references.save(s.to_reference(skill="OldJumpy"), folder=tmp_path)  # an older file
    reopened = KeyframeSession.from_file(old)
    assert len(reopened.keyframes) == 3
    assert reopened.check().error.kind == "discontinuity"


def test_a_continuous_motion_saves_and_exports(trot_session, isolated_mimic_home):
    assert trot_session.check("C4").error is None
    assert trot_session.save("KeyTrotOk").is_file()
    assert "def foot_positions" in trot_session.to_program()


def test_the_program_names_the_frame_count_that_catches_a_close_jump():
    # 10 s: 501 frames (also mimic check's default); keyframes 0.5 ms of phase apart fall
    # between the frames of a check at 150.
    from reference_gen import check_program
    from reference_gen.keyframes.program import to_program

    s = KeyframeSession("go2w", duration_s=10.0)
    s.add_keyframe(0.5)
    j = s.add_keyframe(0.5005)
    s.set_base_pose(j, pos=(0.3, 0.0, 0.3))
    assert s.frames == 501 and s.check().error.kind == "discontinuity"
    kfs, timing = s.snapshot()
    source = to_program(s.spec, s.skill, kfs, timing, s.to_reference())  # past the gate
    assert "mimic check PROGRAM.py --robot go2w --frames 501" in source
    with pytest.warns(UserWarning, match="use at least 501 frames"):
        assert check_program(source, "go2w", frames=150).error is None  # 150 misses it
    assert check_program(source, "go2w", frames=501).error.kind == "discontinuity"
    assert check_program(source, "go2w").error.kind == "discontinuity"  # the default: 501
