"""Where each task-agnostic unit test fails, frame by frame (the editor highlights them)."""

from __future__ import annotations

import numpy as np

from mimic_envs.references import Reference
from mimic_envs.robots import RobotSpec
from reference_gen.validation.unit_tests import CONFIGS, UnitTestSettings, end_effector_clearance


def failing_frames(
    ref: Reference, spec: RobotSpec, config: str = "C4", settings: UnitTestSettings | None = None
) -> dict[str, np.ndarray]:
    """Frame indices where each test of ``config`` is violated (same thresholds as the tests).

    ``feet_air_time`` is a whole-motion test; its frames are the airborne ones, reported only
    when the test fails (non-aerial motion airborne in more than half of its frames). A test of
    ``config`` without a per-frame rule here has no entry (nothing to highlight).
    """
    s = settings or UnitTestSettings()
    clearance = end_effector_clearance(ref, spec)
    z = ref.base_pos[:, 2]
    q = ref.joint_pos
    masks = {
        "base_height": (z < s.min_base_height) | (z > s.max_height_factor * spec.standing_height),
        "joint_limits": (
            (q < spec.joint_lower - s.joint_tolerance) | (q > spec.joint_upper + s.joint_tolerance)
        ).any(axis=1),
        "ground_penetration": (clearance < -s.penetration_tolerance).any(axis=1),
    }
    airborne = ~(clearance <= s.contact_tolerance).any(axis=1)
    air_fails = (not ref.aerial) and airborne.mean() > 1.0 - s.min_contact_fraction
    masks["feet_air_time"] = airborne if air_fails else np.zeros_like(airborne)
    return {name: np.flatnonzero(masks[name]) for name in CONFIGS[config] if name in masks}
