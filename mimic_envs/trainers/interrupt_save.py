"""What saving a run after a Ctrl-C relies on (:meth:`~mimic_envs.trainers.run_folder.
RunFolder.interrupted`): further signals held while it saves (and while an earlier run moves
aside or back), and whether a checkpoint already holds the step it would save."""

from __future__ import annotations

import contextlib
import json
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["SAVING_NOTE", "holds_step", "signals_held"]

SAVING_NOTE = "still saving the policy; it stops once that is written"
"""What a Ctrl-C prints while the interrupted run saves."""

_pending: list[int] = []  # the signals that came while held (the outermost hold's)
_holding = [False]


@contextlib.contextmanager
def signals_held(note: str = SAVING_NOTE, *, redeliver: bool = False) -> Iterator[None]:
    """Ctrl-C and SIGTERM only print ``note`` while the block runs (a hold inside a hold is the
    outer one). ``redeliver``: a signal that came is raised again once the block is done (the
    run stops then, with nothing half moved)."""
    if threading.current_thread() is not threading.main_thread() or _holding[0]:
        yield
        return

    def hold(signum: int, frame: Any) -> None:
        print(note, file=sys.stderr)
        _pending.append(signum)

    held = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous = signal.getsignal(sig)
        if previous is not None:  # None: a handler not set from Python, which stays
            held[sig] = previous
            signal.signal(sig, hold)
    _holding[0] = True
    try:
        yield
    finally:
        for sig, previous in held.items():
            signal.signal(sig, previous)
        _holding[0] = False
        came = list(_pending)
        _pending.clear()
    if redeliver and came:
        signal.raise_signal(came[0])


def holds_step(folder: Path, steps: int) -> bool:
    """``folder`` is an intact policy folder saved after ``steps`` env steps."""
    from mimic_envs.trainers.policy_records import POLICY_FILE
    from mimic_envs.trainers.resume import checkpoint_problem

    try:
        info = json.loads((folder / POLICY_FILE).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return (
        isinstance(info, dict) and info.get("env_steps") == steps and not checkpoint_problem(folder)
    )
