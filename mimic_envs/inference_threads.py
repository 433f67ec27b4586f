"""Torch's intra-op threads for policy inference: one, for one observation at a time."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""Environment variables by which a user sets torch's intra-op threads; when one is set,
:func:`inference_threads` leaves torch alone."""


@contextlib.contextmanager
def inference_threads(threads: int | None = 1) -> Iterator[None]:
    """Run torch's intra-op work with at most ``threads`` threads inside the block, then
    restore the caller's setting.

    A policy acting on one observation at a time gains nothing from several threads and
    loses much to their synchronization: on a 2-core machine (load average 1.5-3.2), a
    ``mimic eval`` of an sb3-ppo trot policy (2 nominal + 2 randomized episodes) took 34 s
    with torch's default 2 threads and 6-10 s with one, its JSON byte-identical. Nothing
    changes when ``threads``
    is ``None``, when the user set :data:`THREAD_VARIABLES`, when torch is not imported (an
    ONNX or numpy policy) or when torch already uses ``threads`` or fewer.
    """
    torch = sys.modules.get("torch")
    if threads is None or torch is None or any(os.environ.get(v) for v in THREAD_VARIABLES):
        yield
        return
    before = torch.get_num_threads()
    if before <= threads:
        yield
        return
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)
