"""The undo history of a keyframe session: undo / redo stacks, drags merged into one step, and
the editing time (the gaps between edits, each capped)."""

from __future__ import annotations

import time
from typing import Any

IDLE_CAP_S = 120.0
"""Editing time counts the gaps between edits, each capped at this (a break is not work)."""
UNDO_DEPTH = 200
GROUP_S = 1.0
"""Edits of one ``group`` closer together than this are one undo step (a drag)."""


class EditHistory:
    """States (any value: the session's keyframes and timing) before each edit, for undo and
    redo. Not thread-safe: the session calls it under its own lock.

    Args:
        editing_time_s: editing time already spent (a session opened from a file).
    """

    def __init__(self, editing_time_s: float = 0.0) -> None:
        self._undo: list[Any] = []
        self._redo: list[Any] = []
        self._editing_s = float(editing_time_s)
        self._last_edit = time.monotonic()
        self._group: object = None

    @property
    def editing_time_s(self) -> float:
        """Seconds spent editing so far (gaps between edits capped at ``IDLE_CAP_S``)."""
        return self._editing_s + min(time.monotonic() - self._last_edit, IDLE_CAP_S)

    def record(self, before: Any, group: object = None) -> None:
        """An edit is made from state ``before``. Consecutive edits of the same ``group`` (not
        None: one drag of a slider or gizmo) within ``GROUP_S`` seconds are one undo step."""
        now = time.monotonic()
        merge = group is not None and group == self._group and now - self._last_edit < GROUP_S
        if not merge:
            self._undo.append(before)
            del self._undo[:-UNDO_DEPTH]
        self._group = group
        self._redo.clear()
        self._editing_s += min(now - self._last_edit, IDLE_CAP_S)
        self._last_edit = now

    def undo(self, current: Any) -> Any | None:
        """The state before the last edit (``current`` kept for redo), or None."""
        return self._step(self._undo, self._redo, current)

    def redo(self, current: Any) -> Any | None:
        """The state the last undo left (``current`` kept for undo), or None."""
        return self._step(self._redo, self._undo, current)

    def peek(self, direction: str) -> Any | None:
        """The state :meth:`undo` (``direction="undo"``) or :meth:`redo` would return, left in
        place; None when there is none."""
        source = self._undo if direction == "undo" else self._redo
        return source[-1] if source else None

    def _step(self, source: list, target: list, current: Any) -> Any | None:
        if not source:
            return None
        target.append(current)
        self._group = None  # the next edit is a step of its own, never merged into this
        return source.pop()
