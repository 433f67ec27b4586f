"""`KeyframeSession.save` keeps a motion that fails its unit tests, and says so in one line."""

from __future__ import annotations

import warnings

import pytest

from mimic_envs import references
from reference_gen.keyframes import KeyframeSession


def sunk_session() -> KeyframeSession:
    """A stand whose base drops to 0.18 m mid-motion, driving the feet into the floor."""
    s = KeyframeSession("go2", duration_s=1.0)
    s.set_base_pose(s.add_keyframe(0.5), pos=(0.0, 0.0, 0.18))
    return s


def test_a_failing_motion_is_saved_with_a_one_line_warning_naming_the_tests():
    s = sunk_session()
    assert not s.check("C4").passed
    with pytest.warns(UserWarning, match=r"fails its C4 unit test\(s\) ground_penetration") as w:
        path = s.save("Sunk")
    (warning,) = w
    message = str(warning.message)
    assert "\n" not in message and str(path) in message and "mimic check --save" in message
    assert warning.filename == __file__  # points at the caller's save()
    saved = references.load("go2", "Sunk")  # the work is kept
    assert saved.meta["unit_tests"]["passed"] is False
    entry = next(e for e in references.list_references("go2") if e.skill == "Sunk")
    assert entry.passed is False  # `mimic list` shows FAIL


def test_the_verdict_is_the_config_saved_under():
    s = sunk_session()
    assert s.check("C0").passed  # C0 has no ground_penetration test
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s.save("SunkC0", config="C0")


def test_a_passing_motion_saves_quietly():
    s = KeyframeSession("go2", duration_s=1.0)
    assert s.check("C4").passed
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert s.save("Stand").is_file()
