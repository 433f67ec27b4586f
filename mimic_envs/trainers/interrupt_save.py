"""What saving a run after a Ctrl-C relies on (:meth:`~mimic_envs.trainers.run_folder.
RunFolder.interrupted`): further signals held while it saves, and whether a checkpoint
already holds the step it would save."""

from __future__ import annotations

import contextlib
import json
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mimic_envs.trainers.policy_records import POLICY_FILE

__all__ = ["holds_step", "signals_held"]


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Ctrl-C and SIGTERM only say "still saving" while the interrupted run saves."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def note(signum: int, frame: Any) -> None:
        print("still saving the policy; it stops once that is written", file=sys.stderr)

    held = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous = signal.getsignal(sig)
        if previous is not None:  # None: a handler not set from Python, which stays
            held[sig] = previous
            signal.signal(sig, note)
    try:
        yield
    finally:
        for sig, previous in held.items():
            signal.signal(sig, previous)


def holds_step(folder: Path, steps: int) -> bool:
    """``folder`` is an intact policy folder saved after ``steps`` env steps."""
    from mimic_envs.trainers.resume import checkpoint_problem

    try:
        info = json.loads((folder / POLICY_FILE).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return (
        isinstance(info, dict) and info.get("env_steps") == steps and not checkpoint_problem(folder)
    )
