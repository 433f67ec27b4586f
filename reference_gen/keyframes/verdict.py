"""Where each task-agnostic unit test fails, frame by frame (the editor highlights them), and
the one line that names the failing tests of a motion saved all the same.

The rules and thresholds are the unit tests' own
(:func:`reference_gen.validation.unit_tests.frame_violations`), so the editor never disagrees
with the verdict it shows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mimic_envs.references import Reference
from mimic_envs.robots import RobotSpec
from reference_gen.validation.report import UnitTestReport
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


def failing_tests(report: UnitTestReport) -> str:
    """The gating unit tests ``report`` fails, comma-separated (its error kind when the motion
    could not be tested)."""
    failing = [name for name, test in report.tests.items() if not test.passed]
    return ", ".join(failing) if failing else (report.error.kind if report.error else "?")


def failing_save_warning(path: Path, report: UnitTestReport) -> str:
    """One line: the reference saved at ``path`` fails ``report``'s unit tests, named."""
    what = failing_tests(report)
    return (
        f"saved {path}, but it fails its {report.config} unit test(s) {what}; "
        f"`mimic check --save` would refuse this motion (see session.check({report.config!r}))"
    )
