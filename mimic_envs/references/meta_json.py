"""What a reference's ``meta`` may hold: whatever the ``.npz`` file's JSON text can store.

:func:`meta_json` is the one rule (``json.dumps`` with numpy values, arrays and paths
converted); when it fails, the error names the first value that JSON cannot hold, by its key
path (``meta.keyframes[3].t``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

JSON_FIX = (
    "store a str, number, bool, None, list or dict there (numpy arrays and paths are converted)"
)


class UnstorableMetaError(ValueError):
    """A ``meta`` value the file's JSON cannot hold: ``where`` (its key path), ``why``."""

    def __init__(self, where: str, why: str) -> None:
        super().__init__(f"{where} {why}")
        self.where, self.why = where, why


def meta_json(meta: dict[str, Any]) -> str:
    """``meta`` as the file's JSON text (the one rule for what a reference's meta may hold).

    Raises:
        UnstorableMetaError: naming the first value JSON cannot hold.
    """
    try:
        return json.dumps(meta, sort_keys=True, default=_json_default)
    except (TypeError, ValueError) as exc:
        where, why = _json_problem(meta, "meta") or ("meta", f"cannot be stored as JSON ({exc})")
        raise UnstorableMetaError(where, why) from None


def _json_problem(
    value: Any, where: str, seen: frozenset[int] = frozenset()
) -> tuple[str, str] | None:
    """Where ``value`` fails to dump (its key path, why), for :func:`_meta_json`'s message."""
    if value is None or isinstance(value, str | bool | int | float | np.generic | Path):
        return None
    if isinstance(value, np.ndarray):
        return _json_problem(value.tolist(), where, seen) if value.dtype == object else None
    if id(value) in seen:
        return where, "contains itself (a circular reference)"
    if isinstance(value, dict):
        for k, v in value.items():
            if not (k is None or isinstance(k, str | bool | int | float)):
                return where, f"has a key {k!r} of type {type(k).__name__}, which JSON cannot store"
            found = _json_problem(v, f"{where}.{k}", seen | {id(value)})
            if found is not None:
                return found
        return None
    if isinstance(value, list | tuple):
        for i, v in enumerate(value):
            found = _json_problem(v, f"{where}[{i}]", seen | {id(value)})
            if found is not None:
                return found
        return None
    return where, f"is of type {type(value).__name__}, which JSON cannot store"


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"meta value of type {type(o).__name__} is not JSON serializable")
