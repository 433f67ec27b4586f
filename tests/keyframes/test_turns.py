"""Turns between keyframes: sessions and references that opened before open unchanged in motion;
edits are refused only where the interpolation would not turn the way the angles say, naming
fixes that pass."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mimic_envs.ground import rotations
from mimic_envs.references import MIN_DURATION_S
from reference_gen.keyframes import Keyframe, KeyframeSession
from reference_gen.keyframes.interpolation import interpolate_rotation
from reference_gen.keyframes.session_file import FORMAT
from reference_gen.keyframes.turns import slerp_turn

TWO_PI = 2.0 * np.pi


def _standing(phase: float, rpy) -> Keyframe:
    return KeyframeSession("go2w").standing_keyframe(phase).replace(base_rpy=rpy)


def _old_file(tmp_path, keyframes, **timing) -> str:
    """A session file as the tool wrote it before turns were checked (frames 150)."""
    data = {
        "format": FORMAT,
        "robot": "go2w",
        "skill": "Custom",
        "duration_s": timing.get("duration_s", 2.0),
        "cyclic": timing.get("cyclic", False),
        "aerial": False,
        "cycle_offset": list(timing.get("cycle_offset", (0.0, 0.0, 0.0))),
        "frames": 150,
        "editing_time_s": 0.0,
        "keyframes": [k.to_dict() for k in keyframes],
    }
    path = tmp_path / "old.json"
    path.write_text(json.dumps(data))
    return str(path)


def _spin_keyframes() -> list[Keyframe]:
    """A cyclic spin keyed by counting yaw on: 0, 2 pi / 3, 4 pi / 3."""
    return [
        _standing(p, (0.0, 0.0, y))
        for p, y in ((0, 0), (1 / 3, TWO_PI / 3), (2 / 3, 2 * TWO_PI / 3))
    ]


def _yaws(ref) -> np.ndarray:
    return np.unwrap(rotations.quat_to_euler(ref.base_quat)[:, 2])


# ---------------------------------------------------------------- opening
def test_an_old_cyclic_spin_with_no_offset_opens_as_the_same_continuous_spin(tmp_path):
    kfs = _spin_keyframes()
    path = _old_file(tmp_path, kfs, duration_s=3.0, cyclic=True)
    s = KeyframeSession.from_file(path)
    assert [k.base_rpy[2] for k in s.keyframes] == [k.base_rpy[2] for k in kfs]
    assert s.timing.cycle_offset[2] == pytest.approx(TWO_PI)  # the same loop, as it counts
    assert "cycle offset's yaw 0.0000 opened as 6.2832 rad" in s.open_note
    ref = s.to_reference()
    phases = np.linspace(0.0, 1.0, ref.num_frames)
    before = interpolate_rotation([k.phase for k in kfs], [k.base_rpy for k in kfs], phases, True)
    np.testing.assert_allclose(np.abs(np.sum(ref.base_quat * before, axis=1)), 1.0, atol=1e-12)
    yaw = _yaws(ref)
    assert (np.diff(yaw) > 0).all() and yaw[-1] - yaw[0] == pytest.approx(TWO_PI, abs=1e-6)
    assert s.check("C4").passed


def test_an_old_session_with_yaw_written_across_pi_opens_unchanged_as_a_16_deg_turn(tmp_path):
    kfs = [_standing(0.0, (0.0, 0.0, 3.0)), _standing(1.0, (0.0, 0.0, -3.0))]
    for s in (KeyframeSession.from_file(_old_file(tmp_path, kfs)), KeyframeSession(keyframes=kfs)):
        assert s.open_note is None
        assert [k.base_rpy[2] for k in s.keyframes] == [3.0, -3.0]
        ref = s.to_reference()
        assert _yaws(ref)[-1] - _yaws(ref)[0] == pytest.approx(2 * np.pi - 6.0)  # 16 deg on
        assert np.degrees(slerp_turn(kfs[0].base_rpy, kfs[1].base_rpy)) == pytest.approx(16.3, 0.01)


def test_an_old_full_turn_between_two_keyframes_opens_as_the_motion_it_made(tmp_path):
    kfs = [_standing(0.0, (0.0, 0.0, 0.0)), _standing(1.0, (0.0, TWO_PI, 0.0))]
    s = KeyframeSession.from_file(_old_file(tmp_path, kfs))
    assert s.keyframes[1].base_rpy[1] == pytest.approx(0.0)  # the same orientation, as it was
    assert "keyframe 1's roll / pitch / yaw (+0.00, +6.28, +0.00) opened as" in s.open_note
    assert "the angles counted 360 deg" in s.open_note
    np.testing.assert_allclose(np.abs(s.to_reference().base_quat[:, 0]), 1.0)  # no rotation


def test_a_half_turn_opens_with_a_note_and_edits_elsewhere_still_pass(tmp_path):
    kfs = [_standing(0.0, (0.0, 0.0, 0.0)), _standing(1.0, (0.0, 0.0, np.pi))]
    s = KeyframeSession.from_file(_old_file(tmp_path, kfs))
    assert s.open_note == (
        "keyframes 0 (phase 0.000) and 1 (phase 1.000) turn the base by half a turn (180 deg), "
        "which the interpolation may take either way round: opened as it was (add a keyframe "
        "between them to choose the way)"
    )
    s.set_foot(0, "FL", (0.20, 0.142, -0.30))  # the half turn is as it was: the edit passes
    s.move_keyframe(1, 0.9)
    with pytest.raises(ValueError, match="a half turn can go either way round"):
        s.set_base_pose(1, rpy=(0.0, 0.0, np.pi + 0.001))
    s.add_keyframe(0.45, s.keyframes[0].replace(base_rpy=(0.0, 0.0, np.pi / 2)))
    assert s.check("C4").reference is not None


def test_a_stored_spin_in_a_saved_reference_opens():
    s = KeyframeSession("go2w", duration_s=3.0, cyclic=True, keyframes=_spin_keyframes())
    ref = s.to_reference(skill="OldSpin").with_meta(cycle_offset=[0.0, 0.0, 0.0])
    opened = KeyframeSession.from_reference(ref)
    assert len(opened.keyframes) == 3
    assert opened.timing.cycle_offset[2] == pytest.approx(TWO_PI)
    assert "cycle offset's yaw" in opened.open_note


def test_a_generated_cyclic_spin_opens_with_its_offset_counting_the_whole_turn():
    kfs = [_standing(p, (0.0, 0.0, y)) for p, y in ((0, 0), (1 / 3, 2.0944), (2 / 3, -2.0944))]
    spin = KeyframeSession("go2w", duration_s=3.0, cyclic=True, keyframes=kfs).to_reference()
    generated = spin.with_meta(generator="program")
    assert generated.cycle_offset[1] == pytest.approx(0.0, abs=1e-9)  # yaw change within +-pi
    s = KeyframeSession.from_reference(generated)
    assert s.timing.cycle_offset[2] == pytest.approx(TWO_PI)
    assert s.open_note is None
    yaw = _yaws(s.to_reference())
    assert yaw[-1] - yaw[0] == pytest.approx(TWO_PI, abs=0.01)


def test_a_session_file_shorter_than_a_reference_opens_at_the_shortest(tmp_path):
    path = _old_file(tmp_path, [_standing(0.0, (0.0, 0.0, 0.0))], duration_s=0.05)
    s = KeyframeSession.from_file(path)
    assert s.duration_s == MIN_DURATION_S
    assert s.open_note.startswith("the duration 0.05 s is under the shortest reference (0.1 s)")
    assert s.check("C4").reference is not None
    with pytest.raises(ValueError, match=r"between 0\.1 and 60 seconds"):
        KeyframeSession("go2w", duration_s=0.05)  # a new one is refused


# ---------------------------------------------------------------- editing
def test_yaw_written_across_pi_is_not_refused_when_edited():
    s = KeyframeSession("go2w")
    s.set_base_pose(0, rpy=(0.0, 0.0, 3.0))
    s.duplicate_keyframe(0, 1.0)
    s.set_base_pose(1, rpy=(0.0, 0.0, -3.0))
    s.set_base_pose(1, rpy=(0.0, 0.0, -2.8))
    i = s.add_keyframe(0.5)  # the interpolated pose across +-pi
    assert s.keyframes[i].base_rpy[2] == pytest.approx(-3.04, abs=0.01)
    assert s.check("C4").passed


def test_a_full_turn_of_pitch_between_two_keyframes_is_refused_naming_the_keyframes_to_add():
    s = KeyframeSession("go2w", aerial=True)
    s.duplicate_keyframe(0, 1.0)
    with pytest.raises(ValueError) as info:
        s.set_base_pose(1, rpy=(0.0, TWO_PI, 0.0))
    msg = str(info.value)
    assert "360 deg as the angles count" in msg and "the same orientation" in msg
    assert msg.endswith(
        "add 2 keyframes between them at roll / pitch / yaw (+0.00, +2.09, +0.00), "
        "(+0.00, +4.19, +0.00) rad (to turn 360 deg)"
    )
    assert s.keyframes[1].base_rpy[1] == 0.0
    s.set_base_pose(1, rpy=(0.0, 3.0, 0.0))  # with those keyframes the full turn passes
    s.add_keyframe(1 / 3, s.keyframes[0].replace(base_rpy=(0.0, TWO_PI / 3, 0.0)))
    s.add_keyframe(2 / 3, s.keyframes[0].replace(base_rpy=(0.0, 2 * TWO_PI / 3, 0.0)))
    s.set_base_pose(3, rpy=(0.0, TWO_PI, 0.0))
    mid = s.to_reference(frames=101).base_quat[50]
    assert np.degrees(slerp_turn((0, 0, 0), rotations.quat_to_euler(mid))) == pytest.approx(180)


def test_a_spin_keyed_past_pi_with_no_cycle_offset_is_refused_naming_a_fix_that_passes():
    s = KeyframeSession("go2w", duration_s=3.0, cyclic=True)
    k0 = s.keyframes[0]
    s.add_keyframe(1 / 3, k0)
    s.set_base_pose(1, rpy=(0.0, 0.0, TWO_PI / 3))
    s.add_keyframe(2 / 3, k0)
    with pytest.raises(ValueError) as info:
        s.set_base_pose(2, rpy=(0.0, 0.0, 2 * TWO_PI / 3))
    msg = str(info.value)
    assert "one cycle later" in msg and "240 deg as the angles count" in msg and "120 deg" in msg
    assert "set keyframe 2's roll / pitch / yaw to (+0.00, +0.00, -2.09) rad" in msg
    assert "cycle offset" not in msg.split(": ", 1)[1]  # setting it first would be refused
    s.set_base_pose(2, rpy=(0.0, 0.0, -TWO_PI / 3))  # the fix: the same spin
    yaw = _yaws(s.to_reference())
    assert (np.diff(yaw) > 0).all() and yaw[-1] - yaw[0] == pytest.approx(TWO_PI, abs=1e-6)


def test_a_counted_spin_refuses_a_cycle_offset_of_zero_naming_two_pi(tmp_path):
    s = KeyframeSession.from_file(_old_file(tmp_path, _spin_keyframes(), cyclic=True))
    with pytest.raises(ValueError, match=r"set the cycle offset's yaw to 2 pi \(6\.2832 rad\)"):
        s.set_timing(cycle_offset=(0.0, 0.0, 0.0))
    assert s.timing.cycle_offset[2] == pytest.approx(TWO_PI)
    s.set_timing(cycle_offset=(0.0, 0.0, TWO_PI))
    s.set_base_pose(2, rpy=(0.0, 0.0, 4.3))  # and the spin edits on


def test_an_offset_of_a_whole_turn_on_one_keyframe_is_refused():
    s = KeyframeSession("go2w", cyclic=True)
    with pytest.raises(ValueError, match="same orientation, so the base would not turn"):
        s.set_timing(cycle_offset=(0.0, 0.0, TWO_PI))
    opened = KeyframeSession("go2w", cyclic=True, cycle_offset=(0.0, 0.0, TWO_PI))
    assert opened.timing.cycle_offset[2] == 0.0  # as it moved: a whole turn slerps to none
    assert "cycle offset's yaw 6.2832 opened as 0.0000 rad" in opened.open_note
