"""How the reference registry writes and deletes its files.

Every write is atomic (a temporary file in the target's folder, then a hard link, which fails
if the target appeared meanwhile, or a replace when overwriting), and an OS refusal (a
read-only file system, no permission, a file or a dangling link where a folder belongs) is one
line naming the folder and the fix. Temporary files a killed writer left behind are swept by
the next write into their folder once they are an hour old.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import tempfile
import time
from pathlib import Path

import numpy as np

from mimic_envs.ground.files import set_file_mode
from mimic_envs.references.reference import Reference


class ReferenceExistsError(FileExistsError):
    """Saving would overwrite an existing reference; pass ``overwrite=True`` to replace it."""


def same_folder(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return a.absolute() == b.absolute()


def not_a_folder(folder: Path) -> Path | None:
    """The first of ``folder`` and its parents that exists but is not a folder (a file, or a
    symbolic link to nothing), if any."""
    for p in (folder, *folder.parents):
        try:
            if p.exists():
                return None if p.is_dir() else p
            if p.is_symlink():
                return p
        except OSError:  # e.g. no permission to look: the write reports it
            return None
    return None


def describe_not_a_folder(bad: Path) -> str:
    """What ``bad`` (from :func:`not_a_folder`) is instead of a folder."""
    if bad.is_symlink() and not bad.exists():
        return f"a symbolic link to {os.readlink(bad)}, which does not exist"
    return "a file, not a folder"


_UNWRITABLE = {
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
}


def unwritable_error(exc: OSError, doing: str, folder: Path) -> PermissionError | None:
    """One line for an OS refusal to write in ``folder`` (read-only file system, no
    permission), or None when ``exc`` is another error."""
    why = _UNWRITABLE.get(exc.errno) if exc.errno is not None else None
    if why is None:
        return None
    err = PermissionError(
        f"cannot {doing}: {why}; make {folder} writable or point MIMIC_HOME at a folder you "
        "can write to (export MIMIC_HOME=...)"
    )
    err.errno = exc.errno
    return err


def unlink_file(path: Path, *, missing_ok: bool = False) -> None:
    """Delete a registry file, an OS refusal reported in one line (:func:`unwritable_error`)."""
    try:
        path.unlink(missing_ok=missing_ok)
    except OSError as exc:
        err = unwritable_error(exc, f"delete {path}", path.parent)
        if err is None:
            raise
        raise err from None


TEMP_MAX_AGE_S = 3600.0
"""Temporary files of the registry's writers older than this are left by a killed writer and
deleted by the next reference write into their folder (a younger one may still be written)."""
_TEMP_NAME = re.compile(r"^\..+(\.npz|\.transcript\.json|\.py)\.[A-Za-z0-9_]{8}\.tmp$|"
                        r"^\..+\.[A-Za-z0-9_]{8}\.npz\.tmp$")  # fmt: skip
"""A reference's (:func:`write_npz_atomic`), a transcript's or a program's temporary file
(``mimic_envs.ground.files.write_bytes_atomic``)."""


def sweep_stale_temps(folder: Path, now: float | None = None) -> list[Path]:
    """Delete ``folder``'s temporary files of references, transcripts and programs older than
    :data:`TEMP_MAX_AGE_S` (best effort); returns those deleted."""
    now = time.time() if now is None else now
    gone = []
    with contextlib.suppress(OSError):
        for name in os.listdir(folder):
            if not _TEMP_NAME.match(name):
                continue
            path = folder / name
            with contextlib.suppress(OSError):
                if now - path.lstat().st_mtime > TEMP_MAX_AGE_S:
                    path.unlink()
                    gone.append(path)
    return gone


def write_npz_atomic(reference: Reference, target: str | Path, *, overwrite: bool = False) -> Path:
    """Write ``reference`` to ``target`` atomically; refuse to replace a file unless asked.

    Temporary files of this function older than :data:`TEMP_MAX_AGE_S` in the target's folder
    (left by a writer that was killed) are deleted.

    Raises:
        ReferenceExistsError: ``target`` exists and ``overwrite`` is False.
        PermissionError: the folder is not writable or on a read-only file system.
        NotADirectoryError: the folder or a parent of it is a file or a dangling link.
    """
    target = Path(target)
    try:
        return _write_npz(reference, target, overwrite)
    except (NotADirectoryError, FileExistsError) as exc:
        if isinstance(exc, ReferenceExistsError):
            raise
        bad = not_a_folder(target.parent)
        if bad is None:
            raise
        raise NotADirectoryError(
            f"cannot write references to {target.parent}: {bad} is {describe_not_a_folder(bad)}; "
            "move it away or choose another folder"
        ) from None
    except OSError as exc:
        err = unwritable_error(exc, f"write references to {target.parent}", target.parent)
        if err is None:
            raise
        raise err from None


def _write_npz(reference: Reference, target: Path, overwrite: bool) -> Path:
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=".npz.tmp", dir=target.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as fh:
            set_file_mode(fh.fileno(), tmp)  # mkstemp creates 0600; give the usual mode
            np.savez_compressed(fh, **reference.to_npz_dict())
            fh.flush()
            os.fsync(fh.fileno())
        if overwrite:
            os.replace(tmp, target)
        else:
            try:
                os.link(tmp, target)  # atomic, and fails if the target appeared meanwhile
            except FileExistsError:
                raise ReferenceExistsError(
                    f"{target} already exists; pass overwrite=True to replace it"
                ) from None
            except OSError:  # file systems without hard links
                if target.exists():
                    raise ReferenceExistsError(
                        f"{target} already exists; pass overwrite=True to replace it"
                    ) from None
                os.replace(tmp, target)
    finally:
        with contextlib.suppress(OSError):  # never mask the error being raised
            tmp.unlink(missing_ok=True)
    sweep_stale_temps(target.parent)
    return target


class SkillNameCaseError(ReferenceExistsError):
    """The skill name differs only in case from an existing reference's (``Myflip`` and
    ``MyFlip``); refused whatever ``overwrite`` says, as a case-insensitive file system would
    make them one file."""


def reference_files(folder: Path) -> list[Path]:
    """The reference files of one robot's folder, sorted: regular ``*.npz`` files only (a
    folder named ``X.npz`` is not a reference). Empty when the folder cannot be listed."""
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    return sorted(folder / n for n in names if n.endswith(".npz") and (folder / n).is_file())


def is_reference_file(path: Path) -> bool:
    """Whether ``path`` is a regular file under exactly that name: on a case-insensitive file
    system ``Myflip.npz`` opens ``MyFlip.npz``, which is not the reference ``Myflip``."""
    try:
        return path.is_file() and path.name in os.listdir(path.parent)
    except OSError:
        return False


def case_twins(folder: Path, skill: str) -> list[str]:
    """Skills of ``folder`` whose name differs from ``skill`` only in case."""
    low = skill.lower()
    return [p.stem for p in reference_files(folder) if p.stem.lower() == low and p.stem != skill]
