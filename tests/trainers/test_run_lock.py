"""The run lock (``DIR/.lock``): it records the pid and host of the run holding it, names both
when it refuses a second run (a lock file of before the host was recorded still reads), and
where there is no ``fcntl`` (Windows) the runs go on unlocked with one warning per process."""

from __future__ import annotations

import fcntl
import os
import socket
import warnings

import pytest

from mimic_envs.trainers import run_lock
from mimic_envs.trainers.run_lock import LOCK_FILE, RunLock, refuse_if_in_use


def test_the_lock_file_holds_the_pid_and_the_host(tmp_path):
    lock = RunLock(tmp_path)
    lock.acquire(create=True)
    try:
        assert (tmp_path / LOCK_FILE).read_text() == f"{os.getpid()} {socket.gethostname()}\n"
    finally:
        lock.release()
    assert not (tmp_path / LOCK_FILE).exists()


def test_a_folder_in_use_is_refused_naming_the_pid_and_the_host_of_its_run(tmp_path):
    holder = RunLock(tmp_path)
    holder.acquire(create=True)  # another open file: refused as another process's lock is
    try:
        expected = rf"\(pid {os.getpid()} on host {socket.gethostname()}\); wait for it"
        with pytest.raises(FileExistsError, match=expected):
            refuse_if_in_use(tmp_path)
        with pytest.raises(FileExistsError, match=expected):
            RunLock(tmp_path).acquire(create=True)
    finally:
        holder.release()
    refuse_if_in_use(tmp_path)  # free again


@pytest.mark.parametrize(
    ("content", "holder"),
    [
        ("4242 node17.cluster\n", "pid 4242 on host node17.cluster"),
        ("4242\n", "pid 4242"),  # the format of before the host was recorded
        ("", "pid unknown"),
    ],
    ids=["pid_and_host", "pid_only", "empty"],
)
def test_the_refusal_reads_each_lock_file_format(tmp_path, content, holder):
    with open(tmp_path / LOCK_FILE, "w") as fh:  # another process's lock
        fh.write(content)
        fh.flush()
        fcntl.flock(fh, fcntl.LOCK_EX)
        with pytest.raises(FileExistsError) as err:
            refuse_if_in_use(tmp_path)
    assert str(err.value) == (
        f"run folder {tmp_path} is in use by another run ({holder}); wait for it to end or "
        "choose another --out"
    )


def test_without_fcntl_the_runs_go_on_unlocked_warned_once_per_process(tmp_path, monkeypatch):
    monkeypatch.setattr(run_lock, "fcntl", None)
    monkeypatch.setattr(run_lock, "_WARNED_NO_FCNTL", [])
    first, second = RunLock(tmp_path / "a"), RunLock(tmp_path / "a")
    (tmp_path / "a").mkdir()
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        first.acquire(create=True)
        second.acquire(create=True)  # a second run into the same folder: not refused
        refuse_if_in_use(tmp_path / "a")
        RunLock(tmp_path).acquire(create=True)  # another folder: no second warning
    assert [str(w.message) for w in seen] == [
        "no file locking on this platform (no fcntl): training goes on, but a second run into "
        "the same run folder is not refused; start one run at a time in each folder"
    ]
    assert seen[0].category is UserWarning
    assert not first.held and not second.held and not (tmp_path / "a" / LOCK_FILE).exists()
