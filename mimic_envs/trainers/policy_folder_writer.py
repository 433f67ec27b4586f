"""Writing a policy folder whole or not at all: filled in a temporary sibling and swapped in,
so a reader never sees a half-written or mixed one.

A writer killed outright (SIGKILL, a power cut) can leave its temporary siblings behind: a
``.<name>.writing-*`` folder being filled, or, killed between the two renames of the swap, the
previous policy under ``.<name>.old-*`` with ``<name>`` gone. The next write of that folder
puts such a previous policy back first (so it is never lost) and deletes leftovers an hour old.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from mimic_envs.trainers.policy_records import POLICY_FILE

__all__ = ["STALE_AFTER_S", "copy_policy_files", "recover_policy_folder", "write_policy_folder"]


_STAGING: set[Path] = set()
"""The temporary folders :func:`write_policy_folder` is filling now."""
STALE_AFTER_S = 3600.0
"""Age after which a temporary sibling is a dead writer's leftover, not a running write's."""


def write_policy_folder(target: str | Path, write: Callable[[Path], None]) -> Path:
    """Write the policy folder ``target`` whole or not at all: ``write(folder)`` fills a new
    temporary sibling (``policy.json`` last), which then replaces ``target`` (the old one moved
    aside, the new one renamed in, the old one deleted). A ``write`` that fails (an error, a
    Ctrl-C) leaves ``target`` as it was. Called again inside ``write`` for the folder being
    filled, it just calls its ``write``.

    Raises:
        OSError: writing failed (a full disk: the message names ``target``).
        ValueError: ``write`` wrote no ``policy.json``.
    """
    target = Path(target)
    if target in _STAGING:
        write(target)
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    recover_policy_folder(target)
    stage = Path(tempfile.mkdtemp(prefix=f".{target.name}.writing-", dir=target.parent))
    _STAGING.add(stage)
    try:
        write(stage)
        if not (stage / POLICY_FILE).is_file():
            raise ValueError(f"the trainer wrote no {POLICY_FILE} into {target}")
        _swap_in(stage, target)
    except OSError as exc:
        named = exc.filename is None or Path(exc.filename).is_relative_to(stage)
        if not named:
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(target)) from exc
    finally:
        _STAGING.discard(stage)
        shutil.rmtree(stage, ignore_errors=True)
    return target


def recover_policy_folder(target: str | Path, now: float | None = None) -> Path | None:
    """Tidy what killed writers of ``target`` left beside it: with ``target`` gone, the newest
    complete ``.<name>.old-*`` (a swap killed between its renames) is renamed back to
    ``target``; ``.<name>.writing-*`` and ``.<name>.old-*`` folders older than
    :data:`STALE_AFTER_S` are deleted.

    Returns:
        The folder put back as ``target``, or None.
    """
    target = Path(target)
    now = time.time() if now is None else now
    try:
        siblings = list(target.parent.iterdir())
    except OSError:
        return None
    olds = sorted(
        (p for p in siblings if p.name.startswith(f".{target.name}.old-") and p.is_dir()),
        key=_mtime,
    )
    restored = None
    if not target.exists():
        complete = [p for p in olds if (p / POLICY_FILE).is_file()]
        if complete:
            restored = complete[-1]
            os.replace(restored, target)
    for p in siblings:
        dead = p.name.startswith((f".{target.name}.writing-", f".{target.name}.old-"))
        if dead and p != restored and p not in _STAGING and now - _mtime(p) > STALE_AFTER_S:
            shutil.rmtree(p, ignore_errors=True)
    return restored


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0


def _swap_in(stage: Path, target: Path) -> None:
    """Rename ``stage`` to ``target``; an old ``target`` is moved aside first and deleted
    after (put back if the rename in fails)."""
    if not target.exists() or (target.is_dir() and not any(target.iterdir())):
        os.replace(stage, target)  # a rename replaces an empty folder
        return
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
    os.rmdir(old)  # a fresh name to move the old folder to
    os.replace(target, old)
    try:
        os.replace(stage, target)
    except BaseException:
        os.replace(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)


def copy_policy_files(source: Path, dest: Path) -> None:
    """Copy the files of policy folder ``source`` into ``dest``, ``policy.json`` last."""
    files = [p for p in source.iterdir() if p.is_file()]
    for path in sorted(files, key=lambda p: p.name == POLICY_FILE):
        shutil.copy2(path, dest / path.name)
