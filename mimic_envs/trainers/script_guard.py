"""Whether the running script would start its work again in each spawned worker process.

A process started with ``spawn`` or ``forkserver`` (each Eureka candidate trains in one; the
workers of ``vec_env="subproc"`` in ``sb3-ppo`` and ``torchrl-ppo`` are such processes) first
imports the calling script again (as ``__mp_main__``), so the script's top-level code outside
an ``if __name__ == "__main__":`` block runs once more in every child: a search or a training
run started there would start another one per child (or, as ``multiprocessing`` refuses a
process started during that import, fail with tracebacks of every worker). Two checks find
that, with no false refusals:

- :func:`unguarded_main_line`, in the script's own process, before any child starts: the
  top-level statement running now is one a re-import surely runs again (it is not inside any
  ``if``, ``match``, loop or ``except`` block, whatever their test);
- :func:`reimported_main_line`, in a spawned child, while it imports the script again: the
  re-import itself reached the search (a guard that does not hold there, such as
  ``if len(sys.argv) > 1:``).
"""

from __future__ import annotations

import ast
import sys
from types import FrameType

__all__ = [
    "refuse_reimported",
    "refuse_unguarded_workers",
    "reimported_main_line",
    "unguarded_main_line",
]

_REIMPORT_NAME = "__mp_main__"
"""The name a spawned child runs the parent's main script under."""


def unguarded_main_line() -> int | None:
    """The line of the running script (``__main__``) whose top level is executing now, when a
    spawned child's re-import of the script surely executes that statement too; None when it is
    inside any conditional block (an ``if``, ``match``, loop, ``except`` or ``else`` block:
    ``if __name__ == "__main__" and ...:``, a ``multiprocessing.current_process()`` test ...),
    or there is no script file (an interactive session, ``python -c``).
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or not path:
        return None
    line = _outermost_module_line(sys._getframe(1), vars(main))
    if line is None:
        return None
    try:
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read())
    except (OSError, UnicodeDecodeError, SyntaxError, ValueError):
        return None
    return line if _runs_unconditionally(tree.body, line) else None


def reimported_main_line() -> int | None:
    """The line of the parent's main script that a ``multiprocessing`` re-import of it (a
    ``spawn`` child's first step, before the child's task: the script runs as ``__mp_main__``)
    is executing now; None anywhere else (the main process, a ``fork`` child, a child past its
    start-up). ``multiprocessing.parent_process()`` is still None at that point, so the
    re-import is recognised by its module frame."""
    frame: FrameType | None = sys._getframe(1)
    line = None
    while frame is not None:
        if frame.f_code.co_name == "<module>" and frame.f_globals.get("__name__") == _REIMPORT_NAME:
            line = frame.f_lineno
        frame = frame.f_back
    return line


def refuse_reimported(process: str) -> None:
    """In a spawned ``process`` (``"a worker process of ..."``) while it imports the parent's
    script again, whose top level reached this call (its guard, if any, does not hold there):
    raise one line naming the script's line and the fix."""
    line = reimported_main_line()
    if line is not None:
        main = sys.modules.get("__mp_main__") or sys.modules.get("__main__")
        path = getattr(main, "__file__", None) or "the script"
        raise RuntimeError(
            f"{path}, line {line}: this line ran again in {process}, which imports the script "
            'again first; put the script\'s code under `if __name__ == "__main__":`'
        )


def refuse_unguarded_workers(what: str, start_method: str, fix: str) -> None:
    """Refuse, before any worker starts, to start ``what`` (``'vec_env="subproc"'``) whose
    workers (started with ``start_method``) would run the script's top level again: in the
    script's own process when the line running now is unguarded (:func:`unguarded_main_line`),
    in a worker while it imports the script again (:func:`reimported_main_line`). Nothing
    with ``start_method="fork"`` (a forked worker imports nothing again).

    Raises:
        RuntimeError: one line naming the script's line and the fix (``fix``: another way,
            such as ``'vec_env="batched"'``).
    """
    if start_method == "fork":
        return
    refuse_reimported(f"a worker process of {what}")
    line = unguarded_main_line()
    if line is not None:
        raise RuntimeError(
            f"{sys.modules['__main__'].__file__}, line {line}: {what} starts worker processes "
            f"({start_method}), which run this script's top level again; put the script's "
            f'code under `if __name__ == "__main__":` (or use {fix})'
        )


def _outermost_module_line(frame: FrameType | None, main_globals: dict[str, object]) -> int | None:
    """The current line of the outermost frame running the script's top level."""
    line = None
    while frame is not None:
        if frame.f_code.co_name == "<module>" and frame.f_globals is main_globals:
            line = frame.f_lineno
        frame = frame.f_back
    return line


def _runs_unconditionally(body: list[ast.stmt], line: int) -> bool:
    """Whether the statement of ``body`` holding ``line`` surely runs whenever ``body`` runs to
    its end: a simple statement does; ``with`` bodies and ``try`` bodies (and ``finally``
    blocks) are followed; an ``if``, ``match``, loop, ``except`` or ``else`` block counts as a
    guard, and so (not looked into) does a class or function definition."""
    for stmt in body:
        if not stmt.lineno <= line <= (stmt.end_lineno or stmt.lineno):
            continue
        if isinstance(stmt, (ast.With, ast.AsyncWith)):
            return _runs_unconditionally(stmt.body, line)
        if isinstance(stmt, (ast.Try, ast.TryStar)):
            return _runs_unconditionally(stmt.body, line) or _runs_unconditionally(
                stmt.finalbody, line
            )
        return not isinstance(stmt, _COMPOUND)
    return False


_COMPOUND = (
    ast.If,
    ast.Match,
    ast.For,
    ast.AsyncFor,
    ast.While,
    ast.ClassDef,
    ast.FunctionDef,
    ast.AsyncFunctionDef,
)
"""Statements whose inner lines may not run when the statement does."""
