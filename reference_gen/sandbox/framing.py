"""The sandbox's wire format, one module for the caller and the worker (standard library only).

Every message on a pipe is ``[8-byte big-endian length][payload]``. A payload that carries
arrays is ``[8-byte header length][header JSON][raw array bytes]``, the header listing each
array as ``{"name", "shape", "offset", "nbytes"}`` (plus ``"dtype"`` where it varies). Nothing
is pickled: whatever a program does in its child, the other side decodes JSON and numbers.
"""

from __future__ import annotations

import json
import math
import os
import struct
from collections.abc import Callable, Iterable
from typing import Any

_LENGTH = struct.Struct(">Q")


def frame(payload: bytes) -> bytes:
    """``payload`` with its 8-byte length in front."""
    return _LENGTH.pack(len(payload)) + payload


def length(head: bytes) -> int:
    """The length a message's first 8 bytes declare."""
    return _LENGTH.unpack(head[:8])[0]


def with_arrays(header: dict[str, Any], data: bytes = b"") -> bytes:
    """``[8-byte header length][header JSON][data]``."""
    return frame(json.dumps(header).encode()) + data


def split(payload: bytes, parse_constant: Callable[[str], Any] | None = None) -> tuple[Any, bytes]:
    """``(header, data)`` of a :func:`with_arrays` payload.

    Raises:
        ValueError: the payload is malformed (``struct.error`` included).
    """
    try:
        n = length(payload)
    except struct.error as exc:
        raise ValueError(str(exc)) from None
    header = json.loads(payload[8 : 8 + n], parse_constant=parse_constant)
    return header, payload[8 + n :]


def lay_out(parts: Iterable[tuple[dict[str, Any], bytes]]) -> tuple[list[dict[str, Any]], bytes]:
    """Array specs with their ``offset`` and ``nbytes`` filled in, and the arrays' bytes joined.

    ``parts``: ``(spec, raw bytes)`` per array, the spec naming at least ``name`` and ``shape``.
    """
    specs: list[dict[str, Any]] = []
    blobs: list[bytes] = []
    offset = 0
    for spec, raw in parts:
        specs.append({**spec, "offset": offset, "nbytes": len(raw)})
        blobs.append(raw)
        offset += len(raw)
    return specs, b"".join(blobs)


def locate(spec: Any, data: bytes, itemsize: int) -> tuple[int, int, tuple[int, ...]]:
    """``(offset, count, shape)`` of one array of ``data``, checked against its spec.

    Raises:
        ValueError: the spec is malformed or points outside ``data``.
    """
    try:
        shape = tuple(int(d) for d in spec["shape"])
        offset, nbytes = spec["offset"], spec["nbytes"]
    except (TypeError, KeyError, ValueError, OverflowError):
        raise ValueError("malformed array spec") from None
    if any(d < 0 for d in shape):
        raise ValueError(f"malformed array {spec.get('name')!r}: a negative dimension")
    count = math.prod(shape)
    if (
        type(offset) is not int
        or type(nbytes) is not int
        or offset < 0
        or nbytes != count * itemsize
        or offset + nbytes > len(data)
    ):
        raise ValueError(f"malformed array {spec.get('name')!r}")
    return offset, count, shape


def read_exact(fd: int, n: int) -> bytes | None:
    """``n`` bytes from ``fd`` (blocking), or None at end of input."""
    chunks = []
    while n > 0:
        data = os.read(fd, min(n, 1 << 20))
        if not data:
            return None
        chunks.append(data)
        n -= len(data)
    return b"".join(chunks)


def write_all(fd: int, data: bytes) -> None:
    """Write all of ``data`` to ``fd`` (blocking)."""
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]
