"""Atomic file writes: a temporary file in the target folder, fsync, then a rename.

A reader never sees a half-written file, and a crash leaves either the old file or the new
one. References use :func:`mimic_envs.references.write_npz_atomic`; JSON (run configs,
policy descriptions, transcripts, summaries) uses :func:`write_json_atomic`; text (programs,
replies) :func:`write_text_atomic`; anything already serialized (an ONNX model)
:func:`write_bytes_atomic`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from pathlib import Path
from typing import Any

_UMASK = os.umask(0)  # read once at import (os.umask can only be read by setting it)
os.umask(_UMASK)
FILE_MODE = 0o666 & ~_UMASK
"""Mode of the files written here (mkstemp alone would make them owner-only)."""


def set_file_mode(fd: int, path: str | Path) -> None:
    """Give the temporary file ``path``, open as ``fd``, :data:`FILE_MODE`: ``os.fchmod``, or
    by path where there is none (Windows before Python 3.13)."""
    if hasattr(os, "fchmod"):
        os.fchmod(fd, FILE_MODE)
    else:
        os.chmod(path, FILE_MODE)


def json_default(o: Any) -> Any:
    """JSON encoding of paths, numpy scalars and arrays, and dataclasses."""
    if isinstance(o, Path):
        return str(o)
    if dataclasses.is_dataclass(o) and not isinstance(o, type):
        return dataclasses.asdict(o)
    if hasattr(o, "tolist"):
        return o.tolist()
    if hasattr(o, "item"):
        return o.item()
    return str(o)


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path.

    Raises:
        OSError: the write failed; the message names ``path`` (a full disk says
            ``[Errno 28] No space left on device: '<path>'``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        set_file_mode(fd, tmp)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        if exc.filename is not None and exc.filename != tmp:
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | Path, payload: Any, *, indent: int | None = 2) -> Path:
    """Write ``payload`` as JSON to ``path`` atomically; returns the path."""
    text = json.dumps(payload, indent=indent, default=json_default)
    return write_text_atomic(path, text + "\n")
