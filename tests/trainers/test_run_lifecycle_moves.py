"""An --overwrite's moves of the earlier run are all or nothing (an error at any rename rolls
back, a restore cut short finishes when called again), a run stopped by Ctrl-C after its first
update keeps both runs, a checkpoints/ link is never replaced, and the folder lock: taken by
open() only, ownership without fcntl, a file system that cannot lock."""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from mimic_envs.trainers import replaced_run, run_lock
from mimic_envs.trainers.interrupt_save import signals_held
from mimic_envs.trainers.policy_records import POLICY_FILE
from mimic_envs.trainers.ppo_config import PPOConfig
from mimic_envs.trainers.replaced_run import (
    move_run_aside,
    replaced_runs,
    restore_command,
    restore_replaced_run,
)
from mimic_envs.trainers.run_folder import LOCK_FILE, RunFolder
from mimic_envs.trainers.run_folder_checks import check_run_folder

ENV_ID = "MimicGo2-Trot-v0"


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def _earlier(out: Path) -> Path:
    """A finished run's entries (files only; nothing trained)."""
    for name in ("policy", "checkpoints/step_64", "checkpoints/step_128", "tb"):
        (out / name).mkdir(parents=True)
    (out / "config.json").write_text(json.dumps({"trainer": "x", "config": {}}))
    for folder in ("policy", "checkpoints/step_64", "checkpoints/step_128"):
        (out / folder / "weights.bin").write_bytes(folder.encode())
        (out / folder / POLICY_FILE).write_text('{"trainer": "x", "obs_mode": "teacher"}')
    (out / "tb" / "progress.csv").write_text("a\n1\n")
    (out / "notes.txt").write_text("mine")
    return out


def _run(out: Path, **kwargs) -> RunFolder:
    cfg = dataclasses.replace(PPOConfig(), checkpoint_every=0)
    return RunFolder("x", ENV_ID, out, cfg, steps=10, progress=False, tensorboard=False,
                     **kwargs)  # fmt: skip


def _save(folder: Path, *_: object) -> None:
    (folder / "weights.bin").write_bytes(b"new")
    (folder / POLICY_FILE).write_text(json.dumps({"trainer": "x", "obs_mode": "teacher"}))


def _fail_at(monkeypatch, k: int, exc: BaseException) -> list[int]:
    """``os.replace`` raises ``exc`` at its k-th call (once)."""
    real, calls = os.replace, [0]

    def replace(a, b):
        calls[0] += 1
        if calls[0] == k:
            raise exc
        return real(a, b)

    monkeypatch.setattr(os, "replace", replace)
    return calls


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5])
def test_an_interrupt_while_moving_aside_moves_back_what_moved(tmp_path, monkeypatch, k):
    out = _earlier(tmp_path / "run")
    before = _tree(out)
    _fail_at(monkeypatch, k, KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        move_run_aside(out)
    monkeypatch.undo()
    assert _tree(out) == before and replaced_runs(out) == []


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 6, 7, 8])
def test_a_restore_cut_short_finishes_when_called_again(tmp_path, monkeypatch, k):
    out = _earlier(tmp_path / "run")
    before = _tree(out)
    run = _run(out, overwrite=True).start()  # writes config.json
    run.policy_writer(_save)(run.out_dir / "policy")  # and a policy/, no checkpoint
    _fail_at(monkeypatch, k, KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        run.failed()
    monkeypatch.undo()
    run.failed()  # at exit: the pass that finishes it
    assert _tree(out) == before
    assert sorted(p.name for p in out.iterdir()) == ["checkpoints", "config.json", "notes.txt",
                                                     "policy", "tb"]  # fmt: skip


@pytest.mark.parametrize("k", [1, 3, 5, 7])
def test_the_restore_line_after_a_restore_cut_short_keeps_what_moved_back(tmp_path, monkeypatch, k):
    """A restore cut short for good (SIGKILL): the line the next run prints restores it."""
    out = _earlier(tmp_path / "run")
    before = _tree(out)
    aside = move_run_aside(out)
    (out / "config.json").write_text("{}")  # the replacing run's
    _fail_at(monkeypatch, k, OSError(errno.EIO, "I/O error"))
    with pytest.raises(OSError):
        restore_replaced_run(out, aside)
    monkeypatch.undo()
    if aside.is_dir():
        subprocess.run(["bash", "-c", restore_command(out, aside)], check=True)
    assert {n: b for n, b in _tree(out).items() if not n.startswith(".discard-")} == before


def test_moves_hold_ctrl_c_and_a_start_stops_once_moved(tmp_path, capsys):
    out = _earlier(tmp_path / "run")
    run = _run(out, overwrite=True).prepare()
    real = replaced_run._move_all

    def interrupted_move(*args):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C in the middle of the move
        time.sleep(0.05)
        real(*args)

    replaced_run._move_all = interrupted_move
    try:
        with pytest.raises(KeyboardInterrupt):
            run.open()  # the move finishes, then the Ctrl-C stops the run: the earlier one is back
    finally:
        replaced_run._move_all = real
    assert "still moving the earlier run" in capsys.readouterr().err
    assert (out / "checkpoints" / "step_128" / "weights.bin").is_file()
    assert replaced_runs(out) == [] and not (out / LOCK_FILE).exists()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_signals_held_can_deliver_the_signal_after_the_block():
    done = []
    with pytest.raises(KeyboardInterrupt), signals_held("wait", redeliver=True):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        done.append(1)
    assert done == [1] and signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_second_ctrl_c_while_saving_is_held(tmp_path, capsys):
    """A real second Ctrl-C during the interrupted save: "still saving", and the save ends."""
    run = _run(tmp_path / "run").start()
    run.advance(8)
    run.update_done("snapshot", 8)

    def save(folder: Path, snapshot: object, steps: int) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)  # the handler runs here: it only prints
        _save(folder)

    stopped = run.interrupted(save)
    assert "interrupted after 8 env steps" in str(stopped)
    assert "still saving the policy" in capsys.readouterr().err
    assert (tmp_path / "run" / "policy" / "weights.bin").read_bytes() == b"new"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_ctrl_c_after_an_update_keeps_both_runs(tmp_path, capsys):
    out = _earlier(tmp_path / "run")
    earlier = _tree(out)
    run = _run(out, overwrite=True).start()
    assert "a later Ctrl-C leaves it aside" in capsys.readouterr().err
    run.advance(8)
    run.update_done("snapshot", 8)
    stopped = run.interrupted(_save)
    assert "interrupted after 8 env steps" in str(stopped)
    (aside,) = replaced_runs(out)
    err = capsys.readouterr().err
    assert f"the earlier run stays aside in {aside}" in err and "to restore it instead" in err
    assert (out / "checkpoints" / "step_8" / "weights.bin").read_bytes() == b"new"
    assert {n.removeprefix(aside.name + "/"): b for n, b in _tree(aside).items()} == {
        n: b for n, b in earlier.items() if n != "notes.txt"}  # fmt: skip
    # resumed, the run deletes it at its first scheduled checkpoint (or at its end)
    resumed = _run(out, resumed_from=8).start()
    resumed.policy_writer(_save)(resumed.checkpoint_folder(9))
    assert replaced_runs(out) == []
    resumed.finish()


def test_the_restore_line_after_a_kept_run_brings_it_back(tmp_path):
    out = _earlier(tmp_path / "run")
    earlier = _tree(out)
    run = _run(out, overwrite=True).start()
    run.update_done("snapshot", 8)
    run.interrupted(_save)
    (aside,) = replaced_runs(out)
    with pytest.raises(FileExistsError, match="stopped before its first scheduled checkpoint"):
        check_run_folder(out, overwrite=True)
    subprocess.run(["bash", "-c", restore_command(out, aside)], check=True)
    assert _tree(out) == earlier


def test_overwrite_refuses_a_checkpoints_link_to_step_folders(tmp_path):
    out = _earlier(tmp_path / "run")
    elsewhere = tmp_path / "ckpts"
    (out / "checkpoints").rename(elsewhere)
    (out / "checkpoints").symlink_to(elsewhere)
    before = _tree(elsewhere)
    match = r"checkpoints is a link to .*ckpts, which holds step_<N> folders"
    with pytest.raises(FileExistsError, match=match):
        _run(out, overwrite=True).prepare()
    with pytest.raises(FileExistsError, match=match):
        move_run_aside(out)
    assert _tree(elsewhere) == before and (out / "policy" / "weights.bin").is_file()


def test_ctrl_c_before_the_first_update_removes_only_step_folders(tmp_path):
    out = tmp_path / "run"
    run = _run(out).start()
    run.policy_writer(_save)(run.checkpoint_folder(0))
    (out / "checkpoints" / "best.zip").write_bytes(b"mine")
    run.interrupted(_save)
    assert sorted(p.name for p in out.iterdir()) == ["checkpoints"]
    assert [p.name for p in (out / "checkpoints").iterdir()] == ["best.zip"]


def _locked_elsewhere(path: Path) -> bool:
    """Another open file description can not take the lock on ``path``."""
    import fcntl

    with open(path) as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(fh, fcntl.LOCK_UN)
        return False


def test_prepare_takes_no_lock(tmp_path):
    """A run that fails between prepare() and open() (an env argument that does not exist)
    leaves the folder free, even one a killed run left a .lock in."""
    out = _earlier(tmp_path / "run")
    (out / LOCK_FILE).write_text("4242\n")  # a killed run's
    run = _run(out, overwrite=True).prepare()
    assert not (out / LOCK_FILE).exists() or not _locked_elsewhere(out / LOCK_FILE)
    run.open()
    assert _locked_elsewhere(out / LOCK_FILE)
    run.failed()
    assert not (out / LOCK_FILE).exists()


def test_without_fcntl_a_failed_run_puts_the_earlier_one_back(tmp_path, monkeypatch):
    monkeypatch.setattr(run_lock, "fcntl", None)
    monkeypatch.setattr(
        run_lock, "_WARNED_NO_FCNTL", [True]
    )  # warned: tests/trainers/test_run_lock.py
    out = _earlier(tmp_path / "run")
    before = _tree(out)
    run = _run(out, overwrite=True).start()
    assert len(replaced_runs(out)) == 1
    run.failed()
    assert _tree(out) == before and replaced_runs(out) == []


class _NoLocks:
    """fcntl on a file system without locks (ENOLCK, as some NFS mounts)."""

    LOCK_EX, LOCK_NB = 2, 4

    @staticmethod
    def flock(fd, op):
        raise OSError(errno.ENOLCK, os.strerror(errno.ENOLCK))


def test_a_file_system_without_locks_warns_once_and_trains(tmp_path, monkeypatch):
    monkeypatch.setattr(run_lock, "fcntl", _NoLocks)
    monkeypatch.setattr(run_lock, "_WARNED", set())
    out = tmp_path / "run"
    with pytest.warns(UserWarning, match=r"cannot lock .*\.lock \(No locks available\)") as seen:
        run = _run(out).start()
        run.finish()
        _run(out, overwrite=True).start().finish()
    assert len(seen) == 1 and (out / "config.json").is_file()
