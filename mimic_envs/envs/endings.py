"""How an episode ends: one table (:data:`ENDINGS`) that the env core, the env docstring,
``mimic eval`` and the demo summary all read, so a new ending is one row here."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CODES", "ENDINGS", "FAILURES", "REASONS", "TERMINATES", "TRUNCATES", "Ending"]


@dataclass(frozen=True)
class Ending:
    """One way an episode ends: ``info["termination_reason"]`` and what it counts as."""

    name: str
    truncates: bool
    """True: the episode is truncated (a time limit); False: terminated."""
    failure: bool
    """Whether it counts as a failure (``mimic eval``'s success rate and time to failure)."""
    meaning: str
    """When it happens, for the env docstring (``{field}``: a
    :class:`~mimic_envs.envs.config.TerminationConfig` default)."""


ENDINGS: tuple[Ending, ...] = (
    Ending("fell", False, True,
           "a base or thigh geom (hips with ``termination__hip_contact``) touches the ground"),
    Ending("pose_deviation", False, True,
           "base position error > {max_root_pos_error} m or orientation error > "
           "{max_root_rot_error} rad (``termination__max_root_pos_error`` / "
           "``max_root_rot_error``)"),
    Ending("diverged", False, True,
           "``info[\"diverged\"]`` True, reward 0, tracking errors NaN: NaN or huge velocities "
           "or a MuJoCo bad-state warning; the next ``reset()`` is clean"),
    Ending("reference_end", True, False, "a non-cyclic reference reached its last frame"),
    Ending("timeout", True, False,
           "``termination__episode_length_s`` ({episode_length_s:g} s) elapsed"),
)  # fmt: skip
"""Every ending, in code order (code k is ``ENDINGS[k - 1]``, 0 while the episode goes on):
``info["termination_reason"]`` is the ending's name (``MimicEnv``: None while the episode goes
on; ``MimicVecEnv``: an (N,) string array, ``""`` while it goes on). A step that
meets several takes the first of: diverged, fell, pose_deviation, reference_end, timeout."""
REASONS: tuple[str | None, ...] = (None, *(e.name for e in ENDINGS))
"""``info["termination_reason"]`` values by code."""
CODES: dict[str, int] = {e.name: k for k, e in enumerate(ENDINGS, start=1)}
FAILURES: frozenset[str] = frozenset(e.name for e in ENDINGS if e.failure)
"""The endings that count as failures (the others are time limits and reference ends)."""
TERMINATES = np.array([False, *(not e.truncates for e in ENDINGS)])
TRUNCATES = np.array([False, *(e.truncates for e in ENDINGS)])
"""By code: whether it truncates (``TERMINATES``: whether it terminates)."""
