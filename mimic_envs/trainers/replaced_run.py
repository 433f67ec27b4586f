"""The earlier run an ``overwrite`` replaces: moved aside to ``DIR/.replaced-<UTC>/``, moved
back, and named with how to restore it when the replacing run left it there.

With ``overwrite`` the earlier run is moved aside once the new one has started (its envs and
networks built), moved back if the new run fails before its first checkpoint or is stopped
before its first update, and deleted once the new run saves a scheduled checkpoint or
finishes (:func:`move_run_aside`). A new run stopped later (Ctrl-C, SIGTERM) saves its policy
and leaves the earlier one aside (:func:`kept_aside_line`); a ``.replaced-*`` folder left so,
or by a killed run, is named with how to restore it by the next run into the folder
(:func:`replaced_note`). Both moves are all or nothing: an error (or a Ctrl-C) part way moves
back what moved, and a restore cut short and called again keeps what it put back.
"""

from __future__ import annotations

import contextlib
import os
import shlex
import shutil
import tempfile
import time
from pathlib import Path

from mimic_envs.trainers.interrupt_save import signals_held
from mimic_envs.trainers.run_entries import (
    drop_empty_checkpoints,
    refuse_linked_checkpoints,
    run_entries,
)

__all__ = [
    "MOVING_MARK",
    "MOVING_NOTE",
    "REPLACED_PREFIX",
    "kept_aside_line",
    "move_run_aside",
    "moved_aside_line",
    "replaced_note",
    "replaced_runs",
    "restore_command",
    "restore_replaced_run",
]


REPLACED_PREFIX = ".replaced-"
"""``DIR/.replaced-<UTC>/``: the earlier run an ``overwrite`` moved aside
(:func:`move_run_aside`)."""

MOVING_MARK = ".moving"
"""A file in a ``.replaced-*`` folder while its run moves between it and ``DIR``: the run
entries in ``DIR`` are then that run's own (not the replacing run's), which restoring keeps."""

MOVING_NOTE = "still moving the earlier run; it stops once that is done"
"""What a Ctrl-C prints while the earlier run moves aside or back."""


def replaced_runs(out_dir: str | Path) -> list[Path]:
    """The ``.replaced-*`` folders in ``out_dir``, oldest first (:func:`move_run_aside`)."""
    out = Path(out_dir)
    if not out.is_dir():
        return []
    return sorted(p for p in out.glob(REPLACED_PREFIX + "*") if p.is_dir())


def replaced_note(out_dir: str | Path) -> str:
    """``"; <DIR>/.replaced-<UTC>/ holds ...: restore it with `...`"`` when a replacing run left
    one (else ``""``): the clause an error about ``out_dir`` ends with."""
    leftover = replaced_runs(out_dir)
    if not leftover:
        return ""
    return (
        f"; {leftover[-1]} holds the run an --overwrite replaced (the replacing run stopped "
        f"before its first checkpoint): restore it with "
        f"`{restore_command(Path(out_dir), leftover[-1])}`"
    )


def moved_aside_line(out: Path, aside: Path) -> str:
    """The line printed when a new run has moved the earlier run in ``out`` into ``aside``."""
    return (
        f"moved the earlier run in {out} aside to {aside}: it is deleted once this run saves a "
        "scheduled checkpoint or finishes, and moved back if it fails before its first "
        "checkpoint or is stopped before its first update (a later Ctrl-C leaves it aside)"
    )


def kept_aside_line(out: Path, aside: Path) -> str:
    """The line printed when a replacing run stopped after saving a policy: the earlier run
    stays in ``aside``, and how to restore it."""
    return (
        f"the earlier run stays aside in {aside} (deleted once the run in {out}, resumed with "
        f"--resume {out}, saves a scheduled checkpoint or finishes); to restore it instead: "
        f"`{restore_command(out, aside)}`"
    )


def restore_command(out: Path, aside: Path) -> str:
    """The shell line that puts the run in ``aside`` back into ``out`` (deleting the replacing
    run's entries, unless a move cut short left the earlier run's own there)."""
    name = shlex.quote(aside.name)
    clear = "rm -rf config.json policy tb checkpoints/step_*"
    if (aside / MOVING_MARK).exists():
        clear = f"rm -f {name}/{MOVING_MARK}"
    return f"cd {shlex.quote(str(out))} && {clear} && cp -a {name}/. . && rm -rf {name}"


def move_run_aside(out_dir: str | Path) -> Path | None:
    """Move the run in ``out_dir``
    (:func:`~mimic_envs.trainers.run_folder_checks.check_run_folder` with ``overwrite``
    passed) into ``out_dir/.replaced-<UTC>/``, keeping its layout; returns that folder (None:
    no run there). All or nothing: an error part way moves back what moved, and Ctrl-C waits
    for the move. :func:`restore_replaced_run` puts it back; deleting the folder drops it for
    good.

    Raises:
        FileExistsError: ``checkpoints/`` is a link to step folders (not moved).
    """
    out = Path(out_dir)
    refuse_linked_checkpoints(out)
    entries = run_entries(out)
    if not entries:
        return None
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    with signals_held(MOVING_NOTE):
        aside = Path(tempfile.mkdtemp(prefix=f"{REPLACED_PREFIX}{stamp}-", dir=out))
        (aside / MOVING_MARK).touch()
        _move_all(entries, out, aside)
        (aside / MOVING_MARK).unlink()
        with contextlib.suppress(OSError):  # an emptied checkpoints/ goes too (other files stay)
            drop_empty_checkpoints(out)
    return aside


def _move_all(entries: list[Path], out: Path, aside: Path) -> None:
    """Move ``entries`` of ``out`` to the same places in ``aside``; on any error the ones
    moved go back (``aside`` is then removed)."""
    moved: list[tuple[Path, Path]] = []
    try:
        for entry in entries:
            dest = aside / entry.relative_to(out)
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(entry, dest)
            moved.append((entry, dest))
    except BaseException:
        for entry, dest in reversed(moved):
            entry.parent.mkdir(parents=True, exist_ok=True)
            os.replace(dest, entry)
        shutil.rmtree(aside, ignore_errors=True)
        raise


def restore_replaced_run(out_dir: str | Path, aside: str | Path) -> None:
    """Put the run :func:`move_run_aside` moved into ``aside`` back into ``out_dir``, deleting
    the entries the replacing run wrote there. Ctrl-C waits for it; cut short by an error and
    called again, it finishes the job and keeps the entries it put back (the replacing run's
    go first, into ``out_dir/.discard-*``; ``aside`` holds :data:`MOVING_MARK` from then on)."""
    out, aside = Path(out_dir), Path(aside)
    discard = out / f".discard-{aside.name.removeprefix(REPLACED_PREFIX)}"
    with signals_held(MOVING_NOTE):
        if not aside.is_dir():  # done before, but for deleting what the replacing run wrote
            shutil.rmtree(discard, ignore_errors=True)
            return
        if not (aside / MOVING_MARK).exists():
            for entry in run_entries(out):
                dest = discard / entry.relative_to(out)
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.replace(entry, dest)
            (aside / MOVING_MARK).touch()
        for entry in run_entries(aside):
            dest = out / entry.relative_to(aside)
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(entry, dest)
        discard.mkdir(exist_ok=True)
        os.replace(aside, discard / REPLACED_PREFIX)  # all back: what is left of it goes
        shutil.rmtree(discard, ignore_errors=True)
