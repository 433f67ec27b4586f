"""A sandbox worker that sees macOS: ``os.uname()`` says Darwin and its libc has no ``prctl``.

The worker runs in its own process, so a monkeypatch of this one cannot reach it: a tiny
wrapper script (written to a temporary folder) patches the worker's process, then runs the real
worker module. Point :data:`reference_gen.sandbox.transport._WORKER_PATH` at it
(:func:`use_mac_worker`) and every sandbox worker started afterwards emulates macOS.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from reference_gen.sandbox import transport

_WRAPPER = """\
import os
import sys
import types

# the worker's own package, as worker.py sets it up when run as a script
package = types.ModuleType("_mimic_sandbox")
package.__path__ = [{sandbox!r}]
sys.modules["_mimic_sandbox"] = package

# macOS: another kernel name, and a libc without Linux's prctl
os.uname = lambda: os.uname_result(("Darwin", "mac", "23.6.0", "Darwin Kernel", "arm64"))

from _mimic_sandbox import restricted, worker  # noqa: E402


class MacLibc:
    def __init__(self, libc):
        self._libc = libc

    def __getattr__(self, name):
        if name == "prctl":
            raise AttributeError("dlsym(RTLD_DEFAULT, prctl): symbol not found")
        return getattr(self._libc, name)


_init = restricted.Environment.__init__


def _mac_init(self):
    _init(self)
    self.libc = MacLibc(self.libc)


restricted.Environment.__init__ = _mac_init
worker.main()
"""

MAC_LAYERS = ["resource limits (cpu, files, processes)", "own process group, killed at job end"]
"""What a child of the emulated macOS worker really gets."""


def write_mac_worker(folder: Path) -> Path:
    """Write the wrapper script into ``folder``; returns its path."""
    path = folder / "mac_worker.py"
    path.write_text(_WRAPPER.format(sandbox=str(transport._WORKER_PATH.parent)))
    return path


def use_mac_worker(monkeypatch: pytest.MonkeyPatch, folder: Path) -> Path:
    """Make every sandbox worker started from now on (in this test) the macOS one."""
    path = write_mac_worker(folder)
    monkeypatch.setattr(transport, "_WORKER_PATH", path)
    return path
