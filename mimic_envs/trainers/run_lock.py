"""Who trains in a run folder now: the exclusive lock on ``DIR/.lock`` that a training process
holds, and the runs of this process that hold one (failed at exit, or when a retry in the
same process takes their folder over)."""

from __future__ import annotations

import atexit
import os
import socket
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from mimic_envs.ground.files import FILE_MODE

try:
    import fcntl
except ImportError:  # Windows: no lock
    fcntl = None  # type: ignore[assignment]

if TYPE_CHECKING:
    from mimic_envs.trainers.run_folder import RunFolder

__all__ = ["LOCK_FILE", "OPEN_RUNS", "RunLock", "abandon_run", "refuse_if_in_use"]


LOCK_FILE = ".lock"
"""``DIR/.lock``: held (``flock``, exclusive) by the process training in ``DIR``; holds its pid
and host name (``"PID HOST"``; a lock file of before the host was recorded holds the pid
alone)."""


class RunLock:
    """The exclusive ``flock`` on ``DIR/.lock`` of the process training in ``DIR``."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.path = out_dir / LOCK_FILE
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self, create: bool) -> None:
        """Take the lock (``create``: make ``.lock`` when missing; else only an existing one
        is taken) and write this process's pid into it.

        Where the file system cannot lock (``ENOLCK`` on some NFS mounts: warned once per
        folder), or without ``fcntl`` (Windows: warned once per process), the run goes on
        unlocked.

        Raises:
            FileExistsError: another process holds it (the message names its pid and host).
        """
        if self._fd is not None:
            return
        if fcntl is None:
            _warn_no_fcntl()
            return
        _take_over(self.path)
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | (os.O_CREAT if create else 0), FILE_MODE)
            except FileNotFoundError:
                return  # no .lock, and none to make
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:  # another process holds it
                holder = _holder(os.pread(fd, 512, 0))
                os.close(fd)
                raise FileExistsError(
                    f"run folder {self.out_dir} is in use by another run ({holder}); wait for "
                    "it to end or choose another --out"
                ) from None
            except OSError as exc:  # no locks on this file system (ENOLCK on NFS, ...)
                os.close(fd)
                _warn_unlocked(self.path, exc)
                return
            if _same_file(fd, self.path):
                break
            os.close(fd)  # its holder removed that .lock as this opened it: take the new one
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
        self._fd = fd

    def release(self) -> None:
        """Remove ``.lock`` and let go of it (a run that waits on it opens the new one)."""
        if self._fd is not None:
            if _same_file(self._fd, self.path):
                self.path.unlink(missing_ok=True)
            os.close(self._fd)
            self._fd = None


def _holder(content: bytes) -> str:
    """``"pid N on host H"`` of a lock file's ``"PID HOST"`` (``"pid N"`` of one holding only
    the pid, as lock files of earlier versions do; ``"pid unknown"`` of an empty one)."""
    fields = content.decode(errors="replace").split()
    if not fields:
        return "pid unknown"
    return f"pid {fields[0]}" + (f" on host {fields[1]}" if len(fields) > 1 else "")


_WARNED: set[Path] = set()  # the folders warned of as not lockable
_WARNED_NO_FCNTL: list[bool] = []  # [True] once this process warned that it cannot lock


def _warn_no_fcntl() -> None:
    """Warn once per process that this platform has no ``fcntl`` (Windows): no run folder is
    locked, so a second run into the same folder is not refused."""
    if _WARNED_NO_FCNTL:
        return
    _WARNED_NO_FCNTL.append(True)
    warnings.warn(
        "no file locking on this platform (no fcntl): training goes on, but a second run "
        "into the same run folder is not refused; start one run at a time in each folder",
        UserWarning,
        stacklevel=4,
    )


def _warn_unlocked(path: Path, exc: OSError) -> None:
    """Warn once per folder that ``path`` cannot be locked, so the run goes on without."""
    if path.parent in _WARNED:
        return
    _WARNED.add(path.parent)
    warnings.warn(
        f"cannot lock {path} ({exc.strerror or exc}): training goes on, but a second run "
        f"started into {path.parent} now is not refused; start one run at a time there",
        UserWarning,
        stacklevel=4,
    )


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.stat(path).st_ino == os.fstat(fd).st_ino
    except FileNotFoundError:
        return False


OPEN_RUNS: dict[Path, RunFolder] = {}
"""The runs of this process that hold their folder's lock, by resolved folder."""


def _take_over(lock_path: Path) -> None:
    """A run of this process still holding ``lock_path`` has stopped without saying so (its
    ``train()`` raised and was caught): it fails now, so a retry in the same process can run."""
    stale = OPEN_RUNS.get(lock_path.parent.resolve())
    if stale is not None:
        stale.failed()


def refuse_if_in_use(out_dir: str | Path) -> None:
    """Refuse ``out_dir`` while another process trains in it (its ``.lock`` is held).

    Raises:
        FileExistsError: the message names the pid of that process.
    """
    lock = RunLock(Path(out_dir))
    lock.acquire(create=False)
    lock.release()


def abandon_run(out_dir: str | Path) -> None:
    """The run of this process in ``out_dir`` stopped with an error:
    :meth:`~mimic_envs.trainers.run_folder.RunFolder.failed`
    (nothing when no open run of this process trains there)."""
    run = OPEN_RUNS.get(Path(out_dir).resolve())
    if run is not None:
        run.failed()


@atexit.register
def _fail_open_runs() -> None:
    for run in list(OPEN_RUNS.values()):
        run.failed()
