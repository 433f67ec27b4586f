"""What a training run writes into its folder: the entries a run consists of, and its
``config.json``."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path
from typing import Any

from mimic_envs.ground.files import write_json_atomic

__all__ = ["RUN_ENTRIES", "drop_empty_checkpoints", "is_run_config", "refuse_linked_checkpoints",
           "remove_entry", "remove_run_entries", "run_entries", "write_run_config"]  # fmt: skip


RUN_ENTRIES = ("config.json", "policy", "checkpoints", "tb")
"""What a training run writes into its folder
(:func:`~mimic_envs.trainers.replaced_run.move_run_aside` replaces them; inside
``checkpoints/`` only the ``step_<N>`` folders)."""


def write_run_config(
    out_dir: Path, trainer: str, env_id: str, seed: int, steps: int, config: Any, **extra: Any
) -> None:
    """Write ``out_dir/config.json`` describing the run."""
    payload = {
        "trainer": trainer,
        "env_id": env_id,
        "seed": seed,
        "steps": steps,
        "config": dataclasses.asdict(config) if dataclasses.is_dataclass(config) else config,
        **extra,
    }
    write_json_atomic(out_dir / "config.json", payload)


def is_run_config(path: str | Path) -> bool:
    """True when ``path`` is a run's ``config.json`` (a JSON object naming its ``trainer`` and
    holding its ``config``), as :func:`write_run_config` writes it."""
    try:
        record = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return (
        isinstance(record, dict)
        and isinstance(record.get("trainer"), str)
        and isinstance(record.get("config"), dict)
    )


def run_entries(out: Path) -> list[Path]:
    """The entries of the run in ``out``: config.json, policy/, tb/ and checkpoints/step_<N>/."""
    entries = [out / name for name in ("config.json", "policy", "tb") if (out / name).exists()]
    ckpts = out / "checkpoints"
    if ckpts.is_dir() and not ckpts.is_symlink():
        entries += sorted(p for p in ckpts.iterdir() if _is_step_name(p.name))
    return entries


def refuse_linked_checkpoints(out: Path) -> None:
    """Refuse to replace the run in ``out`` when its ``checkpoints/`` is a link to a folder of
    ``step_<N>`` folders (which :func:`run_entries` does not list, so they would mix with the
    new run's).

    Raises:
        FileExistsError: one line naming the link and what to do.
    """
    ckpts = out / "checkpoints"
    if ckpts.is_symlink() and ckpts.is_dir() and any(_is_step_name(p.name)
                                                       for p in ckpts.iterdir()):  # fmt: skip
        raise FileExistsError(
            f"{ckpts} is a link to {os.path.realpath(ckpts)}, which holds step_<N> folders: "
            "--overwrite does not replace a run through a link; move them or choose another --out"
        )


def _is_step_name(name: str) -> bool:
    return name.startswith("step_") and name[5:].isdigit()


def remove_entry(entry: Path) -> None:
    """Delete ``entry``: a folder with what it holds, a file or a link."""
    if entry.is_dir() and not entry.is_symlink():
        shutil.rmtree(entry)
    else:
        entry.unlink(missing_ok=True)


def remove_run_entries(out: Path) -> None:
    """Delete the run in ``out`` (:func:`run_entries`; other files stay, and so does a
    ``checkpoints/`` that holds more than ``step_<N>`` folders)."""
    for entry in run_entries(out):
        remove_entry(entry)
    drop_empty_checkpoints(out)


def drop_empty_checkpoints(out: Path) -> None:
    """Remove ``out/checkpoints`` when it is an empty folder (not a link)."""
    ckpts = out / "checkpoints"
    if ckpts.is_dir() and not ckpts.is_symlink() and not any(ckpts.iterdir()):
        ckpts.rmdir()
