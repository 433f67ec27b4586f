"""Whether a folder may take a new run: refusing one that holds an earlier run (unless
``overwrite``), a file, a folder that is no mimic run's, or one a killed run left an earlier
run moved aside in; and clearing the earlier run for :func:`prepare_run_folder`."""

from __future__ import annotations

from pathlib import Path

from mimic_envs.trainers.replaced_run import replaced_runs, restore_command
from mimic_envs.trainers.run_entries import (
    RUN_ENTRIES,
    is_run_config,
    refuse_linked_checkpoints,
    remove_run_entries,
)

__all__ = ["check_run_folder", "prepare_run_folder"]


def prepare_run_folder(out_dir: str | Path, overwrite: bool = False) -> None:
    """Make ``out_dir`` ready for a new run: refuse one that holds an earlier run (any of
    :data:`RUN_ENTRIES`), or with ``overwrite`` delete that run's entries (other files stay;
    inside ``checkpoints/`` only the ``step_<N>`` folders go). A trainer replaces a run with
    :func:`~mimic_envs.trainers.replaced_run.move_run_aside` instead, which can put it back.

    Raises:
        FileExistsError: ``out_dir`` is a file, holds an earlier run and ``overwrite`` is
            False, holds entries of a run but no run's ``config.json`` (not a mimic run:
            refused even with ``overwrite``), holds a ``.replaced-*`` folder a replacing run
            left (:func:`~mimic_envs.trainers.replaced_run.replaced_note`), or, with
            ``overwrite``, its ``checkpoints/`` is a link to step folders.
    """
    out = Path(out_dir)
    check_run_folder(out, overwrite)
    if overwrite:
        remove_run_entries(out)


def check_run_folder(out_dir: str | Path, overwrite: bool = False) -> None:
    """Refuse what :func:`prepare_run_folder` refuses; changes nothing on disk."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"run folder {out} is a file; pass another --out")
    leftover = replaced_runs(out)
    if leftover:
        raise FileExistsError(
            f"run folder {out} holds {leftover[-1].name}/, an earlier run that --overwrite moved "
            f"aside for a run that stopped before its first scheduled checkpoint: restore it "
            f"with `{restore_command(out, leftover[-1])}`, or delete it, then train again"
        )
    found = [name for name in RUN_ENTRIES if (out / name).exists()]
    if not found:
        return
    if not overwrite:
        raise FileExistsError(
            f"run folder {out} already holds a run ({', '.join(found)}); pass --overwrite "
            "(overwrite=True) to replace it, or choose another --out"
        )
    refuse_linked_checkpoints(out)
    if not is_run_config(out / "config.json"):
        raise FileExistsError(
            f"{out} holds {', '.join(found)} but no config.json of a mimic run, so it is not "
            "replaced even with --overwrite; choose another --out"
        )
