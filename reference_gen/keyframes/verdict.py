"""Where each task-agnostic unit test fails, frame by frame (the editor highlights them).

The rules and thresholds are the unit tests' own
(:func:`reference_gen.validation.unit_tests.frame_violations`), so the editor never disagrees
with the verdict it shows.
"""

from __future__ import annotations

import numpy as np

from mimic_envs.references import Reference
from mimic_envs.robots import RobotSpec
from reference_gen.validation.unit_tests import UnitTestSettings, frame_violations


def failing_frames(
    ref: Reference, spec: RobotSpec, config: str = "C4", settings: UnitTestSettings | None = None
) -> dict[str, np.ndarray]:
    """Frame indices where each test of ``config`` is violated.

    ``feet_air_time`` is a whole-motion test; its frames are the ones without an end effector
    in contact, reported only when the test fails. A test of ``config`` without a per-frame
    rule has no entry (nothing to highlight).
    """
    masks = frame_violations(ref, config, spec=spec, settings=settings)
    return {name: np.flatnonzero(mask) for name, mask in masks.items()}
