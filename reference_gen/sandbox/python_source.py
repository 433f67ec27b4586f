"""Parsing program source into an AST, safe from several threads at once.

CPython 3.11's ``ast.parse`` keeps its recursion-depth count in interpreter-wide state, and
two threads parsing at the same time can corrupt it: one of them fails with ``SystemError:
AST constructor recursion depth mismatch`` (python/cpython#106905 and related reports). The
Eureka reward check parses a reward program in several threads, and the harness's workers
may too, so every parse of a program goes through :func:`parse` and its lock.
"""

from __future__ import annotations

import ast
import threading

__all__ = ["parse"]

_LOCK = threading.Lock()


def parse(source: str, filename: str = "<unknown>") -> ast.Module:
    """``ast.parse(source, filename)``, one thread at a time (raises what it raises)."""
    with _LOCK:
        return ast.parse(source, filename=filename)
