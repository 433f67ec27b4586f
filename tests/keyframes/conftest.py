"""Keyframe-editor test helpers: a trot authored from four keyframes."""

from __future__ import annotations

import pytest

from reference_gen.keyframes import KeyframeSession

HIP_X, FOOT_Y = 0.1934, 0.142
BASE_Z, WHEEL_R = 0.39, 0.086
STANCE_Z = WHEEL_R - BASE_Z  # foot (wheel axle) height in the base frame when on the ground
SWING_LIFT = 0.08
QUARTER = 0.0625  # base travel in a quarter cycle at 0.5 m/s over 0.5 s


def author_trot() -> KeyframeSession:
    """A Go2-W diagonal trot from four keyframes: two posed by hand, two by mirroring."""
    s = KeyframeSession("go2w", duration_s=0.5, cyclic=True, cycle_offset=(0.25, 0.0, 0.0))
    s.set_base_pose(0, pos=(0.0, 0.0, BASE_Z))
    # phase 0: FL + RR touch down ahead of their hips, FR + RL lift off behind theirs
    for leg, x, y in (("FL", 1, 1), ("FR", 1, -1), ("RL", -1, 1), ("RR", -1, -1)):
        ahead = leg in ("FL", "RR")
        s.set_foot(0, leg, (x * HIP_X + (QUARTER if ahead else -QUARTER), y * FOOT_Y, STANCE_Z))
    # phase 0.25: FL + RR in mid-stance under the hips, FR + RL in mid-swing
    i = s.add_keyframe(0.25)
    s.set_base_pose(i, pos=(0.0625, 0.0, BASE_Z))
    for leg, x, y in (("FL", 1, 1), ("FR", 1, -1), ("RL", -1, 1), ("RR", -1, -1)):
        lift = 0.0 if leg in ("FL", "RR") else SWING_LIFT
        s.set_foot(i, leg, (x * HIP_X, y * FOOT_Y, STANCE_Z + lift))
    # the second half is the first one mirrored left <-> right (FL+RR <-> FR+RL)
    j = s.duplicate_keyframe(0, 0.5)
    s.mirror(j, "left-right")
    s.set_base_pose(j, pos=(0.125, 0.0, BASE_Z))
    k = s.duplicate_keyframe(1, 0.75)
    s.mirror(k, "left-right")
    s.set_base_pose(k, pos=(0.1875, 0.0, BASE_Z))
    return s


@pytest.fixture
def trot_session() -> KeyframeSession:
    return author_trot()
