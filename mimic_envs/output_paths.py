"""Checks of an output path before the work that fills it: a video, an export, a run folder.

A command that renders for half a minute, or proposes skills with an LLM, and only then finds
that it cannot write its result loses that work (and the tokens). These checks read the file
system only (nothing is created): an existing folder where a file goes (or a file where a
folder goes), a missing folder, a folder on a read-only file system or without write
permission. Each failure is one line naming the flag, e.g.
``-o romnt/flip.mp4: cannot write in romnt (read-only file system)``.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["check_output_file", "check_output_folder"]


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (the folder a mkdir would start in)."""
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return Path(".")


def _unwritable_reason(folder: Path) -> str | None:
    """Why files cannot be created in ``folder`` (an existing directory), or None."""
    if os.access(folder, os.W_OK | os.X_OK):
        return None
    statvfs = getattr(os, "statvfs", None)
    try:
        read_only = statvfs is not None and bool(statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        read_only = False
    return "read-only file system" if read_only else "permission denied"


def _check_parent(path: Path, flag: str, shown: str, make_parents: bool) -> None:
    """The folder ``path`` goes in exists (or can be made) and can be written."""
    parent = path.parent
    start = _nearest_existing(parent)
    if not start.is_dir():
        raise NotADirectoryError(f"{flag} {shown}: {start} is a file, not a folder")
    if start != parent and not make_parents:
        raise FileNotFoundError(f"{flag} {shown}: folder {parent} does not exist")
    why = _unwritable_reason(start)
    if why is not None:
        raise PermissionError(f"{flag} {shown}: cannot write in {start} ({why})")


def check_output_file(
    path: str | Path, flag: str, *, overwrite: bool = True, make_parents: bool = False
) -> Path:
    """``path`` as a Path once it is known that a file can be written there.

    Args:
        path: the output file.
        flag: how the messages name the argument (``"-o"``, ``"--video"``, ``"--out"``).
        overwrite: an existing file may be replaced (else it is refused, naming
            ``--overwrite``).
        make_parents: the writer creates missing folders (else a missing folder is refused).

    Raises:
        IsADirectoryError: ``path`` is a folder.
        FileExistsError: ``path`` exists and ``overwrite`` is False.
        NotADirectoryError: a folder of ``path`` is a file.
        FileNotFoundError: its folder does not exist (``make_parents`` False).
        PermissionError: its folder cannot be written (read-only, permissions).
    """
    shown = str(path)
    path = Path(path).expanduser()
    if path.is_dir():
        raise IsADirectoryError(f"{flag} {shown} is a folder; give the path of a file in it")
    if not overwrite and (path.exists() or path.is_symlink()):
        raise FileExistsError(
            f"{flag} {shown} exists; pass --overwrite to replace it, or choose another path"
        )
    _check_parent(path, flag, shown, make_parents)
    return path


def check_output_folder(path: str | Path, flag: str) -> Path:
    """``path`` as a Path once it is known that it is (or can be made) a writable folder.

    Raises:
        NotADirectoryError: ``path``, or a folder above it, is a file.
        PermissionError: files cannot be created there (read-only, permissions).
    """
    shown = str(path)
    path = Path(path).expanduser()
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"{flag} {shown} is a file, not a folder; choose another {flag}")
    if path.is_dir():
        why = _unwritable_reason(path)
        if why is not None:
            raise PermissionError(f"{flag} {shown}: cannot write in {path} ({why})")
        return path
    _check_parent(path, flag, shown, make_parents=True)
    return path
