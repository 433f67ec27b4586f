"""What a program reached for and may not use (worker side): :class:`Violation` and the log
of every one raised in this child.

Kept apart from :mod:`.restricted` so that the numpy guards (:mod:`.numpy_guards`) raise
the same violations. Imports the standard library only: the worker loads it by its path.
"""

from __future__ import annotations

import sys

from . import policy


class Violation(BaseException):
    """Raised in the child when the program reaches for something it may not use.

    A ``BaseException`` so that ``except Exception`` in the program does not swallow it; every
    violation is also recorded, so even a bare ``except:`` cannot hide it.
    """

    def __init__(self, kind: str, message: str, line: int | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.message = message
        self.line = line


violations: list[Violation] = []
"""Every violation raised since the job (or the serving child's call) began."""


def violation(kind: str, message: str) -> Violation:
    """A :class:`Violation` recorded in :data:`violations`, with the program line that made
    it (the innermost program frame on the stack), for the caller to raise."""
    line = None
    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_code.co_filename == policy.PROGRAM_FILENAME:
            line = frame.f_lineno
            break
        frame = frame.f_back
    v = Violation(kind, message, line)
    violations.append(v)
    return v
