"""Every built-in Go2-W skill passes ``foot_slip`` and ``wheel_slip`` under C6 at the frame
counts a user may pick, not only at the library's 150: a slide that passes at one frame rate
and fails at another is a measure (or program) artefact."""

from __future__ import annotations

import pytest

from reference_gen import check_program
from reference_gen.library import catalogue as library

GO2W = [r for r in library.list_skills() if r.robot == "go2w"]
FRAMES = (100, 120, 150, 200)
# Known: the program's own wheel speeds are exact rates, the measure's ground speeds central
# differences between frames; at 100 frames (30 ms) its fast yaw swings part by 2.1 cm.
KNOWN = {("ReverberatingYawPulse", 100, "wheel_slip")}
# the coarse counts are the point here: their one-line warning (fewer frames than control
# steps) is expected, and tested in test_default_frames.py
pytestmark = pytest.mark.filterwarnings("ignore:.*frames sample the .* motion every")


@pytest.mark.parametrize("record", GO2W, ids=[r.skill for r in GO2W])
def test_slides_pass_at_every_frame_count(record):
    source = record.path.read_text()
    failed = []
    for frames in FRAMES:
        report = check_program(source, "go2w", frames=frames, config="C6")
        assert report.error is None, report.error
        for name in ("foot_slip", "wheel_slip"):
            t = report.tests[name]
            if not t.passed and (record.skill, frames, name) not in KNOWN:
                failed.append(f"{frames} frames: {name}: {t.message}")
    assert not failed, "\n".join(failed)


def test_the_known_exception_still_fails():
    """Drop it from KNOWN once the program's wheel speeds match the frames."""
    (record,) = [r for r in GO2W if r.skill == "ReverberatingYawPulse"]
    report = check_program(record.path.read_text(), "go2w", frames=100, config="C6")
    assert not report.tests["wheel_slip"].passed
    assert report.tests["foot_slip"].passed
