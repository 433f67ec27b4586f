"""The run folder every built-in trainer writes, and the bookkeeping around its training loop.

:class:`RunFolder` does what each trainer did by hand: ``config.json``, seeding, the
TensorBoard writer, the progress bar, the checkpoint schedule, the time budget, the final
policy folder, the save on Ctrl-C and the :class:`~mimic_envs.trainers.base.TrainResult`;
and, for a resumed run (``resumed_from=N``), their continuation at env step N. Layout::

    DIR/config.json               trainer, env id, seed, steps, env_kwargs, config; at the end
                                  trained_steps and seconds (and "interrupted": true after a
                                  Ctrl-C; in a resumed run "resumed_from": N, "seconds" this
                                  session's and "seconds_total" the sessions' that recorded
                                  theirs, trained_steps counting all of them)
    DIR/tb/                       TensorBoard scalars, and progress.csv (one row per update,
                                  ``time/total_timesteps`` = env steps)
    DIR/checkpoints/step_<N>/     every ``checkpoint_every`` env steps, and the final one: a
                                  policy folder (policy.json + weights, and the PPO
                                  trainers' train_state.pt), like policy/
    DIR/policy/                   the final policy: policy.json + the trainer's weight files

:meth:`RunFolder.prepare` refuses a folder that holds an earlier run unless ``overwrite``
(:func:`~mimic_envs.trainers.run_folder_checks.prepare_run_folder`) and changes nothing on
disk; only :meth:`RunFolder.open`, once the envs and networks are built, moves the earlier run
aside (``DIR/.replaced-<UTC>/``, :func:`~mimic_envs.trainers.replaced_run.move_run_aside`) and
writes the new one, so a run that fails to start (a bad reference file, a robot mismatch, a
device this machine lacks) leaves the folder as it was. The earlier run is moved back when the
new one fails before its first checkpoint or is stopped before its first update
(:meth:`RunFolder.failed`, :meth:`RunFolder.interrupted`, or at the latest when the process
exits), stays aside when a Ctrl-C saves the new one's policy (printed, with how to restore
it), and is deleted once the new one saves a scheduled checkpoint or finishes. While a run is
open its process holds an exclusive lock on ``DIR/.lock`` (:meth:`RunFolder.prepare` only
checks it): a second run into the folder (a second ``--resume``, an ``--overwrite``) is
refused, naming the pid. Every policy folder is written whole (:meth:`RunFolder.policy_writer`,
:func:`~mimic_envs.trainers.policy_folder_writer.write_policy_folder`). ``train()`` reads::

    run = RunFolder(self.name, env_id, out_dir, config, seed=seed, steps=steps,
                    env_kwargs=env_kwargs, progress=progress, overwrite=overwrite)
    run.prepare()                            # refuse a used folder, seed; changes nothing
    ...build envs and networks...
    run.open()                               # lock, earlier run aside, config.json, tb/

    @run.policy_writer                       # each policy folder written whole
    def save_policy(folder, ...): ...

    try:
        for batch in ...:
            run.advance(n)                   # progress bar, env-step count
            ...update...
            run.update_done(snapshot())      # the weights a Ctrl-C saves
            run.log(scalars)                 # TensorBoard, progress.csv, progress bar
            if run.checkpoint_due():
                save_policy(run.checkpoint_folder())
            if run.out_of_time():
                break
    except KeyboardInterrupt:
        raise run.interrupted(save_snapshot) from None  # saves the last finished update
    except BaseException:
        run.failed()                         # no checkpoint yet: the earlier run is back
        raise
    save_policy(run.checkpoint_folder())     # the final one
    save_policy(run.policy_dir)
    return run.finish(metrics)
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mimic_envs.ground.files import write_text_atomic
from mimic_envs.trainers.base import TrainResult
from mimic_envs.trainers.interrupt_save import holds_step, signals_held
from mimic_envs.trainers.policy_folder_writer import copy_policy_files, write_policy_folder
from mimic_envs.trainers.policy_records import checkpoint_steps
from mimic_envs.trainers.progress_csv import PROGRESS_CSV, ProgressRows
from mimic_envs.trainers.replaced_run import (
    MOVING_NOTE,
    kept_aside_line,
    move_run_aside,
    moved_aside_line,
    replaced_runs,
    restore_replaced_run,
)
from mimic_envs.trainers.resume import refuse_resume_overwrite
from mimic_envs.trainers.rollout_stats import make_progress, progress_postfix
from mimic_envs.trainers.run_entries import remove_run_entries, write_run_config
from mimic_envs.trainers.run_folder_checks import check_run_folder
from mimic_envs.trainers.run_lock import (
    LOCK_FILE,
    OPEN_RUNS,
    RunLock,
    abandon_run,
    refuse_if_in_use,
)
from mimic_envs.trainers.run_seeds import resume_seed, seed_everything

__all__ = ["LOCK_FILE", "PROGRESS_CSV", "RunFolder", "TrainingInterrupted", "abandon_run",
           "env_make_id", "refuse_if_in_use", "resume_seed", "seed_everything"]  # fmt: skip


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a run; the weights of its last finished update were saved (when one
    finished). ``str()`` is the one line to print: how many steps were trained, where the
    policy is."""

    def __init__(self, message: str, out_dir: Path, env_steps: int, policy_dir: Path | None):
        super().__init__(message)
        self.out_dir, self.env_steps, self.policy_dir = out_dir, env_steps, policy_dir


def env_make_id(env_id: str) -> str:
    """The id to pass to ``gym.make``: ``mimic_envs:<id>`` unless a module is named."""
    return env_id if ":" in env_id else f"mimic_envs:{env_id}"


class RunFolder:
    """One training run: its folder, its configuration and its clock.

    Args:
        trainer: trainer name recorded in ``config.json``.
        env_id: the env trained on.
        out_dir: run folder (created).
        config: the trainer's config dataclass; ``total_steps`` is replaced by ``steps``
            when given, and ``checkpoint_every`` / ``time_budget_s`` are read from it when
            it has them.
        seed: seeds Python, numpy and torch (:func:`seed_everything`).
        steps: env steps asked for (default ``config.total_steps``).
        env_kwargs: env keyword arguments, recorded in ``config.json``; the config's own
            ``env_kwargs`` field (when it has one) supplies the defaults.
        progress: show a progress bar.
        tensorboard: open a :class:`torch.utils.tensorboard.SummaryWriter` on ``tb/`` (a
            trainer whose library logs itself, as SB3 does, passes False).
        overwrite: let :meth:`open` replace an earlier run in ``out_dir`` (its ``policy/``,
            ``checkpoints/step_<N>/``, ``tb/`` and ``config.json``: moved aside, deleted once
            this run saves a scheduled checkpoint or finishes, moved back if it fails before
            its first checkpoint or is stopped before its first update); without it such a
            folder is refused, and so is, even with it, a folder whose ``config.json`` is no
            run's or whose ``checkpoints/`` is a link to step folders.
        resumed_from: continue the run in ``out_dir`` that trained this many env steps
            (:func:`~mimic_envs.trainers.resume.resume_point`): nothing is cleared, the step
            count, checkpoint schedule, TensorBoard and ``progress.csv`` go on from there
            (rows logged past it by an interrupted run are dropped), ``config.json`` records
            ``"resumed_from"``, and the seed is :func:`resume_seed` (:attr:`stream_seed`).
    """

    def __init__(
        self,
        trainer: str,
        env_id: str,
        out_dir: str | Path,
        config: Any,
        *,
        seed: int = 0,
        steps: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        progress: bool = True,
        tensorboard: bool = True,
        overwrite: bool = False,
        resumed_from: int = 0,
    ) -> None:
        refuse_resume_overwrite(out_dir if resumed_from else None, overwrite)
        self.trainer, self.env_id, self.seed = trainer, env_id, seed
        self.out_dir = Path(out_dir)
        self.total = int(steps if steps is not None else config.total_steps)
        if self.total <= 0:
            raise ValueError(f"steps must be a positive number of env steps, got {self.total}")
        self.config = dataclasses.replace(config, total_steps=self.total)
        self.env_kwargs = {**getattr(config, "env_kwargs", {}), **(env_kwargs or {})}
        self.resumed_from = int(resumed_from)
        self.env_steps = self.resumed_from
        """Env steps trained so far (:meth:`advance` adds)."""
        self.last: dict[str, float] = {}
        """The latest value of every scalar logged."""
        self._every = int(getattr(config, "checkpoint_every", 0) or 0)
        # the first multiple of checkpoint_every past the steps already trained
        self._next_ckpt = (
            (self.resumed_from // self._every + 1) * self._every if self._every else None
        )
        self._budget = getattr(config, "time_budget_s", None)
        self._progress = progress
        self._bar: Any = None
        self.writer: Any = None
        self._tensorboard = tensorboard
        self._overwrite = overwrite
        self._opened = False
        self._csv = ProgressRows(self.tb_dir / PROGRESS_CSV)
        self._trained: tuple[int, Any] = (self.resumed_from, None)
        self._earlier_config: str | None = None  # a resumed run's config.json as it was
        self._lock = RunLock(self.out_dir)
        self._holding = False  # open() took the folder (locked where locks work), not let go
        self._aside: Path | None = None  # the earlier run, moved aside by open() (overwrite)
        self._restoring = False  # moving it back began: its checkpoints are not this run's
        self._checkpoints: set[Path] = set()  # written by policy_writer
        self.reference: dict[str, Any] | None = None
        """The reference the run trains on (:func:`~mimic_envs.envs.reference_record.
        reference_record`, taken by :meth:`open`): every ``policy.json`` records it."""
        self.t0 = time.perf_counter()

    @property
    def stream_seed(self) -> int:
        """The seed of the envs' and networks' generators: ``seed``, or :func:`resume_seed`
        of a resumed run."""
        return resume_seed(self.seed, self.resumed_from) if self.resumed_from else self.seed

    @property
    def tb_dir(self) -> Path:
        return self.out_dir / "tb"

    @property
    def checkpoint_dir(self) -> Path:
        return self.out_dir / "checkpoints"

    @property
    def policy_dir(self) -> Path:
        """``DIR/policy`` (created on first use)."""
        path = self.out_dir / "policy"
        path.mkdir(parents=True, exist_ok=True)
        return path

    def start(self, bar_total: int | None = None) -> RunFolder:
        """:meth:`prepare` and :meth:`open` at once (nothing to build in between)."""
        return self.prepare().open(bar_total)

    def prepare(self) -> RunFolder:
        """Refuse a folder that holds an earlier run (unless ``overwrite``) or that another
        process trains in, and seed; nothing on disk changes and nothing is locked yet
        (:meth:`open` locks). Call it before building the envs and networks.

        Raises:
            FileExistsError: the folder holds an earlier run and ``overwrite`` is False, is a
                file, or another process trains in it.
            ValueError: ``env_kwargs`` ask for an autoreset mode other than SAME_STEP (what the
                trainers' libraries expect).
        """
        mode = self.env_kwargs.get("autoreset_mode")
        if mode is not None and str(getattr(mode, "value", mode)) != "SameStep":
            raise ValueError(
                f"env_kwargs autoreset_mode={mode!r}: the trainers run SAME_STEP autoreset (what "
                "SB3 and torchrl expect); drop it"
            )
        if self.out_dir.exists() and not self.out_dir.is_dir():
            raise FileExistsError(f"run folder {self.out_dir} is a file; pass another --out")
        refuse_if_in_use(self.out_dir)  # a run training there now: refused
        if not self.resumed_from:  # (the run to continue is there on purpose)
            check_run_folder(self.out_dir, self._overwrite)
        seed_everything(self.stream_seed)
        return self

    def open(self, bar_total: int | None = None) -> RunFolder:
        """The run has started (envs and networks built): lock the folder, move an earlier run
        aside (with ``overwrite``; printed), write ``config.json``, open the writer and the
        progress bar, and start the clock.

        ``bar_total``: the progress bar's length when the loop runs past the steps asked for
        (whole batches).

        Raises:
            FileExistsError: another process trains in the folder, or it holds an earlier run
                and ``overwrite`` is False.
        """
        from mimic_envs.envs.reference_record import reference_record

        # once, as the envs were just built: a reference saved into the registry later (a
        # shadowing user one) changes what the id names, not what this run trains on
        self.reference = reference_record(self.env_id, self.env_kwargs)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._lock.acquire(create=True)
        self._holding = True
        OPEN_RUNS[self.out_dir.resolve()] = self
        try:
            if self.resumed_from:
                self._earlier_config = (self.out_dir / "config.json").read_text()
                self._csv.keep_up_to(self.resumed_from)
                leftover = replaced_runs(self.out_dir)  # a Ctrl-C left it: goes at a checkpoint
                self._aside = leftover[-1] if leftover else None
            else:
                check_run_folder(self.out_dir, self._overwrite)
                if self._overwrite:  # a Ctrl-C during the move stops the run once it is done
                    with signals_held(MOVING_NOTE, redeliver=True):
                        self._aside = move_run_aside(self.out_dir)
        except BaseException:
            if self._aside is not None and not self.resumed_from:
                self._put_back()
            self._release()
            raise
        if self._aside is not None and not self.resumed_from:
            print(moved_aside_line(self.out_dir, self._aside), file=sys.stderr)
        self._opened = True
        self._write_config()
        if self._tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            # purge_step: events an interrupted run logged past the resume point are hidden
            purge = {"purge_step": self.resumed_from + 1} if self.resumed_from else {}
            self.writer = SummaryWriter(str(self.tb_dir), **purge)
        self._bar = make_progress(
            bar_total or self.total, f"{self.trainer} {self.env_id}", enabled=self._progress
        )
        if self.resumed_from:
            self._bar.update(self.resumed_from)
        self.start_clock()
        return self

    @property
    def progress_rows(self) -> tuple[list[str], list[dict[str, str]]]:
        """A resumed run's earlier ``progress.csv``: its columns and its rows up to the resume
        point (after :meth:`open`; empty for a new run), for a trainer whose library writes
        the file itself to start from."""
        return list(self._csv.columns), list(self._csv.rows)

    def start_clock(self) -> None:
        """Restart the clock of :attr:`seconds` (steps/s, ``seconds`` in ``config.json``) and
        of the time budget: call it where the training loop begins, after building the envs
        and networks."""
        self.t0 = time.perf_counter()

    def advance(self, n: int) -> None:
        """Count ``n`` more env steps."""
        self.env_steps += int(n)
        if self._bar is not None:
            self._bar.update(int(n))

    @property
    def seconds(self) -> float:
        """Wall-clock seconds since :meth:`start_clock`."""
        return time.perf_counter() - self.t0

    @property
    def steps_per_second(self) -> float:
        """Env steps per second of this run (of a resumed one: since it resumed)."""
        return (self.env_steps - self.resumed_from) / max(self.seconds, 1e-9)

    def log(self, scalars: dict[str, float], **postfix: str) -> None:
        """Write ``scalars`` at the current env step (plus ``perf/steps_per_sec``) to
        TensorBoard and ``tb/progress.csv``, and show the progress-bar figures
        (:func:`progress_postfix`, plus ``postfix``)."""
        scalars = {**scalars, "perf/steps_per_sec": self.steps_per_second}
        if self.writer is not None:
            for key, value in scalars.items():
                self.writer.add_scalar(key, value, self.env_steps)
            self._csv.append({"time/total_timesteps": float(self.env_steps), **scalars})
        self.last.update(scalars)
        self.set_postfix(**postfix)

    def set_postfix(self, **postfix: str) -> None:
        """Refresh the progress bar's figures from :attr:`last`."""
        if self._bar is not None:
            self._bar.set_postfix(**progress_postfix(self.last), **postfix)

    def checkpoint_due(self, env_steps: int | None = None) -> bool:
        """True once per ``checkpoint_every`` env steps (never when it is 0)."""
        steps = self.env_steps if env_steps is None else env_steps
        if self._next_ckpt is None or steps < self._next_ckpt:
            return False
        while self._next_ckpt <= steps:
            self._next_ckpt += self._every
        return True

    def policy_writer(self, save: Callable[..., None]) -> Callable[..., None]:
        """``save(folder, ...)`` (a trainer's writer of a policy folder) made to write each
        folder whole (:func:`~mimic_envs.trainers.policy_folder_writer.write_policy_folder`);
        once it wrote a checkpoint, the earlier run an ``overwrite`` moved aside is deleted. A
        checkpoint written already (the final save of a step just checkpointed) is skipped."""

        @functools.wraps(save)
        def write(folder: Path, *args: Any, **kwargs: Any) -> None:
            folder = Path(folder)  # (a temporary folder being filled is named .step_<N>.*)
            checkpoint = folder.parent == self.checkpoint_dir and folder.name.startswith("step_")
            if checkpoint and folder in self._checkpoints:
                return  # the final save of a step just checkpointed: the same weights
            write_policy_folder(folder, lambda stage: save(stage, *args, **kwargs))
            if checkpoint:
                self._checkpoints.add(folder)
                self._drop_aside()

        return write

    def checkpoint_folder(self, env_steps: int | None = None) -> Path:
        """``checkpoints/step_<N>/`` (created), where a checkpoint is saved as a policy folder
        (policy.json + weights) that ``load_policy``, ``mimic eval`` and ``mimic export``
        take like ``policy/``."""
        steps = self.env_steps if env_steps is None else env_steps
        folder = self.checkpoint_dir / f"step_{steps}"
        folder.mkdir(parents=True, exist_ok=True)
        return folder

    @property
    def progress(self) -> float:
        """Share of the run done, 0 to 1: of its steps, or of its time budget if that is
        further along."""
        done = self.env_steps / max(self.total, 1)
        if self._budget is not None:
            done = max(done, self.seconds / max(self._budget, 1e-9))
        return min(done, 1.0)

    def out_of_time(self) -> bool:
        """True once the config's ``time_budget_s`` (if any) is spent."""
        return self._budget is not None and self.seconds > self._budget

    def close(self) -> None:
        """Close the progress bar and the writer (safe to call twice)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def finish(self, metrics: dict[str, float] | None = None) -> TrainResult:
        """Rewrite ``config.json`` with the steps trained and the time, delete the earlier run
        an ``overwrite`` moved aside, close, unlock, and return the result (``metrics``: the
        final figures; default the last logged ones)."""
        seconds = self.seconds
        self.close()
        self._write_config(trained_steps=self.env_steps, seconds=seconds)
        self._drop_aside()
        self._release()
        figures = {**(self.last if metrics is None else metrics)}
        figures["perf/steps_per_sec"] = (self.env_steps - self.resumed_from) / max(seconds, 1e-9)
        return TrainResult(self.out_dir, self.out_dir / "policy", self.env_steps, seconds, figures,
                           resumed_from=self.resumed_from)  # fmt: skip

    def update_done(self, snapshot: Any, env_steps: int | None = None) -> None:
        """Record that an update finished after ``env_steps`` env steps (default: all so
        far), with ``snapshot``: what :meth:`interrupted` hands its ``save`` (a copy of the
        weights, not a view that the next update changes)."""
        self._trained = (self.env_steps if env_steps is None else int(env_steps), snapshot)

    def interrupted(self, save: Callable[[Path, Any, int], None]) -> TrainingInterrupted:
        """After a Ctrl-C: save the last finished update (:meth:`update_done`) with
        ``save(folder, snapshot, env_steps)`` to ``checkpoints/step_<N>/`` (unless that already
        holds step N, intact) and the same into ``policy/``, record ``trained_steps`` and
        ``"interrupted": true`` in ``config.json``, unlock, and return the exception to raise,
        whose message is the line to print. Further Ctrl-Cs wait for the save. An earlier run
        an ``overwrite`` moved aside stays there (a line names it and how to restore it). When
        no update finished nothing is saved and the entries this run wrote are removed again
        (the folder no longer holds a run, so it can be trained into without ``overwrite``),
        and that earlier run is moved back."""
        seconds = self.seconds
        self.close()
        steps, snapshot = self._trained
        try:
            if not self._opened:
                return TrainingInterrupted("interrupted before training started", self.out_dir, 0,
                                           None)  # fmt: skip
            with signals_held():
                return self._save_interrupted(save, steps, snapshot, seconds)
        finally:
            self._release()

    def _save_interrupted(
        self, save: Callable[[Path, Any, int], None], steps: int, snapshot: Any, seconds: float
    ) -> TrainingInterrupted:
        if self.resumed_from and snapshot is None:
            if self._earlier_config is not None:
                write_text_atomic(self.out_dir / "config.json", self._earlier_config)
            message = (f"interrupted before the first update of the resumed run finished: "
                       f"{self.out_dir} is as it was ({steps} env steps trained)")  # fmt: skip
            return TrainingInterrupted(message, self.out_dir, steps, self.out_dir / "policy")
        if steps <= 0 or snapshot is None:
            restored = self._put_back()
            message = (f"interrupted before the first update finished: nothing was trained "
                       f"or saved in {self.out_dir}")  # fmt: skip
            if restored:
                message += "; the earlier run there is back"
            return TrainingInterrupted(message, self.out_dir, 0, None)
        self.env_steps = steps
        folder = self.checkpoint_dir / f"step_{steps}"
        if not holds_step(folder, steps):
            write_policy_folder(folder, lambda stage: save(stage, snapshot, steps))
        write_policy_folder(self.out_dir / "policy", lambda stage: copy_policy_files(folder, stage))
        self._write_config(trained_steps=steps, seconds=seconds, interrupted=True)
        policy = self.out_dir / "policy"
        if self._aside is not None:  # both runs kept: the user chooses
            print(kept_aside_line(self.out_dir, self._aside), file=sys.stderr)
        message = f"interrupted after {steps} env steps trained; policy saved to {policy}"
        return TrainingInterrupted(message, self.out_dir, steps, policy)

    def failed(self) -> None:
        """The run stopped with an error: when it replaced an earlier run (``overwrite``) and
        saved no checkpoint, remove what it wrote and move the earlier run back (a resumed run:
        put its ``config.json`` back; a new run in a free folder keeps what it wrote, its logs
        to look at); unlock. Safe to call twice, and after :meth:`finish`."""
        if not self._opened or not self._holding:
            self._release()
            return
        self.close()
        if self.resumed_from:
            if self._earlier_config is not None and not self._has_new_checkpoint():
                write_text_atomic(self.out_dir / "config.json", self._earlier_config)
        elif self._aside is None:
            pass  # a new run's own entries stay, its logs to look at
        elif self._has_new_checkpoint() and not self._restoring:
            self._drop_aside()
        elif self._put_back():
            print(f"the run in {self.out_dir} stopped before its first checkpoint: the earlier "
                  "run there is back", file=sys.stderr)  # fmt: skip
        self._release()

    def _has_new_checkpoint(self) -> bool:
        """A checkpoint of this run is on disk (past the resume point)."""
        return any(n > self.resumed_from for n in checkpoint_steps(self.out_dir))

    def _put_back(self) -> bool:
        """Remove the entries this new run wrote, and move back the earlier run (when one was
        moved aside); True when one was."""
        if self._aside is None:
            remove_run_entries(self.out_dir)
            return False
        self._restoring = True
        restore_replaced_run(self.out_dir, self._aside)  # called again when cut short: finishes
        self._aside = None
        return True

    def _drop_aside(self) -> None:
        """This run has a checkpoint: delete the earlier run it replaced."""
        if self._aside is not None:
            shutil.rmtree(self._aside, ignore_errors=True)
            self._aside = None

    def _release(self) -> None:
        self._holding = False
        self._lock.release()
        if OPEN_RUNS.get(self.out_dir.resolve()) is self:
            del OPEN_RUNS[self.out_dir.resolve()]

    def _earlier_seconds(self) -> float:
        """The training seconds the resumed run's ``config.json`` recorded (0 when none)."""
        try:
            earlier = json.loads(self._earlier_config or "{}")
            value = float(earlier.get("seconds_total", earlier.get("seconds", 0.0)))
        except (ValueError, TypeError, AttributeError):
            return 0.0
        return value if math.isfinite(value) and value >= 0 else 0.0

    def _write_config(self, **extra: Any) -> None:
        if self.resumed_from:
            extra["resumed_from"] = self.resumed_from
            if "seconds" in extra:  # beside trained_steps, which counts the earlier sessions
                extra["seconds_total"] = self._earlier_seconds() + extra["seconds"]
        write_run_config(self.out_dir, self.trainer, self.env_id, self.seed, self.total,
                         self.config, env_kwargs=self.env_kwargs, **extra)  # fmt: skip
