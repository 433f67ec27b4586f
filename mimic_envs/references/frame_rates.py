"""Per-frame rates of a reference from its per-interval differences (velocities on load)."""

from __future__ import annotations

import numpy as np

from mimic_envs.ground import rotations

__all__ = ["frame_rates"]


def frame_rates(intervals: np.ndarray, cyclic: bool, cycle_yaw: float = 0.0) -> np.ndarray:
    """(T, ...) per-interval rates -> (T+1, ...) per-frame rates (central differences).

    Cyclic motions treat frame T as frame 0 of the next cycle, so both ends average the first
    and the last interval. For world-frame vectors (trailing dimension 3) of a cycle that
    turns by ``cycle_yaw``, the next cycle's first interval is the first one turned by that
    yaw, so it is rotated into place before averaging (and the last one back for frame 0).
    """
    out = np.empty((intervals.shape[0] + 1,) + intervals.shape[1:])
    out[1:-1] = 0.5 * (intervals[:-1] + intervals[1:])
    if cyclic:
        first, last = intervals[0], intervals[-1]
        if cycle_yaw:
            first_next = first @ rotations.rot_z(cycle_yaw).T  # row vectors: x -> Rz x
            last_prev = last @ rotations.rot_z(-cycle_yaw).T
        else:
            first_next, last_prev = first, last
        out[0] = 0.5 * (last_prev + first)
        out[-1] = 0.5 * (last + first_next)
    else:
        out[0] = intervals[0]
        out[-1] = intervals[-1]
    return out
