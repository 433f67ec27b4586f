"""The earlier run an ``overwrite`` replaces: moved aside to ``DIR/.replaced-<UTC>/``, moved
back, and named with how to restore it when a killed run left it.

With ``overwrite`` the earlier run is moved aside once the new one has started (its envs and
networks built), moved back if the new run stops before its first checkpoint (an error,
Ctrl-C), and deleted once the new run has a checkpoint (:func:`move_run_aside`); a
``.replaced-*`` folder left by a killed run is named, with how to restore it, by the next run
into the folder (:func:`replaced_note`).
"""

from __future__ import annotations

import contextlib
import os
import shlex
import shutil
import tempfile
import time
from pathlib import Path

from mimic_envs.trainers.run_entries import remove_entry, run_entries

__all__ = [
    "REPLACED_PREFIX",
    "move_run_aside",
    "replaced_note",
    "replaced_runs",
    "restore_command",
    "restore_replaced_run",
]


REPLACED_PREFIX = ".replaced-"
"""``DIR/.replaced-<UTC>/``: the earlier run an ``overwrite`` moved aside
(:func:`move_run_aside`)."""


def replaced_runs(out_dir: str | Path) -> list[Path]:
    """The ``.replaced-*`` folders in ``out_dir``, oldest first (:func:`move_run_aside`)."""
    out = Path(out_dir)
    if not out.is_dir():
        return []
    return sorted(p for p in out.glob(REPLACED_PREFIX + "*") if p.is_dir())


def replaced_note(out_dir: str | Path) -> str:
    """``"; <DIR>/.replaced-<UTC>/ holds ...: restore it with `...`"`` when a run killed after an
    ``--overwrite`` left one (else ``""``): the clause an error about ``out_dir`` ends with."""
    leftover = replaced_runs(out_dir)
    if not leftover:
        return ""
    return (
        f"; {leftover[-1]} holds the run an --overwrite replaced (the replacing run was killed): "
        f"restore it with `{restore_command(Path(out_dir), leftover[-1])}`"
    )


def restore_command(out: Path, aside: Path) -> str:
    """The shell line that puts the run in ``aside`` back into ``out``."""
    return (
        f"cd {shlex.quote(str(out))} && rm -rf config.json policy tb checkpoints/step_* && "
        f"cp -a {shlex.quote(aside.name)}/. . && rm -rf {shlex.quote(aside.name)}"
    )


def move_run_aside(out_dir: str | Path) -> Path | None:
    """Move the run in ``out_dir``
    (:func:`~mimic_envs.trainers.run_folder_checks.check_run_folder` with ``overwrite``
    passed) into ``out_dir/.replaced-<UTC>/``, keeping its layout; returns that folder (None:
    no run there). :func:`restore_replaced_run` puts it back; deleting the folder drops it for
    good."""
    out = Path(out_dir)
    entries = run_entries(out)
    if not entries:
        return None
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    aside = Path(tempfile.mkdtemp(prefix=f"{REPLACED_PREFIX}{stamp}-", dir=out))
    for entry in entries:
        dest = aside / entry.relative_to(out)
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(entry, dest)
    with contextlib.suppress(OSError):  # an emptied checkpoints/ goes too (other files stay)
        (out / "checkpoints").rmdir()
    return aside


def restore_replaced_run(out_dir: str | Path, aside: str | Path) -> None:
    """Put the run :func:`move_run_aside` moved into ``aside`` back into ``out_dir``, deleting
    the entries the replacing run wrote there (it saved no checkpoint)."""
    out, aside = Path(out_dir), Path(aside)
    for entry in run_entries(out):
        remove_entry(entry)
    for entry in run_entries(aside):
        dest = out / entry.relative_to(aside)
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(entry, dest)
    shutil.rmtree(aside, ignore_errors=True)
