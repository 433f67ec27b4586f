"""Writing a policy folder whole or not at all: filled in a temporary sibling and swapped in,
so a reader never sees a half-written or mixed one."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from mimic_envs.trainers.policy_records import POLICY_FILE

__all__ = ["copy_policy_files", "write_policy_folder"]


_STAGING: set[Path] = set()
"""The temporary folders :func:`write_policy_folder` is filling now."""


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
