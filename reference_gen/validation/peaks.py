"""Which entry is the largest, when entries equal up to rounding count as a tie.

The unit tests name the worst joint, leg or frame in their messages and in the figures a
reference file records. Symmetric motions have ties (a trot's left and right thighs, four
wheels that do not slip at all), and ``np.argmax`` breaks them by the last bits of sums that
move with the numpy / MuJoCo build: the same program would name ``RR_thigh_joint`` on one
machine and ``RL_thigh_joint`` on another. :func:`first_peak` names the first of the tied.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["first_peak"]


def first_peak(values: ArrayLike, *, rtol: float = 1e-9, atol: float = 1e-12) -> int:
    """Index of the first entry of the 1-D ``values`` within ``atol + rtol * |max|`` of the
    maximum (``np.argmax`` with rounding-level ties going to the lowest index)."""
    v = np.asarray(values, dtype=float)
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"first_peak takes a non-empty 1-D array, got shape {v.shape}")
    top = float(v.max())
    if not np.isfinite(top):
        return int(np.argmax(v))
    return int(np.flatnonzero(v >= top - (atol + rtol * abs(top)))[0])
