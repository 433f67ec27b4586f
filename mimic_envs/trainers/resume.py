"""Continuing a run: where it stopped and the training state its checkpoints hold.

``train(..., resume=RUN)`` (``mimic train ENV --resume RUN``) continues an sb3-ppo or
torchrl-ppo run in its own folder from its latest checkpoint: :func:`resume_point` checks the
run and finds that checkpoint, and each PPO policy folder holds :data:`TRAIN_STATE_FILE` beside
the policy (what the policy files do not: critic, optimizer, normalizer counts, step size).
"""

from __future__ import annotations

import io
import json
import shlex
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mimic_envs.ground.files import write_bytes_atomic
from mimic_envs.trainers.base import (
    POLICY_FILE,
    corrupt_file_error,
    read_policy_info,
    replaced_note,
)
from mimic_envs.trainers.policy_records import checkpoint_steps

__all__ = [
    "TRAIN_STATE_FILE",
    "ResumePoint",
    "checkpoint_problem",
    "read_train_state",
    "refuse_resume_overwrite",
    "resume_point",
    "run_arguments",
    "write_train_state",
]

TRAIN_STATE_FILE = "train_state.pt"
"""What a resumable trainer saves beside its policy files (``torch.save`` of a dict of
tensors and numbers): what continuing the run needs that the policy does not hold."""


@dataclass(frozen=True)
class ResumePoint:
    """Where :func:`resume_point` continues a run from."""

    run_dir: Path
    record: dict[str, Any]
    """The run's ``config.json``."""
    folder: Path
    """The policy folder (latest checkpoint, else ``policy/``) holding the train state."""
    trained_steps: int
    """Env steps trained when ``folder`` was saved: the resumed run starts here."""
    total: int
    """Env steps of the resumed run in all (> :attr:`trained_steps`)."""

    @property
    def config(self) -> dict[str, Any]:
        """The recorded trainer config (overrides for :meth:`Trainer.make_config`)."""
        return dict(self.record["config"])

    @property
    def seed(self) -> int:
        return int(self.record.get("seed") or 0)

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return dict(self.record.get("env_kwargs") or {})


def resume_point(
    run_dir: str | Path,
    trainer: str,
    env_id: str,
    steps: int | None,
    out_dir: str | Path | None = None,
) -> ResumePoint:
    """Check that ``run_dir`` is a ``trainer`` run on ``env_id`` that can continue to ``steps``
    env steps in all (default: the steps it was asked for, when it stopped short of them),
    and find its latest intact checkpoint (else its final ``policy/``) with a
    :data:`TRAIN_STATE_FILE` (a corrupt later one is skipped with a warning naming it).

    Raises:
        FileNotFoundError: ``run_dir`` holds no ``config.json`` or no checkpoint.
        ValueError: another trainer's or env's run, ``out_dir`` is another folder, ``steps``
            is not above the steps trained, or the checkpoint has no train state (a run
            written before runs could resume). Each a line that says what to do.
    """
    run = Path(run_dir)
    path = run / "config.json"
    if not path.is_file():
        raise FileNotFoundError(
            f"{run} is not a training run (no config.json); pass the --out folder of a "
            "`mimic train` run to --resume"
        )
    try:
        record = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise corrupt_file_error(path, exc) from None
    if not (isinstance(record, dict) and isinstance(record.get("config"), dict)):
        raise ValueError(f"{path} is not the config.json of a run (no trainer config)")
    if record.get("trainer") != trainer:
        raise ValueError(
            f"{run} is a {record.get('trainer')} run, not a {trainer} one; resume it with "
            f"--trainer {record.get('trainer')} (or drop --trainer)"
        )
    if str(record.get("env_id", "")).split(":")[-1] != env_id.split(":")[-1]:
        again = f"mimic train {record.get('env_id')} --resume {shlex.quote(str(run))}"
        raise ValueError(f"{run} trained on {record.get('env_id')}, not {env_id}; resume it "
                         f"with `{again}`")  # fmt: skip
    if out_dir is not None and Path(out_dir).resolve() != run.resolve():
        raise ValueError(f"a resumed run stays in its folder: pass out_dir={run} (not {out_dir})")
    folder = _intact_checkpoint(run)
    info = read_policy_info(folder)
    _warn_reference_change(run, env_id, record, info.get("reference"))
    trained = int(info.get("env_steps") or 0)
    asked = int(record.get("steps") or 0)
    if steps is None and trained >= asked:
        raise ValueError(f"{run} trained all its {trained} env steps; pass --steps S > {trained} "
                         "(the new total) to train it further")  # fmt: skip
    total = asked if steps is None else int(steps)
    if total <= trained:
        raise ValueError(f"--steps {total} is not more than the {trained} env steps {run} has "
                         f"trained; pass the new total (> {trained})")  # fmt: skip
    return ResumePoint(run, record, folder, trained, total)


def _intact_checkpoint(run: Path) -> Path:
    """The newest checkpoint of ``run`` (else its ``policy/``) whose files are intact
    (:func:`checkpoint_problem`); a newer broken one is skipped with a warning. When none is
    intact, the newest (loading it says what is wrong).

    Raises:
        FileNotFoundError: no checkpoint at all.
        ValueError: the checkpoint chosen has no train state.
    """
    steps = checkpoint_steps(run)
    candidates = [steps[n] for n in sorted(steps, reverse=True)]
    if (run / "policy" / POLICY_FILE).is_file():
        candidates.append(run / "policy")
    if not candidates:
        raise FileNotFoundError(
            f"{run} has no checkpoint to resume from; train it anew{replaced_note(run)}"
        )
    skipped: list[str] = []
    for folder in candidates:
        problem = checkpoint_problem(folder)
        if problem is None:
            break
        skipped.append(problem)
    else:  # none intact: the newest, whose load then says what is wrong with it
        folder, skipped = candidates[0], []
    if skipped:
        warnings.warn(
            f"skipped {len(skipped)} broken checkpoint(s) of {run} ({'; '.join(skipped)}): "
            f"resuming from {folder}",
            UserWarning,
            stacklevel=3,
        )
    if not (folder / TRAIN_STATE_FILE).is_file():
        raise ValueError(
            f"{folder} has no {TRAIN_STATE_FILE} (written before runs could resume): it can be "
            "evaluated or exported but not resumed; train a new run"
        )
    return folder


def checkpoint_problem(folder: str | Path) -> str | None:
    """Why the policy folder ``folder`` is broken, in one clause (None: intact): its
    ``policy.json`` does not read (:func:`~mimic_envs.trainers.base.read_policy_info`), or one
    of its weight files (``.pt``, ``.zip``, ``.npz``: zip archives, ``torch.save``'s too) is
    truncated or fails its checksums."""
    folder = Path(folder)
    try:
        read_policy_info(folder)
    except (ValueError, FileNotFoundError) as exc:
        return str(exc)
    for path in sorted(folder.iterdir()):
        if path.suffix not in (".pt", ".zip", ".npz") or not path.is_file():
            continue
        try:
            with zipfile.ZipFile(path) as archive:
                bad = archive.testzip()
        except (OSError, zipfile.BadZipFile, EOFError) as exc:
            return str(corrupt_file_error(path, exc))
        if bad is not None:
            return f"{path} is unreadable or corrupt (member {bad} fails its checksum)"
    return None


def _warn_reference_change(
    run: Path, env_id: str, record: dict[str, Any], recorded: dict[str, Any] | None
) -> None:
    """Warn when the env now tracks another reference than the one the run trained on (a user
    reference saved under the skill's name since): the resumed run would go on with it."""
    from mimic_envs.envs.reference_record import reference_record

    current = reference_record(env_id, record.get("env_kwargs"))
    if not (recorded and current) or recorded.get("fingerprint") == current["fingerprint"]:
        return
    trained = (
        f"{run} trained on reference {recorded.get('robot')} {recorded.get('skill')} "
        f"{recorded.get('fingerprint')} ({recorded.get('file')})"
    )
    fields = ("robot", "skill", "file")
    if all(recorded.get(k) == current[k] for k in fields):  # the same file, rebuilt
        now = f"that file has changed since (fingerprint now {current['fingerprint']})"
    else:
        now = f"{env_id} now tracks {current['fingerprint']} ({current['file']}), another motion"
    warnings.warn(
        f"{trained}; {now}, and the resumed run trains on that from here; train a new run to "
        "keep the two apart",
        UserWarning,
        stacklevel=3,
    )


def write_train_state(folder: Path, state: dict[str, Any]) -> None:
    """Write ``folder/``:data:`TRAIN_STATE_FILE` atomically (``torch.save`` of ``state``)."""
    import torch

    buffer = io.BytesIO()
    torch.save(state, buffer)
    write_bytes_atomic(folder / TRAIN_STATE_FILE, buffer.getvalue())


def read_train_state(folder: Path) -> dict[str, Any]:
    """Read ``folder/``:data:`TRAIN_STATE_FILE` (tensors on the CPU).

    Raises:
        ValueError: the file is truncated, garbage or not a dict.
    """
    import pickle
    import zipfile

    import torch

    path = folder / TRAIN_STATE_FILE
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, OSError, pickle.UnpicklingError, zipfile.BadZipFile) as exc:
        raise corrupt_file_error(path, exc) from None
    if not isinstance(state, dict):
        raise ValueError(f"{path} is not a train state (not a dict); train a new run")
    return state


def run_arguments(
    trainer: Any,
    env_id: str,
    config: Any,
    out_dir: str | Path,
    *,
    seed: int,
    steps: int | None,
    env_kwargs: dict[str, Any] | None,
    resume: str | Path | None,
    overwrite: bool = False,
) -> tuple[ResumePoint | None, Any, int, int | None, dict[str, Any] | None]:
    """A PPO trainer's ``train()`` arguments as the run uses them: ``(point, config, seed,
    steps, env_kwargs)``. A new run keeps them (``config`` None: the trainer's defaults); a
    resumed one (``resume``) takes its recorded config, seed and env arguments, and ``steps``
    becomes the new total (:func:`resume_point`, :meth:`~mimic_envs.trainers.base.Trainer.
    resume_config`).

    Raises:
        ValueError: ``resume`` and ``overwrite`` both given (:func:`refuse_resume_overwrite`).
    """
    refuse_resume_overwrite(resume, overwrite)
    if resume is None:
        return (
            None,
            config if config is not None else trainer.make_config(env_id),
            seed,
            steps,
            env_kwargs,
        )
    point = resume_point(resume, trainer.name, env_id, steps, out_dir)
    config = trainer.resume_config(env_id, point, config)
    return point, config, point.seed, point.total, point.env_kwargs


def refuse_resume_overwrite(resume: str | Path | None, overwrite: bool) -> None:
    """Refuse ``resume=RUN`` with ``overwrite=True``: one continues the run, the other replaces
    it.

    Raises:
        ValueError: both given.
    """
    if resume is not None and overwrite:
        raise ValueError(
            f"resume={str(resume)!r} continues the run in its folder and overwrite=True would "
            "replace it: pass one of them (--resume refuses --overwrite likewise)"
        )
