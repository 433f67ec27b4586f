"""Reading one reference file: the ``.npz`` archive written by
:meth:`~mimic_envs.references.reference.Reference.to_npz_dict` (through the registry's
:func:`~mimic_envs.references.registry.save`), checked field by field.

The file is opened once and read from that handle, so a file replaced or deleted meanwhile is
read whole or reported missing, never as corrupt; any fault of its own is one
:class:`~mimic_envs.references.reference.InvalidReferenceError` naming the field.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from mimic_envs.references.reference import ARRAY_KEYS, InvalidReferenceError, Reference


def read_npz(path: str | Path) -> Reference:
    """Read and validate one reference file (no registry lookup).

    The file is opened once and read from that handle, so a file replaced or deleted meanwhile
    is read whole or reported missing, never as corrupt.

    Raises:
        FileNotFoundError: no file there (or a folder), or it vanished before it was opened.
        InvalidReferenceError: the file is not a valid reference (the message names the field).
    """
    path = Path(path)
    src = str(path)
    try:
        with open(path, "rb") as fh:
            arrays, meta_raw = _read_arrays(fh, src)
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
        what = "is a folder, not a file" if path.is_dir() else "not found"
        raise FileNotFoundError(f"reference file {what}: {path}") from None
    try:
        meta = json.loads(str(meta_raw))
    except (ValueError, TypeError, RecursionError) as exc:  # ValueError: JSONDecodeError, and
        # ints over Python's digit limit (whose "; use sys.set_int_max_str_digits()" is cut);
        # RecursionError: arrays nested too deeply
        why = "nested too deeply" if isinstance(exc, RecursionError) else str(exc).split(";")[0]
        raise InvalidReferenceError(src, "meta", f"is not valid JSON ({why})") from None
    try:
        return Reference(meta=meta, source=src, **arrays)
    except RecursionError:
        raise InvalidReferenceError(src, "meta", "is nested too deeply") from None


def _read_arrays(fh: Any, src: str) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The arrays and the raw meta of a ``.npz`` file open for reading."""
    if not zipfile.is_zipfile(fh):  # else numpy suggests allow_pickle for any non-npz file
        raise InvalidReferenceError(
            src,
            "<file>",
            "cannot be read as .npz: not a zip archive",
            "pass a reference written by mimic_envs.references.save or `mimic generate`",
        )
    fh.seek(0)
    try:
        with np.load(fh, allow_pickle=False) as data:
            missing = [k for k in ARRAY_KEYS + ("meta",) if k not in data and k != "wheel_vel"]
            if missing:
                raise InvalidReferenceError(
                    src, missing[0], "is missing", f"the file has keys {sorted(data.files)}"
                )
            return {k: data[k] for k in ARRAY_KEYS if k in data}, data["meta"]
    except InvalidReferenceError:
        raise
    except Exception as exc:  # zip/npy corruption of any kind
        raise InvalidReferenceError(
            src, "<file>", f"cannot be read as .npz ({type(exc).__name__}: {exc})"
        ) from None
