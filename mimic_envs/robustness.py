"""The robustness figures of one randomized episode (the paper's "Sim-to-Real Robustness"
table, RMA's conventions): success, normalized time to failure, distance from the start.
:func:`mimic_envs.evaluation.evaluate_policy` averages them over its randomized episodes."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mimic_envs.envs.endings import FAILURES

if TYPE_CHECKING:
    from mimic_envs.evaluation import EpisodeTrace

IN_PLACE_DISTANCE = 0.05
"""A reference travelling less than this (m) has no distance-travelled figure."""
SUCCESS_FRACTION = 0.9
"""A robustness episode whose failure comes after this fraction of its steps is a success
(the paper's "completes 90 % of an episode")."""


def distance_from_start(trace: EpisodeTrace) -> float:
    """The base's horizontal displacement (m) from the reset state to the last step."""
    start = trace.start_pos if trace.start_pos is not None else trace.base_pos[0]
    return float(np.linalg.norm(trace.base_pos[-1][:2] - start[:2]))


def robust_success(trace: EpisodeTrace, full_steps: int) -> bool:
    """The paper's trial success: no failure (:data:`FAILURES`) before
    :data:`SUCCESS_FRACTION` of the episode's ``full_steps``."""
    return trace.reason not in FAILURES or trace.length >= SUCCESS_FRACTION * full_steps


def time_to_failure(trace: EpisodeTrace, full_steps: int) -> float:
    """Normalized time to failure: the failing step / ``full_steps``; 1.0 without a failure."""
    return min(1.0, trace.length / full_steps) if trace.reason in FAILURES else 1.0
